"""``jump.export.robot_trajectory``: the mapped conversion of a solution's view rows to the
redundant coordinates, against the row-by-row ``CoordinateView.state_to_redundant`` and the
phase's toe-force Function, and the pinned toe on its anchor."""

from __future__ import annotations

import numpy as np

from catjump_opt.jump.export import robot_trajectory
from catjump_opt.model.robot import CHAIN_OFFSET
from catjump_opt.trajectory import Segment, Trajectory


def _view_rows(jp, rng):
    segs, t0 = [], 0.0
    for pm, spec in zip(jp.phases, jp.spec.phases, strict=True):
        n, N = pm.n, 7
        t = t0 + np.linspace(0.0, 0.1, N)
        x = np.hstack([rng.uniform(-0.6, 0.6, (N, n)), rng.uniform(-3.0, 3.0, (N, n)),
                       np.zeros((N, len(spec.x_names) - 2 * n))])
        z = rng.uniform(-50.0, 50.0, (N, len(spec.z_names)))
        u = rng.uniform(-5.0, 5.0, (N, len(spec.u_names)))
        params = {"X": 0.15, "Y": 0.0} if pm.view.pinned else {}
        segs.append(Segment(pm.name, t, x, u, z, np.ones(N, bool), spec.x_names, spec.u_names,
                            spec.z_names, params))
        t0 = t[-1]
    return Trajectory(tuple(segs))


def test_mapped_conversion_equals_the_row_by_row_one(wall_jump):
    jp = wall_jump
    view_traj = _view_rows(jp, np.random.default_rng(5))
    out = robot_trajectory(jp, view_traj)
    for pm in jp.phases:
        vs, rs = view_traj.segment(pm.name), out.segment(pm.name)
        n = pm.n
        p = np.array([vs.params["X"], vs.params["Y"]]) if pm.view.pinned else np.zeros(0)
        forces = pm.toe_forces()
        for i in range(vs.t.size):
            q, dq, ddq = pm.view.state_to_redundant(vs.x[i, :n], vs.x[i, n:2 * n],
                                                    vs.z[i, :n], p)
            np.testing.assert_allclose(rs.x[i, :12], q, atol=1e-12)
            np.testing.assert_allclose(rs.x[i, 12:24], dq, atol=1e-11)
            np.testing.assert_allclose(rs.z[i, :12], ddq, rtol=1e-12, atol=1e-9)
            if forces is not None:
                fF, fR = forces(vs.x[i, :n], vs.x[i, n:2 * n], vs.z[i, :n + pm.n_lambda], p)
                f = np.concatenate([np.array(fF).ravel(), np.array(fR).ravel()])
                np.testing.assert_allclose(rs.z[i, 12:16], f, rtol=1e-12, atol=1e-9)
            else:
                assert not np.any(rs.z[i, 12:16])
        if pm.view.pinned:  # the pinned toe sits on its anchor on every row
            o = CHAIN_OFFSET[pm.view.pinned]
            np.testing.assert_allclose(rs.x[:, o:o + 2], np.tile(p, (vs.t.size, 1)),
                                       atol=1e-12)
