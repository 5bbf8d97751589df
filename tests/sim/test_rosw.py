"""The Rosenbrock-W scheme (``IntegratorOptions(method="rosw")``): order, stiff stability and
the robot's friction solve, against closed forms and an independent numpy computation."""

import casadi as ca
import numpy as np
import pytest
from sim_helpers import oscillator

from catjump_opt.model.robot import build_robot_model
from catjump_opt.params import Environment, RobotParams
from catjump_opt.sim import IntegratorOptions
from catjump_opt.sim.fast_dynamics import friction_solve_sx
from catjump_opt.sim.integrators import Stepper
from catjump_opt.sim.robot import all_contact_modes


def _exact(c: float, w: float, t: float) -> np.ndarray:
    lam = np.roots([1.0, c, w**2])
    A = np.array([[1, 1], lam])
    a = np.linalg.solve(A, [1.0, 0.0])
    y = np.real(a @ np.exp(lam * t))
    v = np.real((a * lam) @ np.exp(lam * t))
    return np.array([y, v])


def _integrate(stepper: Stepper, h: float, t_end: float) -> np.ndarray:
    x = np.array([1.0, 0.0])
    for _ in range(int(round(t_end / h))):
        x = stepper.step(x, np.zeros(1), h)[0]
    return x


@pytest.mark.parametrize("with_t", [True, False])
def test_rosw_is_third_order_with_any_jacobian_approximation(with_t):
    """A W-method: order 3 whether ``T`` is the damping (here exact) or zero."""
    c, w = 2.0, 10.0
    dyn, stiff = oscillator(c, w)
    st = Stepper(dyn, None, IntegratorOptions(method="rosw"), "osc",
                 stiff_fn=stiff if with_t else None)
    ref = _exact(c, w, 1.0)
    e1 = np.abs(_integrate(st, 1e-2, 1.0) - ref).max()
    e2 = np.abs(_integrate(st, 5e-3, 1.0) - ref).max()
    assert 2.7 < np.log2(e1 / e2) < 3.5, (e1, e2)


def test_rosw_is_stable_on_stiff_friction_where_rk4_diverges():
    """Damping with a 1/3 ms time constant (the robot's distal joints) at 1 ms steps."""
    c, w = 3000.0, 10.0
    dyn, stiff = oscillator(c, w)
    rosw = Stepper(dyn, None, IntegratorOptions(method="rosw"), "osc", stiff_fn=stiff)
    rk4 = Stepper(dyn, None, IntegratorOptions(method="rk4"), "osc")
    ref = _exact(c, w, 0.5)
    x = _integrate(rosw, 1e-3, 0.5)
    assert np.abs(x - ref).max() < 1e-3 * np.abs(ref).max()
    assert not np.abs(_integrate(rk4, 1e-3, 0.5)).max() < 1e3  # RK4 blows up


def test_friction_solve_matches_the_dense_linear_algebra():
    """``(I - hg T)^-1 (r + T s)`` with ``T = [[0, 0], [0, -W D]]`` built with numpy."""
    model = build_robot_model(RobotParams(), Environment())
    rng = np.random.default_rng(0)
    q = ca.SX.sym("q", 12)
    for mode in all_contact_modes()[::3]:
        J = ca.vertcat(model.Jb(q), ca.DM(model.contact_jacobian(mode)))
        MJ = ca.Function("mj", [q], [model.M(q), J])
        x0 = np.r_[rng.normal(size=12) * 0.3, rng.normal(size=12)]
        M, Jn = (np.array(v) for v in MJ(x0[:12]))
        Mi = np.linalg.inv(M)
        W = Mi - Mi @ Jn.T @ np.linalg.solve(Jn @ Mi @ Jn.T, Jn @ Mi)
        D = np.diag(np.array(model.friction_vector(mode)).ravel())
        T = np.zeros((24, 24))
        T[12:, 12:] = -W @ D
        hg, r, s = 4e-4, rng.normal(size=24), rng.normal(size=24) * 1e-3
        want = np.linalg.solve(np.eye(24) - hg * T, r + T @ s)
        got = np.array(friction_solve_sx(model, mode)(x0, hg, r, s)).ravel()
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9 * np.abs(want).max())
