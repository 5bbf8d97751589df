"""catjump_opt: trajectory optimisation and control of the Suh & Yamakita cat-like jumping robot.

The package layout mirrors the data flow::

    params / config  ->  model  ->  ocp (transcription, solve)  ->  trajectory
                                       -> control / sim -> io / plotting / cli

Plotting is never imported by the core modules.
"""

__version__ = "0.1.0"

from catjump_opt.params import ChainParams, Environment, RobotParams  # noqa: E402

__all__ = ["ChainParams", "Environment", "RobotParams", "__version__"]
