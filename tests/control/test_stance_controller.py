"""Stance controller eq. 31: closed form against a constrained least-squares solve."""

from __future__ import annotations

import numpy as np
import pytest

from catjump_opt.control.stance import StanceController, min_norm_input
from catjump_opt.errors import ConfigError, SingularityError
from catjump_opt.model.reduced import StanceModel


def _kkt(J_a, r, xad):
    """min |xad - u|² s.t. J_a u = r, by the KKT system (an independent derivation)."""
    K = np.block([[2 * np.eye(2), J_a[:, None]], [J_a[None, :], np.zeros((1, 1))]])
    rhs = np.concatenate([2 * xad, [r]])
    return np.linalg.solve(K, rhs)[:2]


def test_closed_form_equals_kkt_solution():
    rng = np.random.default_rng(0)
    for _ in range(20):
        J_a, r, xad = rng.normal(size=2), rng.normal(), rng.normal(size=2)
        u = min_norm_input(J_a, r, xad)
        np.testing.assert_allclose(u, _kkt(J_a, r, xad), rtol=1e-10, atol=1e-12)
        assert J_a @ u == pytest.approx(r, rel=1e-12)


def test_controller_imposes_desired_xp_velocity_exactly():
    model = StanceModel.from_robot()
    ctrl = StanceController(model, (1.75, 0.10, 1.57))
    x, L = np.array([1.42, 1.09, 1.70]), -0.3
    xd, _ = model.rhs(x, L, ctrl(x, L))
    assert xd[0] == pytest.approx(-20.0 * (1.42 - 1.75), rel=1e-10)


def test_printed_sign_diverges_converging_sign_converges():
    """xdot = +K (x - x_f) grows the error; the implemented -K shrinks it."""
    model = StanceModel.from_robot()
    x_f = np.array([1.75, 0.10, 1.57])
    ctrl = StanceController(model, tuple(x_f))
    x = np.array([1.70, 0.10, 1.57])
    v = ctrl.desired_velocity(x)
    assert v[0] * (x[0] - x_f[0]) < 0  # moves towards x_f
    printed = +np.array(ctrl.Kp) * (x - x_f)
    assert printed[0] * (x[0] - x_f[0]) > 0  # moves away


def test_singular_and_bad_config():
    with pytest.raises(SingularityError):
        min_norm_input(np.zeros(2), 1.0, np.zeros(2))
    model = StanceModel.from_robot()
    with pytest.raises(ConfigError, match="Kp"):
        StanceController(model, (1.0, 0.0, 1.0), Kp=(1.0, -1.0, 1.0))
    with pytest.raises(ConfigError, match="x_f"):
        StanceController(model, (1.0, 0.0))
