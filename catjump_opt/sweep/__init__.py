"""Design studies: parameter sweeps of jump problems, serial or on Dask distributed.

Public API
----------
load_sweep, parse_sweep, SweepSpec, Axis, Variant, Point, config_key
    Sweep configs and their expansion into points (:mod:`.spec`).
run_sweep, SweepReport, PointTask, run_point
    The engine (:mod:`.engine`).
JumpPointSolver
    The default per-point solve (:mod:`.solver`).
SerialExecutor, DaskExecutor, make_executor, Outcome
    ``map_unordered(fn, items)`` executors (:mod:`.executor`), reusable beyond sweeps.
read_results
    Parse a ``results.csv``.
"""

from catjump_opt.sweep.engine import PointTask, SweepReport, run_point, run_sweep
from catjump_opt.sweep.executor import DaskExecutor, Outcome, SerialExecutor, make_executor
from catjump_opt.sweep.solver import JumpPointSolver
from catjump_opt.sweep.spec import (
    Axis,
    Point,
    SweepSpec,
    Variant,
    config_key,
    load_sweep,
    parse_sweep,
)
from catjump_opt.sweep.table import read_results

__all__ = [
    "Axis", "DaskExecutor", "JumpPointSolver", "Outcome", "Point", "PointTask",
    "SerialExecutor", "SweepReport", "SweepSpec", "Variant", "config_key", "load_sweep",
    "make_executor", "parse_sweep", "read_results", "run_point", "run_sweep",
]
