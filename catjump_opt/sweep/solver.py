"""The default per-point solve of a sweep: a jump solve exported as a run folder.

Any picklable callable ``solve_point(config, warm_dir) -> row`` can replace it (see
:func:`catjump_opt.sweep.engine.run_sweep`): ``config`` is the resolved problem config mapping,
``warm_dir`` the ``run_dir`` of the nearest solved point (or None), and the row a dict with
(some of) the keys of :data:`catjump_opt.sweep.table.RESULT_COLUMNS`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from catjump_opt.config import parse_config
from catjump_opt.sweep.metrics import peak_friction_ratio, peak_torque
from catjump_opt.sweep.spec import config_key


@dataclass(frozen=True)
class JumpPointSolver:
    """Solve one sweep point with :func:`catjump_opt.jump.solve.solve_jump`.

    Attributes
    ----------
    runs_dir : str
        Folder receiving one run folder per point, named by the point's key (must be visible
        to the workers: a shared file system on a remote cluster).
    plots : bool
        Also write each run's ``summary.png`` (slow; off by default).
    ipopt : dict
        Extra Ipopt options for every solve.
    fallback_cold : bool
        When a warm-started solve fails, solve again from the cold-start guess and keep that
        result (a bad neighbour must not make a feasible point look infeasible).
    reuse : bool
        Keep a :class:`~catjump_opt.jump.problem.JumpCache` per process (on the Dask worker,
        else on this instance; never pickled), so points that differ only
        in the floor, wall or roof share the crouch search, the derivatives and the Ipopt
        instance, and points with the same robot share the coordinate views.
    """

    runs_dir: str
    plots: bool = False
    ipopt: Mapping[str, Any] = field(default_factory=dict)
    fallback_cold: bool = True
    reuse: bool = True

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state.pop("_jump_cache", None)  # CasADi solvers stay in the process that built them
        return state

    def _cache(self):
        """This process's JumpCache: the Dask worker's (tasks arrive as fresh unpickled
        copies of the solver), else this instance's."""
        if not self.reuse:
            return None
        from catjump_opt.jump.problem import JumpCache

        holder: Any = self
        try:
            from distributed import get_worker

            holder = get_worker()
        except (ImportError, ValueError):  # not inside a Dask worker
            pass
        cache = holder.__dict__.get("_jump_cache")
        if cache is None:
            cache = JumpCache()
            object.__setattr__(holder, "_jump_cache", cache)
        return cache

    def __call__(self, config: Mapping[str, Any], warm_dir: str | None = None) -> dict[str, Any]:
        """Solve, write the run folder, return the row (see the module docstring)."""
        from catjump_opt.jump.export import contacts_of
        from catjump_opt.jump.solve import load_warm_start, solve_jump, write_run

        cfg = parse_config(config)
        usable = warm_dir is not None and (Path(warm_dir) / "warm_start.pkl").exists()
        guess = load_warm_start(warm_dir) if usable else None  # a deleted source: cold
        sol = solve_jump(cfg, warm_start=guess, ipopt=dict(self.ipopt), cache=self._cache())
        total = sol.result.iterations
        cold_iters = None if guess is not None else sol.result.iterations
        warm_used = guess is not None
        if guess is not None and not sol.success and self.fallback_cold:
            sol = solve_jump(cfg, ipopt=dict(self.ipopt), cache=self._cache())
            total += sol.result.iterations
            cold_iters = sol.result.iterations
            warm_used = False
        run = write_run(sol, Path(self.runs_dir) / config_key(config), plots=self.plots)
        r = sol.result
        return {
            "success": bool(r.success), "status": r.status, "objective": float(r.objective),
            "iterations": int(r.iterations), "iterations_total": int(total),
            "iterations_cold": cold_iters, "warm_used": warm_used,
            "solve_time_s": float(r.solve_time_s),
            "peak_torque_Nm": peak_torque(sol.trajectory),
            "peak_friction_ratio": peak_friction_ratio(sol.trajectory, contacts_of(sol.problem)),
            "run_dir": str(run),
        }
