"""Transcription building blocks against polynomial exactness (closed forms)."""

from __future__ import annotations

import numpy as np
import numpy.polynomial.legendre as leg
import pytest

from catjump_opt.ocp import HermiteSimpson, Radau


def _eval(tr, X, F, h=1.0):
    return np.asarray(tr.defects(np.asarray(X), np.asarray(F), h), dtype=float).ravel()


@pytest.mark.parametrize("d", [1, 2, 3, 5])
def test_radau_points_are_roots_of_the_radau_polynomial(d):
    tau = np.array(Radau(d).uz_tau)
    # right Radau points on [-1, 1] (s = 1 included) are the roots of P_d - P_{d-1}
    s = 2 * tau - 1
    c = np.zeros(d + 1)
    c[d - 1] = -1
    c[d] = 1
    np.testing.assert_allclose(leg.legval(s, c), 0, atol=1e-12)
    assert tau[-1] == pytest.approx(1.0)


@pytest.mark.parametrize("d", [1, 2, 3, 4])
def test_radau_quadrature_exact_to_degree_2d_minus_2(d):
    tr = Radau(d)
    tau, w = np.array(tr.uz_tau), np.array(tr.weights)
    for k in range(2 * d - 1):
        assert w @ tau**k == pytest.approx(1 / (k + 1), abs=1e-13)
    assert abs(w @ tau ** (2 * d - 1) - 1 / (2 * d)) > 1e-6


@pytest.mark.parametrize("d", [2, 3, 4])
def test_radau_defects_vanish_on_polynomials_of_degree_d(d):
    tr = Radau(d)
    nodes = np.array(tr.x_tau + (1.0,))
    tau = np.array(tr.uz_tau)
    coef = np.arange(1.0, d + 2)  # x(t) = sum c_k t^k, degree d
    x = np.polyval(coef[::-1], nodes)[None, :]
    f = np.polyval(np.polyder(coef[::-1]), tau)[None, :]
    np.testing.assert_allclose(_eval(tr, x, f), 0, atol=1e-11)
    # a polynomial of degree d+1 is not reproduced
    c2 = np.append(coef, 1.0)
    x2 = np.polyval(c2[::-1], nodes)[None, :]
    f2 = np.polyval(np.polyder(c2[::-1]), tau)[None, :]
    assert np.abs(_eval(tr, x2, f2)).max() > 1e-3


def test_hermite_simpson_defects_exact_for_cubics_and_interpolates_them():
    tr = HermiteSimpson()
    p = np.array([2.0, -1.0, 0.5, 3.0])  # 2t^3 - t^2 + 0.5t + 3
    h = 0.7
    t = h * np.array([0.0, 0.5, 1.0])
    X = np.polyval(p, t)[None, :]
    F = np.polyval(np.polyder(p), t)[None, :]
    np.testing.assert_allclose(_eval(tr, X, F, h), 0, atol=1e-13)
    tau = np.linspace(0, 1, 11)
    x, u, z = tr.interpolate(X, X, np.zeros((0, 3)), F, tau, h)
    np.testing.assert_allclose(x[:, 0], np.polyval(p, h * tau), atol=1e-13)
    assert u.shape == (11, 1) and z.shape == (11, 0)
    # Simpson is exact for cubic f; for x = t^5 the first defect is -h^5/24
    X5 = (t**5)[None, :]
    F5 = (5 * t**4)[None, :]
    assert _eval(tr, X5, F5, h)[0] == pytest.approx(-(h**5) / 24, rel=1e-12)


def test_layout_properties():
    hs, r3 = HermiteSimpson(), Radau(3)
    assert hs.shares_end_uz and not r3.shares_end_uz
    assert sum(hs.weights) == pytest.approx(1.0)
    assert sum(r3.weights) == pytest.approx(1.0)
    assert len(hs.defect_names) == 2 and len(r3.defect_names) == 3
    assert r3.uz_x_col == (1, 2, 3)
