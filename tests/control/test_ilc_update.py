"""ILC (eq. 45-52): exact adjoint, exact discretisation, monotone criterion."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from catjump_opt.control.ilc import (
    LiftedLTI,
    criterion,
    error_weights,
    ilc_update,
    run_ilc,
)
from catjump_opt.errors import ConfigError

RNG = np.random.default_rng(7)


def _system(N=60, t_f=0.4):
    A = np.array([[-3.0, 1.0, 0.0], [0.0, -4.0, 0.5], [0.2, -0.3, -5.0]])
    B = np.array([[1.0, 0.0], [0.0, 1.0], [-0.3, 0.2]])
    return A, B, LiftedLTI.from_continuous(A, B, t_f, N), t_f


def test_adjoint_is_exact():
    _, _, sys, _ = _system()
    for _ in range(5):
        u = RNG.normal(size=(sys.N, 2))
        e = RNG.normal(size=(sys.N, 3))
        lhs = sys.inner(sys.apply(u), e)
        rhs = sys.inner(u, sys.adjoint(e))
        assert lhs == pytest.approx(rhs, rel=1e-10, abs=1e-12)
        assert abs(lhs - rhs) < 1e-8


def test_zoh_discretisation_matches_solve_ivp():
    A, B, sys, t_f = _system(N=20)
    v = RNG.normal(size=(20, 2))
    x0 = np.array([0.3, -0.2, 0.1])
    xs = sys.apply(v, x0)
    t = np.linspace(0, t_f, 21)
    x = x0
    for k in range(20):
        sol = solve_ivp(lambda _t, z, vk=v[k]: A @ z + B @ vk, (t[k], t[k + 1]), x,
                        rtol=1e-11, atol=1e-13)
        x = sol.y[:, -1]
        np.testing.assert_allclose(xs[k], x, atol=1e-9)


def test_weights_formula():
    t = np.array([0.0, 0.2, 0.4])
    W = error_weights(t, 0.4, 5.0, 1.0)
    np.testing.assert_allclose(W[:, 0], np.exp(-5.0 * (0.4 - t)))
    np.testing.assert_allclose(W[-1], 1.0)
    with pytest.raises(ConfigError):
        error_weights(t, 0.4, -1.0, 1.0)


def test_direction_is_minus_half_gradient_and_step_is_line_search():
    _, _, sys, t_f = _system()
    W = error_weights(np.linspace(t_f / sys.N, t_f, sys.N), t_f, 5.0, 1.0)
    w = RNG.normal(size=(sys.N, 3))  # repeating output disturbance

    def e_of(v):
        return -(sys.apply(v) + w)

    v = RNG.normal(size=(sys.N, 2)) * 0.1
    step = ilc_update(sys, W, e_of(v), v)
    dv = RNG.normal(size=v.shape)
    eps = 1e-6
    dJ = (criterion(sys, W, e_of(v + eps * dv)) - criterion(sys, W, e_of(v - eps * dv))) / (2 * eps)
    assert dJ == pytest.approx(-2.0 * sys.inner(step.z, dv), rel=1e-6)
    J = lambda s: criterion(sys, W, e_of(v + s * step.z))  # noqa: E731
    assert J(step.gamma) <= min(J(0.5 * step.gamma), J(1.5 * step.gamma), J(0.0))


def test_criterion_never_increases_on_the_linear_model():
    _, _, sys, t_f = _system()
    W = error_weights(np.linspace(t_f / sys.N, t_f, sys.N), t_f, 5.0, 1.0)
    d = RNG.normal(size=(sys.N, 2)) * 3.0  # repeating input disturbance

    def plant(v):
        return -sys.apply(v + d, np.array([0.2, -0.1, 0.3]))

    res = run_ilc(plant, sys, W, 25)
    assert np.all(np.diff(res.criterion) <= 1e-12 * res.criterion[0])
    assert res.criterion[-1] < 0.5 * res.criterion[0]
