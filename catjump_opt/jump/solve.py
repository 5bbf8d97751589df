"""Solve a jump problem, export the run folder, reload runs for warm starts."""

from __future__ import annotations

import pickle
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from catjump_opt import __version__
from catjump_opt.config import ProblemConfig, with_intervals
from catjump_opt.errors import CatjumpError
from catjump_opt.io import write_json, write_trajectory_csv
from catjump_opt.jump.export import contacts_of, robot_trajectory
from catjump_opt.jump.guess import initial_guess
from catjump_opt.jump.problem import JumpCache, JumpProblem, build_jump_problem
from catjump_opt.ocp.guess import Guess, from_result
from catjump_opt.ocp.solve import SolveResult, solve
from catjump_opt.ocp.transcription import HermiteSimpson, Radau
from catjump_opt.trajectory import Trajectory

#: Ipopt options used unless the config's ``[solver.ipopt]`` overrides them.
DEFAULT_IPOPT = {"max_iter": 1000, "print_level": 0, "tol": 1e-8}
#: Options of the tangential predictor of a warm start (:mod:`catjump_opt.ocp.sensitivity`).
#: The primal regularisation 1e-2 acts as a trust region on the jump's scaled variables:
#: with the engine's 1e-8 the step is dominated by accelerations at the kick's start (where
#: a friction-cone row leaves the active set), and five warm changes of the wall jump (roof
#: +-2 cm, +5 cm, wall -2 cm, tau_max -5 %) took 10/12/99/167/24 iterations; with 1e-2
#: 9/16/14/88/24, without the predictor 16/14/103/119/24 (docs/performance.md, twelfth round).
WARM_PREDICTOR = {"primal_reg": 1e-2}
#: Interpolated rows per collocation interval in the exported CSV.
DENSE_PER_INTERVAL = 4


