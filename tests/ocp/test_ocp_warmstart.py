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
