"""Synthetic run folders for the plotting tests (written into pytest's ``tmp_path`` only).

A uniquely named helper module (imported by the tests and by ``conftest.py``).
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")

from catjump_opt.io import robot_segment, write_json, write_trajectory_csv  # noqa: E402
from catjump_opt.params import Environment, RobotParams  # noqa: E402
from catjump_opt.trajectory import Trajectory  # noqa: E402

#: (name, t_start, t_end, contact_F, contact_R, impact at start) of the synthetic jump.
JUMP_PHASES = (
    ("push", 0.0, 0.2, None, "floor", False),
    ("flight1", 0.2, 0.35, None, None, False),
    ("kick", 0.35, 0.45, None, "wall", True),
    ("flight2", 0.45, 0.6, None, None, False),
    ("land", 0.6, 0.65, "roof", None, True),
)
JUMP_TAU_MAX = 10.0


def _lerp(a, b, s):
    return (1 - s) * np.asarray(a) + s * np.asarray(b)


def jump_q(t: float, l=(0.09, 0.12, 0.09, 0.15)) -> np.ndarray:
    """A smooth wall-and-roof-like motion satisfying the body constraint exactly.

    The rear chain is given (toe path and angles); the fore chain's toe is placed so that its
    junction coincides with the rear one and ``phi_F4 = phi_R4 - pi``.
    """
    # rear toe path: floor (0.15, 0) -> wall (-0.4, 0.2) -> up toward the roof
    if t <= 0.2:
        toe = np.array([0.15, 0.0])
    elif t <= 0.35:
        s = (t - 0.2) / 0.15
        toe = _lerp([0.15, 0.0], [-0.4, 0.2], s) + np.array([0.0, 0.1 * math.sin(math.pi * s)])
    elif t <= 0.45:
        toe = np.array([-0.4, 0.2])
    else:
        s = (t - 0.45) / 0.2
        toe = _lerp([-0.4, 0.2], [-0.3, 0.52], s)
    w = 2 * math.pi * t / 0.65
    thR = np.array([1.9 - 0.3 * math.sin(w), 0.9 + 0.2 * math.sin(w), -1.2 + 0.3 * math.cos(w),
                    0.5 - 0.2 * math.sin(w)])
    phiR = np.cumsum(thR)
    junction = toe + sum(li * np.array([math.cos(p), math.sin(p)])
                         for li, p in zip(l, phiR, strict=True))
    phiF4 = phiR[3] - math.pi
    thF234 = np.array([0.7 + 0.2 * math.sin(w), -0.8 + 0.2 * math.cos(w), 0.0])
    # choose th_F4 so that phi_F4 is the constrained value, th_F1 free
    thF1 = 1.3 + 0.2 * math.sin(w)
    thF4 = phiF4 - (thF1 + thF234[0] + thF234[1])
    thF = np.array([thF1, thF234[0], thF234[1], thF4])
    phiF = np.cumsum(thF)
    toeF = junction - sum(li * np.array([math.cos(p), math.sin(p)])
                          for li, p in zip(l, phiF, strict=True))
    return np.concatenate([toeF, thF, toe, thR])


def _segments(phases, q_of_t, n_rows, impacts_scale=0.3):
    segs, contacts = [], {}
    h = 1e-6
    for name, t0, t1, cF, cR, impact in phases:
        t = np.linspace(t0, t1, n_rows)
        q = np.array([q_of_t(ti) for ti in t])
        dq = np.array([(q_of_t(ti + h) - q_of_t(ti - h)) / (2 * h) for ti in t])
        if impact:
            dq[0] = impacts_scale * dq[0]  # velocity jump at the first (post-impact) row
        ddq = np.zeros_like(q)
        tau = np.column_stack([8.0 * np.sin(2 * math.pi * (t + 0.1 * j) / 0.65)
                               for j in range(6)])
        f = np.zeros((n_rows, 4))
        if cR == "floor":
            f[:, 2], f[:, 3] = -3.0, 20.0 * (1 - (t - t0) / (t1 - t0)) + 1.0
        if cR == "wall":
            f[:, 2], f[:, 3] = 15.0, 2.0 + 10 * (t - t0)
        if cF == "roof":
            f[:, 0], f[:, 1] = 1.0 + 5 * (t - t0), 12.0
        knot = np.arange(n_rows) % 2 == 0
        segs.append(robot_segment(name, t, q, dq, ddq, tau, f, knot))
        contacts[name] = (cF, cR)
    return Trajectory(tuple(segs)), contacts


def solution_dict(traj: Trajectory, impacts, env: Environment, params: RobotParams,
                  tau_max: float | None = JUMP_TAU_MAX) -> dict:
    """A minimal ``solution.json`` content with the keys the plots read."""
    return {
        "config": {"problem": {"name": "synthetic_jump"}},
        "environment": env.to_dict(),
        "parameters": params.to_dict(),
        "limits": {"tau_max": tau_max} if tau_max is not None else {},
        "phases": [{"name": s.name, "t_start": s.t0, "t_end": s.tf, "duration": s.tf - s.t0}
                   for s in traj.segments],
        "impacts": [{"phase": p, "t": t} for p, t in impacts],
        "solver": {"status": "Solve_Succeeded", "success": True, "iterations": 42,
                   "objective": 1.2345},
    }


def make_jump_run(folder: Path, n_rows: int = 13, csv_name: str = "trajectory.csv",
                  with_json: bool = True, env: Environment | None = None,
                  params: RobotParams | None = None) -> Path:
    """Write the synthetic wall-and-roof jump into ``folder``; returns the folder."""
    env = env or Environment()
    params = params or RobotParams()
    traj, contacts = _segments(JUMP_PHASES, jump_q, n_rows)
    folder.mkdir(parents=True, exist_ok=True)
    write_trajectory_csv(folder / csv_name, traj, contacts)
    if with_json:
        impacts = [(p[0], p[1]) for p in JUMP_PHASES if p[5]]
        write_json(folder / "solution.json", solution_dict(traj, impacts, env, params))
    return folder


#: Linear test motion: q(t) = Q0 + V t on "a" (t in [0, 0.5]), Q1 + W (t - 0.5) on "b"
#: (t in [0.5, 1.25]); at t = 0.5 the rows differ in q, so a sampler must pick one side.
LIN_Q0 = np.linspace(-0.3, 0.4, 12)
LIN_V = np.linspace(0.5, -0.2, 12)
LIN_Q1 = LIN_Q0 + 0.5 * LIN_V + 0.1
LIN_W = np.linspace(-0.4, 0.3, 12)
LIN_TIMES = {"a": np.array([0.0, 0.05, 0.2, 0.21, 0.5]),
             "b": np.array([0.5, 0.9, 1.0, 1.25])}


def linear_q(t: float) -> np.ndarray:
    """The analytic q of the linear motion; at t = 0.5 exactly the post-switch value."""
    return LIN_Q0 + LIN_V * t if t < 0.5 else LIN_Q1 + LIN_W * (t - 0.5)


def make_linear_csv(path: Path) -> Path:
    segs = []
    for name in ("a", "b"):
        t = LIN_TIMES[name]
        if name == "a":
            q = LIN_Q0 + np.outer(t, LIN_V)
            dq = np.tile(LIN_V, (t.size, 1))
        else:
            q = LIN_Q1 + np.outer(t - 0.5, LIN_W)
            dq = np.tile(LIN_W, (t.size, 1))
        segs.append(robot_segment(name, t, q, dq, np.zeros_like(q), np.zeros((t.size, 6)),
                                  np.zeros((t.size, 4)), np.ones(t.size, bool)))
    write_trajectory_csv(path, Trajectory(tuple(segs)), {"a": (None, "floor"), "b": (None, None)})
    return path
