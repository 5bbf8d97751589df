"""Mesh refinement of a solved jump until every interval obeys the true dynamics.

Each round measures the local integration defect of every interval
(:func:`catjump_opt.jump.accuracy.integration_errors`), splits the intervals whose position
defect exceeds ``tol`` into equal parts (``ceil((err / tol) ** (1 / (order + 1)))``, at most
``max_split``), and re-solves warm from the previous solution re-gridded onto the new mesh.
It stops when every interval is within ``tol``, or after ``max_rounds`` re-solves, or when
the interval budget ``max_intervals`` (per phase) would be exceeded.

This is the usual h-refinement of direct collocation (Betts, *Practical Methods for Optimal
Control*, ch. 4.7), with the defect measured by re-integration instead of an error estimate
from the polynomial; the order used for the split is the transcription's (HS 4, Radau(k)
2k - 1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from catjump_opt.config import ProblemConfig
from catjump_opt.jump.accuracy import IntervalErrors, integration_errors
from catjump_opt.jump.solve import JumpSolution, solve_jump
from catjump_opt.ocp.guess import from_result


@dataclass(frozen=True)
class RefineRound:
    """One solve of the refinement.

    Attributes
    ----------
    intervals : dict phase -> int
    status : str
    iterations : int
    objective : float
    solve_time_s : float
    max_error : dict phase -> float
        Largest local position defect of the phase [rad, m].
    """

    intervals: dict
    status: str
    iterations: int
    objective: float
    solve_time_s: float
    max_error: dict

    def to_dict(self) -> dict:
        return {"intervals": dict(self.intervals), "status": self.status,
                "iterations": self.iterations, "objective": self.objective,
                "solve_time_s": self.solve_time_s, "max_error": dict(self.max_error)}


@dataclass(frozen=True)
class RefineResult:
    """The final solution, its config (refined meshes) and the history of rounds."""

    solution: JumpSolution
    config: ProblemConfig
    errors: dict
    rounds: tuple[RefineRound, ...]

    tol: float = 1e-3

    def to_dict(self) -> dict:
        """Tolerance, convergence, rounds and the final per-interval defects (JSON-ready)."""
        return {"tolerance": self.tol, "converged": self.converged,
                "rounds": [r.to_dict() for r in self.rounds],
                "intervals": {p.name: p.intervals for p in self.config.phases},
                "mesh": {p.name: list(p.mesh) if p.mesh else None for p in self.config.phases},
                "defects": {k: e.to_dict() for k, e in self.errors.items()}}

    @property
    def converged(self) -> bool:
        """The last solve succeeded and every interval is within ``tol``."""
        return self.solution.success and all(
            v <= self.tol for v in self.rounds[-1].max_error.values())


def _order(cfg: ProblemConfig) -> int:
    return 2 * cfg.degree - 1 if cfg.transcription == "radau" else 4


def refined_mesh(lengths: np.ndarray, err: IntervalErrors, tol: float, order: int,
                 max_split: int = 4) -> np.ndarray:
    """New relative interval lengths: interval ``k`` split into ``m_k`` equal parts."""
    out = []
    for ln, e in zip(lengths, err.position, strict=True):
        if not np.isfinite(e):  # the re-integration blew up: as coarse as it gets
            m = max_split
        else:
            m = 1 if e <= tol else min(max_split,
                                       max(2, math.ceil((e / tol) ** (1 / (order + 1)))))
        out.extend([ln / m] * m)
    return np.array(out)


def _round(sol: JumpSolution, errs: dict) -> RefineRound:
    r = sol.result
    return RefineRound({p.name: p.intervals for p in sol.problem.config.phases}, r.status,
                       int(r.iterations), float(r.objective), float(r.solve_time_s),
                       {k: float(e.position.max(initial=0.0)) for k, e in errs.items()})


def refine_jump(cfg: ProblemConfig, tol: float = 1e-3, max_rounds: int = 3,
                max_intervals: int = 60, max_split: int = 4, first: JumpSolution | None = None,
                progress=None, log=None) -> RefineResult:
    """Solve ``cfg``, then refine the meshes until every local defect is below ``tol``.

    Parameters
    ----------
    cfg : ProblemConfig
    tol : float
        Local position defect allowed per interval [rad, m].
    max_rounds : int
        Re-solves after the first solve.
    max_intervals : int
        Per-phase cap on the number of intervals.
    first : JumpSolution, optional
        A solution of ``cfg`` to start from (skips the first solve).
    log : callable, optional
        Receives one line per round (``print`` in ``catjump solve --refine``).
    """
    sol = first if first is not None else solve_jump(cfg, progress=progress)
    errs = integration_errors(sol.problem, sol.result)
    rounds = [_round(sol, errs)]
    if log:
        log(_line(rounds[-1]))
    for _ in range(max_rounds):
        if not sol.success or all(e.position.max(initial=0.0) <= tol for e in errs.values()):
            break
        phases = []
        for pc, spec in zip(cfg.phases, sol.problem.spec.phases, strict=True):
            lengths = np.asarray(spec.mesh_fractions(), float)
            new = refined_mesh(lengths, errs[pc.name], tol, _order(cfg), max_split)
            if len(new) > max_intervals:
                new = lengths
            phases.append(replace(pc, intervals=len(new),
                                  mesh=None if len(new) == len(lengths) and pc.mesh is None
                                  else tuple(float(v) for v in new / new.sum())))
        new_cfg = replace(cfg, phases=tuple(phases))
        if all(a.intervals == b.intervals for a, b in zip(phases, cfg.phases, strict=True)):
            break
        cfg = new_cfg
        sol = solve_jump(cfg, warm_start=from_result(sol.result), progress=progress)
        errs = integration_errors(sol.problem, sol.result)
        rounds.append(_round(sol, errs))
        if log:
            log(_line(rounds[-1]))
    return RefineResult(sol, cfg, errs, tuple(rounds), tol)


def _line(r: RefineRound) -> str:
    n = sum(r.intervals.values())
    worst = max(r.max_error.items(), key=lambda kv: kv[1])
    return (f"refine: {n} intervals, {r.status}, {r.iterations} it, objective "
            f"{r.objective:.4g}, {r.solve_time_s:.1f} s, worst defect {worst[1]:.2e} in "
            f"{worst[0]}")
