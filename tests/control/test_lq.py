"""LQ with prescribed degree of stability against closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg as sla

from catjump_opt.control.lq import is_stabilisable, lqr
from catjump_opt.errors import CatjumpError, ConfigError


def test_double_integrator_closed_form():
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    B = np.array([[0.0], [1.0]])
    res = lqr(A, B, np.eye(2), np.array([[1.0]]))
    s3 = math.sqrt(3.0)
    np.testing.assert_allclose(res.P, [[s3, 1.0], [1.0, s3]], rtol=1e-12)
    np.testing.assert_allclose(res.K, [[1.0, s3]], rtol=1e-12)
    # closed loop s² + √3 s + 1
    np.testing.assert_allclose(sorted(res.eigenvalues.real), [-s3 / 2, -s3 / 2], rtol=1e-10)


@pytest.mark.parametrize("a,b,q,r,d", [(0.0, 1.0, 1.0, 1.0, 0.0), (2.0, 0.5, 3.0, 0.1, 3.0),
                                       (-1.0, 2.0, 0.0, 1.0, 3.0)])
def test_scalar_closed_form(a, b, q, r, d):
    # scalar ARE of (a + d): 2 (a+d) p - p² b²/r + q = 0, stabilising root
    ad = a + d
    p = r / b**2 * (ad + math.sqrt(ad**2 + b**2 * q / r))
    res = lqr([[a]], [[b]], [[q]], [[r]], d)
    assert res.P[0, 0] == pytest.approx(p, rel=1e-10)
    pole = a - b * b * p / r
    assert res.eigenvalues[0].real == pytest.approx(pole, rel=1e-10)
    assert pole < -d


def test_prescribed_degree_moves_every_pole_left_of_minus_d():
    rng = np.random.default_rng(3)
    for _ in range(10):
        A = rng.normal(size=(4, 4))
        B = rng.normal(size=(4, 2))
        for d in (0.0, 1.0, 3.0):
            res = lqr(A, B, np.eye(4), 0.1 * np.eye(2), d)
            assert np.all(res.eigenvalues.real < -d)
            # P solves the Riccati equation of the shifted pair (independent residual)
            Ad = A + d * np.eye(4)
            resid = Ad.T @ res.P + res.P @ Ad - res.P @ B @ np.linalg.solve(
                0.1 * np.eye(2), B.T) @ res.P + np.eye(4)
            assert np.abs(resid).max() < 1e-8 * max(1.0, np.abs(res.P).max())


def test_not_stabilisable_is_refused():
    A = np.diag([1.0, -2.0])
    B = np.array([[0.0], [1.0]])  # the unstable mode is not reachable
    assert not is_stabilisable(A, B)
    with pytest.raises(CatjumpError, match="not stabilisable"):
        lqr(A, B, np.eye(2), [[1.0]])
    # stable but slower than the prescribed degree: also refused
    A2 = np.diag([-1.0, -2.0])
    with pytest.raises(CatjumpError, match="not stabilisable"):
        lqr(A2, B, np.eye(2), [[1.0]], d=3.0)
    assert lqr(A2, B, np.eye(2), [[1.0]], d=0.5).eigenvalues.real.max() < -0.5


def test_bad_inputs_name_the_argument():
    A, B = np.zeros((2, 2)), np.ones((2, 1))
    with pytest.raises(ConfigError, match="^Q"):
        lqr(A, B, np.eye(3), [[1.0]])
    with pytest.raises(ConfigError, match="^R"):
        lqr(A, B, np.eye(2), [[0.0]])
    with pytest.raises(ConfigError, match="^Q"):
        lqr(A, B, [[1.0, 2.0], [0.0, 1.0]], [[1.0]])
    with pytest.raises(ConfigError, match="^d"):
        lqr(A, B, np.eye(2), [[1.0]], d=-1.0)


def test_matches_scipy_for_plain_lqr():
    rng = np.random.default_rng(5)
    A, B = rng.normal(size=(3, 3)), rng.normal(size=(3, 1))
    P = sla.solve_continuous_are(A, B, np.eye(3), np.eye(1))
    np.testing.assert_allclose(lqr(A, B, np.eye(3), np.eye(1)).P, P, rtol=1e-9)
