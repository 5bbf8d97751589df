"""Warm starts: identical mesh reuses primal-dual point; other meshes are re-gridded."""

from __future__ import annotations

import pytest
from ocp_problems import brachistochrone, bryson_denham

from catjump_opt.ocp import HermiteSimpson, Radau, from_result, solve


def test_warm_start_same_mesh_is_far_cheaper():
    tr = HermiteSimpson()
    cold = solve(brachistochrone(40), tr)
    assert cold.success
    warm = solve(brachistochrone(40), tr, guess=from_result(cold))
    assert warm.success, warm.status
    assert warm.objective == pytest.approx(cold.objective, abs=1e-8)
    assert cold.iterations >= 8
    assert warm.iterations <= max(2, cold.iterations // 4)


def test_warm_start_bryson_denham_active_constraint():
    tr = Radau(3)
    cold = solve(bryson_denham(30), tr)
    warm = solve(bryson_denham(30), tr, guess=from_result(cold))
    assert warm.success, warm.status
    assert warm.iterations <= max(3, cold.iterations // 3)
    assert warm.objective == pytest.approx(cold.objective, rel=1e-7)


def test_regrid_onto_finer_mesh_and_other_transcription():
    coarse = solve(brachistochrone(10), HermiteSimpson())
    cold = solve(brachistochrone(30), Radau(3))
    regrid = solve(brachistochrone(30), Radau(3), guess=from_result(coarse))
    assert regrid.success, regrid.status
    assert regrid.objective == pytest.approx(cold.objective, abs=1e-8)
    assert regrid.iterations < cold.iterations


def test_guess_from_a_simulated_trajectory():
    """Seed the brachistochrone with a forward simulation (scipy) of a constant angle."""
    import numpy as np
    from scipy.integrate import solve_ivp

    from catjump_opt.ocp import from_trajectory
    from catjump_opt.trajectory import Segment, Trajectory

    th = np.deg2rad(60.0)
    g = 9.80665
    sol = solve_ivp(lambda t, s: [s[2] * np.sin(th), -s[2] * np.cos(th), g * np.cos(th)],
                    (0, 1.8), [0, 10, 0], t_eval=np.linspace(0, 1.8, 50))
    seg = Segment("slide", t=sol.t, x=sol.y.T, u=np.full((50, 1), th), z=np.zeros((50, 0)),
                  knot=np.ones(50, bool), x_names=("x", "y", "v"), u_names=("theta",))
    cold = solve(brachistochrone(30), HermiteSimpson())
    seeded = solve(brachistochrone(30), HermiteSimpson(),
                   guess=from_trajectory(Trajectory((seg,))))
    assert seeded.success and seeded.objective == pytest.approx(cold.objective, abs=1e-8)
    assert seeded.iterations < cold.iterations
