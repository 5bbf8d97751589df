"""Constraint projection on a Cartesian pendulum (closed-form manifold)."""

from __future__ import annotations

import casadi as ca
import numpy as np

from catjump_opt.sim import ControlSchedule, HybridSystem, IntegratorOptions, Mode, simulate
from catjump_opt.sim.projection import build_projection, constraint_residuals

L, G, MASS = 0.8, 9.81, 2.0


def _residual(q):
    return ca.vertcat(q[0] ** 2 + q[1] ** 2 - L**2)


def _mass(q):
    return MASS * ca.MX.eye(2)


def test_projection_lands_on_circle_and_is_m_orthogonal():
    proj = build_projection(2, _mass, _residual, n_iter=3)
    rng = np.random.default_rng(3)
    for _ in range(5):
        ang = rng.uniform(-np.pi, np.pi)
        q = (L + rng.uniform(-1e-3, 1e-3)) * np.array([np.cos(ang), np.sin(ang)])
        dq = rng.normal(size=2)
        xp = np.array(proj(np.r_[q, dq])).ravel()
        qp, dqp = xp[:2], xp[2:]
        assert abs(np.hypot(*qp) - L) < 1e-14
        # for M = m I the closest point on the circle is the radial one
        np.testing.assert_allclose(qp, L * q / np.linalg.norm(q), atol=1e-12)
        # velocity: tangential component of dq kept, radial removed (closed form)
        n = qp / L
        np.testing.assert_allclose(dqp, dq - n * (n @ dq), atol=1e-12)


def test_projected_cartesian_pendulum_has_no_drift_and_keeps_energy():
    # DAE-free index-reduced pendulum: Lagrange multiplier in closed form, then projection
    xs = ca.SX.sym("x", 4)
    us = ca.SX.sym("u", 1)
    p, v = xs[:2], xs[2:]
    lam = (MASS * ca.dot(v, v) - MASS * G * p[1]) / (L**2)  # tension / length (closed form)
    acc = -lam / MASS * p + ca.vertcat(0, -G)
    f = ca.Function("pend", [xs, us], [ca.vertcat(v, acc)])
    proj = build_projection(2, _mass, _residual)
    drift = constraint_residuals(2, _residual)
    sys_ = HybridSystem((Mode("swing", f, project=proj),), 4, 1)
    x0 = np.array([L, 0.0, 0.0, 0.0])
    res = simulate(sys_, x0, "swing", (0.0, 5.0), integrator=IntegratorOptions(method="rk"),
                   schedule=ControlSchedule.continuous(2e-3))
    worst = max(max(float(a), float(b)) for a, b in (drift(x) for x in res.x))
    assert worst < 1e-12
    E = 0.5 * MASS * (res.x[:, 2] ** 2 + res.x[:, 3] ** 2) + MASS * G * res.x[:, 1]
    assert np.max(np.abs(E - E[0])) < 1e-3 * MASS * G * L  # RK4 at 2 ms, projected
    # without projection the RK4 solution drifts off the circle
    res_free = simulate(HybridSystem((Mode("swing", f),), 4, 1), x0, "swing", (0.0, 5.0),
                        integrator=IntegratorOptions(method="rk"),
                        schedule=ControlSchedule.continuous(2e-3))
    assert max(float(drift(x)[0]) for x in res_free.x) > 1e3 * worst
