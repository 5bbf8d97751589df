"""The robot's jump problems on top of the generic collocation engine.

``phases`` builds the per-phase dynamics and constraints, ``links`` the lift-off and impact
transitions, ``guess`` the cold-start initial guess, ``problem`` puts them together from a
:class:`~catjump_opt.config.ProblemConfig`, and ``export`` maps a solution to the 12 redundant
coordinates of the CSV contract.
"""
