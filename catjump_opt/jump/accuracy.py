"""How well a solved jump obeys the true dynamics *between* collocation points.

The collocation enforces the equations of motion only at its points.  Whether a reference can
be followed depends on what happens in between: this module re-integrates every mesh interval
of every phase with the exact (explicit, KKT) dynamics of the phase's view, starting from the
solution's state at the interval start and applying the solution's torques (interpolated
linearly between its rows, as the tracker does), and compares the result with the solution.

The error of an interval is its *local* defect: each interval restarts on the solution, so the
figures do not accumulate the instability of the stance (an inverted pendulum).  Rule of
thumb for following the jump in :mod:`catjump_opt.track`: position errors below about 1e-3
rad per interval; errors of 1e-2 and more mean the mesh is too coarse for the motion (the
light distal links with joint friction have ~1 ms time constants).

Integration: classical RK4 with ``substeps`` steps per interval (default 40; the stiff links
need steps well below 3 ms, which every mesh here gives).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from catjump_opt.jump.phases import n_torque_states
from catjump_opt.jump.problem import JumpProblem
from catjump_opt.rk4 import linear_input_rk4


@dataclass(frozen=True)
class IntervalErrors:
    """Local integration defects of one phase.

    Attributes
    ----------
    phase : str
    t_start, t_end : ndarray, shape (N,)
        Interval bounds [s] (global time).
    position : ndarray, shape (N,)
        Max-norm of the position error at the interval end [rad, m].
    velocity : ndarray, shape (N,)
        Max-norm of the velocity error at the interval end [rad/s, m/s].
    """

    phase: str
    t_start: np.ndarray
    t_end: np.ndarray
    position: np.ndarray
    velocity: np.ndarray

    def to_dict(self) -> dict:
        return {"phase": self.phase, "t_start": self.t_start.tolist(),
                "t_end": self.t_end.tolist(), "position": self.position.tolist(),
                "velocity": self.velocity.tolist(),
                "max_position": float(self.position.max(initial=0.0)),
                "max_velocity": float(self.velocity.max(initial=0.0))}


def _rk4_step(fd: ca.Function, n: int, p: np.ndarray) -> ca.Function:
    """One RK4 step of ``[q, dq]' = [dq, fd(q, dq, tau)]`` with tau linear over the step."""
    return linear_input_rk4(lambda x, tau: ca.vertcat(x[n:], fd(x[:n], x[n:], tau, p)[0]),
                            2 * n, 6)


def integration_errors(problem: JumpProblem, result, substeps: int = 40,
                       phases=None) -> dict[str, IntervalErrors]:
    """Per phase, the local defect of every mesh interval (see the module docstring).

    Parameters
    ----------
    problem : JumpProblem
    result : catjump_opt.ocp.SolveResult
        A solve of ``problem.spec`` (view coordinates; torques as states or controls).
    substeps : int
        RK4 steps per interval.
    phases : sequence of str, optional
        Only these phases (default all).
    """
    nt = n_torque_states(problem.config)
    out: dict[str, IntervalErrors] = {}
    for pm, spec in zip(problem.phases, problem.spec.phases, strict=True):
        if phases is not None and pm.name not in phases:
            continue
        seg = result.trajectory.segment(pm.name)
        n = pm.n
        p = np.array([result.params[pm.name][k] for k in spec.p_names[: pm.view.n_params]],
                     dtype=float)
        fd = pm.view.forward_dynamics(pm.mode)
        step = _rk4_step(fd, n, p)
        frac = np.asarray(spec.mesh_fractions(), dtype=float)
        T = seg.tf - seg.t0
        edges = seg.t0 + T * np.concatenate([[0.0], np.cumsum(frac)])
        edges[-1] = seg.tf

        def torque(t, seg=seg, n=n):
            x, u, _ = seg.sample(t)
            return x[:, 2 * n: 2 * n + 6] if nt else u

        pos, vel = [], []
        for a, b in zip(edges[:-1], edges[1:], strict=True):
            xa = seg.sample([a])[0][0, : 2 * n]
            xb = seg.sample([b])[0][0, : 2 * n]
            ts = np.linspace(a, b, substeps + 1)
            taus = torque(ts)
            h = (b - a) / substeps
            xx = ca.DM(xa)
            for k in range(substeps):
                xx = step(xx, taus[k], taus[k + 1], h)
            e = np.array(xx).ravel() - xb
            pos.append(np.abs(e[:n]).max())
            vel.append(np.abs(e[n:]).max())
        out[pm.name] = IntervalErrors(pm.name, edges[:-1].copy(), edges[1:].copy(),
                                      np.array(pos), np.array(vel))
    return out