@dataclass(frozen=True)
class JumpSolution:
    """A solved (or failed) jump.

    Attributes
    ----------
    problem : JumpProblem
    result : SolveResult
        The generic solver result (status, iterations, timings, worst violation, multipliers).
    trajectory : Trajectory
        The motion in redundant coordinates (``catjump_opt.io`` layout), knot and interpolated
        rows.
    setup_time_s : float
        Model, posture selection, guess and problem construction before the NLP [s].
    coarse : CoarseStage or None
        The first solve of ``[solver] coarse_start`` (``None`` when off or warm-started).
    """

    problem: JumpProblem
    result: SolveResult
    trajectory: Trajectory
    setup_time_s: float
    coarse: CoarseStage | None = None

    @property
    def success(self) -> bool:
        return self.result.success

    def phase_times(self) -> list[dict[str, Any]]:
        out = []
        for pm, seg in zip(self.problem.phases, self.trajectory.segments, strict=True):
            out.append({"name": pm.name, "contact": pm.config.contact,
                        "t_start": seg.t0, "t_end": seg.tf, "duration": seg.tf - seg.t0,
                        "anchor": ([seg.params["X"], seg.params["Y"]]
                                   if "X" in seg.params else None)})
        return out

    def impacts(self) -> list[dict[str, Any]]:
        out = []
        times = {p["name"]: p["t_start"] for p in self.phase_times()}
        for link in self.problem.spec.links:
            w = self.result.w.get(link.name)
            if w is None or len(w) == 0:
                continue
            pm = self.problem.phase(link.after)
            out.append({"link": link.name, "phase": link.after, "toe": pm.view.pinned,
                        "surface": pm.config.surface, "t": times[link.after],
                        "impulse": [float(w[0]), float(w[1])]})
        return out

    def resolution(self) -> dict[str, Any]:
        """Worst local re-integration defect per phase [rad, m] (:mod:`jump.accuracy`).

        Computed once per solution (about 0.3 s for the wall jump with compiled dynamics in the
        cache, 0.8 s without, see :mod:`jump.accuracy`); a failed re-integration
        gives ``nan``.  Also each phase's angular-momentum balance (about the stance toe, or
        the centre of mass in flight; :func:`jump.accuracy.phase_momentum_balance`,
        ``max_momentum_drift`` [N·m·s]).
        """
        cached = self.__dict__.get("_resolution")
        if cached is None:
            from catjump_opt.jump.accuracy import integration_errors, phase_momentum_balance

            try:
                errs = integration_errors(self.problem, self.result)
                worst = {k: float(np.nanmax(e.position)) if np.isfinite(e.position).any()
                         else float("nan") for k, e in errs.items()}
            except Exception as exc:  # noqa: BLE001 - reported, never raised from an export
                worst = {"error": f"{type(exc).__name__}: {exc}"}
            try:
                drift = {k: b.max_drift for k, b in
                         phase_momentum_balance(self.problem, self.result).items()}
            except Exception as exc:  # noqa: BLE001 - reported, never raised from an export
                drift = {"error": f"{type(exc).__name__}: {exc}"}
            cached = {"max_position_defect": worst,
                      "what": "largest change of the positions [rad, m] when each mesh interval "
                              "is re-integrated with the exact dynamics from the solution's "
                              "state at its start; > 1e-2 means the mesh does not resolve the "
                              "motion there (a simulator will not follow it)",
                      "max_momentum_drift": drift,
                      "what_momentum": "per phase, largest |L - L_balance| [N m s]: the angular "
                                       "momentum about the stance toe (flight: the centre of "
                                       "mass) against its value from the external moment "
                                       "(gravity, toe-joint friction; none in flight); motor "
                                       "torques cannot change it, so a drift is momentum the "
                                       "mesh invented between its points"}
            object.__setattr__(self, "_resolution", cached)
        return cached

    def to_dict(self) -> dict[str, Any]:
        """The content of ``solution.json``."""
        cfg = self.problem.config
        r = self.result
        v = r.max_violation
        return {
            "catjump_opt_version": __version__,
            "config": cfg.raw,
            "parameters": cfg.robot.to_dict(),
            "environment": cfg.env.to_dict(),
            "limits": {"tau_max": cfg.tau_max,
                       "joint_min": {c: list(cfg.joint_limits[c][0]) for c in ("F", "R")},
                       "joint_max": {c: list(cfg.joint_limits[c][1]) for c in ("F", "R")}},
            "objective": {"kind": cfg.objective, "weights": dict(cfg.weights)},
            "transcription": {"method": cfg.transcription, "degree": cfg.degree},
            "initial_posture": {"q": self.problem.q0.tolist(),
                                "source": self.problem.posture_source},
            "phases": self.phase_times(),
            "impacts": self.impacts(),
            "resolution": self.resolution(),
            "solver": {
                "status": r.status, "success": bool(r.success), "iterations": r.iterations,
                "solve_time_s": r.solve_time_s, "build_time_s": r.build_time_s,
                "setup_time_s": self.setup_time_s,
                "eval_time_s": r.eval_time_s, "ipopt_time_s": r.ipopt_time_s,
                "objective": r.objective,
                "max_violation": {"value": v.value, "phase": v.phase, "node": v.node,
                                  "constraint": v.constraint, "component": v.component},
                "coarse_start": None if self.coarse is None else self.coarse.to_dict(),
                "predictor": r.predictor,
            },
        }


@dataclass(frozen=True)
class CoarseStage:
    """The coarse first solve of ``[solver] coarse_start`` (mesh continuation).

    Attributes
    ----------
    divisor : int
        Every phase's intervals were divided by this (at least 2 intervals).
    intervals : int
        Collocation intervals of the coarse problem, all phases.
    status : str
        Its Ipopt status.
    used : bool
        Whether the fine solve started from it (only from a successful coarse solve; after a
        failed one the fine mesh starts from the cold-start guess instead).
    iterations : int
    time_s : float
        Wall time of the whole coarse stage (problem, guess, build, solve) [s].
    """

    divisor: int
    intervals: int
    status: str
    used: bool
    iterations: int
    time_s: float

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def transcription_of(cfg: ProblemConfig):
    return Radau(cfg.degree) if cfg.transcription == "radau" else HermiteSimpson()


