"""Hybrid simulation: a generic engine (modes, guards, resets) and the robot adapter.

Core modules never import matplotlib.
"""

from catjump_opt.sim.control import CompiledController, Controller, ControlSchedule, zero_controller
from catjump_opt.sim.disturbance import (
    NoDisturbance,
    PiecewiseConstantDisturbance,
    SmoothDisturbance,
)
from catjump_opt.sim.hybrid import RunOptions, Simulator, casadi_guard, simulate
from catjump_opt.sim.integrators import IntegratorOptions
from catjump_opt.sim.result import SimEvent, SimResult
from catjump_opt.sim.system import Guard, HybridSystem, Mode, Reset

__all__ = [
    "CompiledController",
    "ControlSchedule",
    "Controller",
    "Guard",
    "HybridSystem",
    "IntegratorOptions",
    "Mode",
    "NoDisturbance",
    "PiecewiseConstantDisturbance",
    "Reset",
    "RunOptions",
    "SimEvent",
    "SimResult",
    "Simulator",
    "SmoothDisturbance",
    "casadi_guard",
    "simulate",
    "zero_controller",
]
