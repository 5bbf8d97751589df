"""Map a collocation solution (per-phase views) to the robot's redundant coordinates."""

from __future__ import annotations

import casadi as ca
import numpy as np

from catjump_opt.io import robot_segment
from catjump_opt.jump.problem import JumpProblem
from catjump_opt.trajectory import Trajectory


def robot_trajectory(problem: JumpProblem, view_traj: Trajectory) -> Trajectory:
    """Redundant-coordinate trajectory (``catjump_opt.io`` layout) from a solution.

    ``view_traj`` has one segment per phase in the phase's own view coordinates
    (``x = [q_v, dq_v]``, ``u = tau``, ``z = ddq_v``; or ``x = [q_v, dq_v, tau]``,
    ``u = dtau/dt`` with torque states), e.g. ``SolveResult.dense(n)``.
    Toe forces are evaluated from the stance phases' Newton law; they are zero in flight.
    """
    segs = []
    for pm in problem.phases:
        seg = view_traj.segment(pm.name)
        view = pm.view
        n = view.n
        p = np.array([seg.params[k] for k in ("X", "Y")]) if view.pinned else np.zeros(0)
        N = seg.t.size
        qv, dqv, zz = seg.x[:, :n].T, seg.x[:, n: 2 * n].T, seg.z[:, : n + pm.n_lambda].T
        Q, DQ, DDQ = (np.array(v).T for v in _to_redundant(view).map(N)(qv, dqv, zz[:n], p))
        F = np.zeros((N, 4))
        force_fn = pm.toe_forces()
        if force_fn is not None:
            fF, fR = force_fn.map(N)(qv, dqv, zz, p)
            F[:, 0:2] = np.array(fF).T
            F[:, 2:4] = np.array(fR).T
        params = {k: float(v) for k, v in seg.params.items()}
        tau = seg.x[:, 2 * n : 2 * n + 6] if seg.x.shape[1] > 2 * n else seg.u
        segs.append(robot_segment(pm.name, seg.t, Q, DQ, DDQ, tau, F, seg.knot, params))
    return Trajectory(tuple(segs))


def _to_redundant(view) -> ca.Function:
    """``(q_v, dq_v, ddq_v, p) -> (q, dq, ddq)`` (12 each) of a view, one column per row: the
    same map as ``view.state_to_redundant``, as one Function to map over a segment's rows."""
    qv, dqv, ddqv = (ca.SX.sym(k, view.n) for k in ("qv", "dqv", "ddqv"))
    p = ca.SX.sym("p", view.n_params)
    T = view.T(qv, p)
    return ca.Function("to_redundant", [qv, dqv, ddqv, p],
                       [view.to_redundant(qv, p), T @ dqv, T @ ddqv + view.dT_dq(qv, dqv, p)])


def contacts_of(problem: JumpProblem) -> dict[str, tuple[str | None, str | None]]:
    """Phase name -> (surface of the fore toe, surface of the rear toe)."""
    return {pm.name: (pm.mode.F, pm.mode.R) for pm in problem.phases}