def solve_jump(cfg: ProblemConfig, warm_start: Guess | None = None, progress=None,
               ipopt: dict | None = None, cache: JumpCache | None = None) -> JumpSolution:
    """Build and solve the jump of ``cfg``; never raises for a solver failure.

    Parameters
    ----------
    cfg : ProblemConfig
    warm_start : Guess, optional
        E.g. :func:`load_warm_start` of a previous run; default the cold-start guess.
    progress : callable, optional
        Per-iteration callback ``(iteration, objective, inf_pr, inf_du, elapsed_s)``.
    ipopt : dict, optional
        Extra Ipopt options (override the config's).
    cache : JumpCache, optional
        Reuse views, the selected crouch, derivatives and Ipopt instances of earlier solves
        (a warm re-solve after moving the roof then skips the posture search, the
        derivative build and the solver set-up; see :class:`JumpCache`).

    With ``[solver] coarse_start = k > 1`` and no ``warm_start``, the jump is first solved
    cold on every phase's intervals divided by ``k`` and the config's mesh then starts from
    that solution, re-gridded (:func:`catjump_opt.ocp.guess.from_result`; the multipliers
    do not carry over between meshes).  A fine mesh converges from there in far fewer
    iterations than from the kinematic guess (README, Performance).  A failed coarse solve is
    not used: the fine mesh then starts cold (``JumpSolution.coarse.used`` is ``False``).
    """
    coarse = None
    if warm_start is None and cfg.coarse_start > 1:
        coarse, warm_start = _coarse_stage(cfg, progress, ipopt, cache)
    t0 = time.perf_counter()
    problem = build_jump_problem(cfg, cache)
    guess = warm_start if warm_start is not None else initial_guess(problem)
    setup = time.perf_counter() - t0
    options = dict(DEFAULT_IPOPT)
    options.update(cfg.ipopt)
    options.update(ipopt or {})
    result = solve(problem.spec, transcription_of(cfg), guess=guess, options=options,
                   progress=progress, cache=cache.solver if cache is not None else None,
                   parallel=cfg.parallel,
                   predictor=WARM_PREDICTOR if cfg.warm_predictor else False)
    traj = robot_trajectory(problem, result.dense(DENSE_PER_INTERVAL))
    return JumpSolution(problem, result, traj, setup, coarse)


def _coarse_stage(cfg: ProblemConfig, progress, ipopt: dict | None,
                  cache: JumpCache | None) -> tuple[CoarseStage, Guess | None]:
    """Solve ``cfg`` on the coarse mesh of ``coarse_start``; the stage and the fine guess."""
    t0 = time.perf_counter()
    k = cfg.coarse_start
    small = replace(with_intervals(cfg, divisor=k), coarse_start=1)
    sol = solve_jump(small, progress=progress, ipopt=ipopt, cache=cache)
    r = sol.result
    stage = CoarseStage(divisor=k, intervals=sum(pc.intervals for pc in small.phases),
                        status=r.status, used=bool(r.success), iterations=r.iterations,
                        time_s=time.perf_counter() - t0)
    return stage, (from_result(r) if r.success else None)


def write_run(sol: JumpSolution, out: str | Path, plots: bool = True) -> Path:
    """Write ``trajectory.csv``, ``solution.json``, ``warm_start.pkl`` and ``summary.png``.

    Written whether or not the solve succeeded (``solver.success`` says which).
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_trajectory_csv(out / "trajectory.csv", sol.trajectory, contacts_of(sol.problem))
    write_json(out / "solution.json", sol.to_dict())
    with (out / "warm_start.pkl").open("wb") as fh:
        pickle.dump(from_result(sol.result), fh)
    if plots:
        from catjump_opt.plots.summary import summary_figure

        summary_figure(out / "trajectory.csv", out / "solution.json", out / "summary.png")
    return out


def load_warm_start(run_dir: str | Path) -> Guess:
    """The warm-start guess saved by :func:`write_run` in ``run_dir``.

    Re-gridded automatically by the solver when the new mesh differs.  (The file is a
    pickle: only load run folders you trust.)
    """
    path = Path(run_dir) / "warm_start.pkl"
    if not path.exists():
        raise CatjumpError(f"{run_dir}: no warm_start.pkl (not a catjump run folder?)")
    with path.open("rb") as fh:
        guess = pickle.load(fh)
    if not isinstance(guess, Guess):
        raise CatjumpError(f"{path}: not a catjump warm start")
    return guess


