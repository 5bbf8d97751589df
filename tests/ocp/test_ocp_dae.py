"""A DAE: Cartesian pendulum with the rod-tension multiplier as an algebraic variable."""

from __future__ import annotations

import numpy as np
import pytest
from ocp_problems import G0, pendulum_dae
from scipy.integrate import solve_ivp

from catjump_opt.ocp import HermiteSimpson, Radau, solve

THETA0, HORIZON, LENGTH = 0.8, 1.5, 1.0


def _reference(t):
    sol = solve_ivp(lambda _, s: [s[1], -G0 / LENGTH * np.sin(s[0])], (0, HORIZON),
                    [THETA0, 0.0], t_eval=t, rtol=1e-12, atol=1e-12)
    th, om = sol.y
    lam = (G0 * np.cos(th) + LENGTH * om**2) / LENGTH  # tension / (m L)
    return LENGTH * np.sin(th), -LENGTH * np.cos(th), lam


@pytest.mark.parametrize("tr", [HermiteSimpson(), Radau(3)], ids=lambda t: t.name)
def test_pendulum_dae_matches_minimal_coordinate_ode(tr):
    r = solve(pendulum_dae(30, THETA0, HORIZON, LENGTH), tr)
    assert r.success, r.status
    assert r.max_violation.value < 1e-7
    seg = r.trajectory.segment("swing")
    k = seg.knot
    px, py, lam = _reference(seg.t[k])
    np.testing.assert_allclose(seg.x[k, 0], px, atol=2e-5)
    np.testing.assert_allclose(seg.x[k, 1], py, atol=2e-5)
    np.testing.assert_allclose(seg.z[k, 2], lam, atol=2e-4)
    # the position-level constraint (not imposed, only its 2nd derivative) barely drifts
    drift = np.abs(seg.x[:, 0] ** 2 + seg.x[:, 1] ** 2 - LENGTH**2).max()
    assert drift < 5e-5
