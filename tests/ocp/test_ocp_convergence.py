"""Observed order of accuracy on an LQ problem with a closed-form solution."""

from __future__ import annotations

import numpy as np
import pytest
from ocp_problems import lq

from catjump_opt.ocp import HermiteSimpson, Radau, solve

HORIZON = 2.0
TIGHT = {"tol": 1e-13, "acceptable_tol": 1e-13}


def _errors(tr, meshes):
    ex, ej = [], []
    for n in meshes:
        r = solve(lq(n, HORIZON), tr, options=TIGHT)
        assert r.success, r.status
        seg = r.trajectory.segment("lq")
        mesh = np.arange(0, seg.t.size, len(tr.x_tau))  # interval end points
        x_exact = np.cosh(HORIZON - seg.t[mesh]) / np.cosh(HORIZON)
        ex.append(np.abs(seg.x[mesh, 0] - x_exact).max())
        ej.append(abs(r.objective - 0.5 * np.tanh(HORIZON)))
    return np.array(ex), np.array(ej)


def _slope(meshes, err):
    return -np.polyfit(np.log(np.asarray(meshes, dtype=float)), np.log(err), 1)[0]


@pytest.mark.parametrize("tr,meshes,order", [
    (HermiteSimpson(), (4, 8, 16, 32), 4),
    (Radau(2), (4, 8, 16, 32), 3),
    (Radau(3), (2, 4, 8, 16), 5),
], ids=["hermite-simpson", "radau2", "radau3"])
def test_state_and_objective_converge_at_expected_order(tr, meshes, order):
    ex, ej = _errors(tr, meshes)
    assert np.all(np.diff(ex) < 0) and np.all(np.diff(ej) < 0)
    assert _slope(meshes, ex) > order - 0.5
    assert _slope(meshes, ej) > order - 0.5


def test_dense_output_uses_interpolant_of_the_transcription():
    r = solve(lq(16, HORIZON), HermiteSimpson(), options=TIGHT)
    d = r.dense(10).segment("lq")
    assert d.t.size > 10 * 16
    assert np.all(np.diff(d.t) > 0)
    x_exact = np.cosh(HORIZON - d.t) / np.cosh(HORIZON)
    # the cubic Hermite interpolant (slopes from the O(h^2) controls) between the points
    assert np.abs(d.x[:, 0] - x_exact).max() < 3e-5
    # knot rows carry the raw solution values
    raw = r.trajectory.segment("lq")
    np.testing.assert_allclose(np.interp(raw.t, d.t[d.knot], d.x[d.knot, 0]), raw.x[:, 0],
                               atol=1e-14)
    # a linear interpolation of the raw rows is visibly worse (sanity of the comparison)
    lin = raw.sample(d.t)[0][:, 0]
    assert np.abs(lin - x_exact).max() > 10 * np.abs(d.x[:, 0] - x_exact).max()


def test_dense_output_radau_controls():
    r = solve(lq(8, HORIZON), Radau(3), options=TIGHT)
    d = r.dense(6).segment("lq")
    x_exact = np.cosh(HORIZON - d.t) / np.cosh(HORIZON)
    u_exact = -np.tanh(HORIZON - d.t) * x_exact
    assert np.abs(d.x[:, 0] - x_exact).max() < 1e-5
    assert np.abs(d.u[:, 0] - u_exact).max() < 1e-3
    # only the phase's very first row lacks a collocated control
    assert not d.knot[0] and d.knot[-1]
