"""TVLQR recursion against closed forms and independent solvers."""

import math

import numpy as np
import pytest
import scipy.linalg as sla

from catjump_opt.control.tvlqr import (
    TVLQRWeights,
    expm_taylor,
    riccati_step,
    tv_riccati,
    zoh_discretise,
)
from catjump_opt.errors import ConfigError


def test_expm_taylor_matches_scipy():
    rng = np.random.default_rng(3)
    for scale in (1e-3, 0.3, 5.0, 80.0):
        X = rng.standard_normal((20, 20)) * scale
        E = sla.expm(X)
        assert np.abs(expm_taylor(X) - E).max() <= 1e-12 * np.abs(E).max()


def test_zoh_of_double_integrator_is_exact():
    h = 0.013
    Ad, Bd = zoh_discretise(np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]]), h)
    np.testing.assert_allclose(Ad, [[1.0, h], [0.0, 1.0]], atol=1e-15)
    np.testing.assert_allclose(Bd, [[h * h / 2], [h]], atol=1e-15)


def test_double_integrator_gain_tends_to_continuous_closed_form():
    """Long horizon, small step: K -> [sqrt(q1/r), sqrt(q2/r + 2 sqrt(q1/r))]."""
    q1, q2, r = 4.0, 1.0, 0.25
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    B = np.array([[0.0], [1.0]])
    K_exact = np.array([math.sqrt(q1 / r), math.sqrt(q2 / r + 2 * math.sqrt(q1 / r))])
    errs = []
    for h in (2e-3, 1e-3):
        N = int(round(8.0 / h))
        _, K = tv_riccati(np.repeat(A[None], N, 0), np.repeat(B[None], N, 0), np.full(N - 1, h),
                          np.diag([q1, q2]), np.array([[r]]), np.zeros((2, 2)))
        errs.append(np.abs(K[0, 0] - K_exact).max() / np.abs(K_exact).max())
    assert errs[1] < 3e-3
    assert 1.7 < errs[0] / errs[1] < 2.3  # first order in h: a discretisation, not a bug


def test_steady_state_equals_discrete_are():
    """The recursion's fixed point is scipy's discrete ARE of the ZOH model (independent)."""
    A = np.array([[0.0, 1.0], [-2.0, -0.3]])
    B = np.array([[0.0], [1.5]])
    h, Q, R = 0.01, np.diag([3.0, 0.5]), np.array([[0.2]])
    Ad, Bd = zoh_discretise(A, B, h)
    P = np.zeros((2, 2))
    for _ in range(20000):
        P, K = riccati_step(P, Ad, Bd, Q * h, R * h)
    P_are = sla.solve_discrete_are(Ad, Bd, Q * h, R * h)
    np.testing.assert_allclose(P, P_are, rtol=1e-9)
    K_are = np.linalg.solve(R * h + Bd.T @ P_are @ Bd, Bd.T @ P_are @ Ad)
    np.testing.assert_allclose(K, K_are, rtol=1e-9)


def test_scalar_finite_horizon_matches_riccati_ode_solution():
    """xdot = a x + b u, cost ∫ q x² + r u² + pf x(T)²: closed-form p(0)."""
    a, b, q, r, pf, T = 0.7, 2.0, 3.0, 0.5, 10.0, 1.5
    beta = b * b / r
    disc = math.sqrt(a * a + beta * q)
    p_plus, p_minus = (a + disc) / beta, (a - disc) / beta
    C = (pf - p_plus) / (pf - p_minus)
    e = math.exp(-beta * (p_plus - p_minus) * T)
    p0 = (p_plus - C * p_minus * e) / (1 - C * e)
    h = 1e-4
    N = int(round(T / h)) + 1
    P, K = tv_riccati(np.full((N, 1, 1), a), np.full((N, 1, 1), b), np.full(N - 1, h),
                      np.array([[q]]), np.array([[r]]), np.array([[pf]]))
    assert P[-1, 0, 0] == pf
    assert abs(P[0, 0, 0] - p0) / p0 < 1e-3
    assert abs(K[0, 0, 0] - b * p0 / r) / (b * p0 / r) < 2e-3


def test_weights_validation_names_the_key():
    with pytest.raises(ConfigError, match="tvlqr.r"):
        TVLQRWeights(r=0.0)
    with pytest.raises(ConfigError, match="tvlqr.q_pos"):
        TVLQRWeights(q_pos=-1.0)
