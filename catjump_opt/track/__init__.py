"""Following an optimised jump in simulation: reference, controllers, runs, Monte Carlo.

Core modules here never import matplotlib (plots live in :mod:`catjump_opt.track.plots`).
"""
