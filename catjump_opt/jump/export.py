"""Map a collocation solution (per-phase views) to the robot's redundant coordinates."""

from __future__ import annotations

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
        force_fn = pm.toe_forces()
        N = seg.t.size
        Q, DQ, DDQ, F = (np.zeros((N, 12)), np.zeros((N, 12)), np.zeros((N, 12)),
                         np.zeros((N, 4)))
        for i in range(N):
            qv, dqv, ddqv = seg.x[i, :n], seg.x[i, n : 2 * n], seg.z[i, :n]
            Q[i], DQ[i], DDQ[i] = view.state_to_redundant(qv, dqv, ddqv, p)
            if force_fn is not None:
                fF, fR = force_fn(qv, dqv, seg.z[i, : n + pm.n_lambda], p)
                F[i, 0:2] = np.array(fF).ravel()
                F[i, 2:4] = np.array(fR).ravel()
        params = {k: float(v) for k, v in seg.params.items()}
        tau = seg.x[:, 2 * n : 2 * n + 6] if seg.x.shape[1] > 2 * n else seg.u
        segs.append(robot_segment(pm.name, seg.t, Q, DQ, DDQ, tau, F, seg.knot, params))
    return Trajectory(tuple(segs))


def contacts_of(problem: JumpProblem) -> dict[str, tuple[str | None, str | None]]:
    """Phase name -> (surface of the fore toe, surface of the rear toe)."""
    return {pm.name: (pm.mode.F, pm.mode.R) for pm in problem.phases}
