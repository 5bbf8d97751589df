"""Literature optima: Bryson-Denham (1 and 3 phases), brachistochrone, min-energy jump."""

from __future__ import annotations

import numpy as np
import pytest
from ocp_problems import (
    G0,
    L_BD,
    brachistochrone,
    bryson_denham,
    bryson_denham_3,
    jump_problem,
)
from scipy.optimize import brentq

from catjump_opt.ocp import HermiteSimpson, Radau, solve

TRANSCRIPTIONS = [HermiteSimpson(), Radau(3)]
J_BD = 4.0 / (9.0 * L_BD)  # = 4, Bryson & Ho


@pytest.mark.parametrize("tr", TRANSCRIPTIONS, ids=lambda t: t.name)
def test_bryson_denham_one_phase(tr):
    r = solve(bryson_denham(40), tr)
    assert r.success, r.status
    assert abs(r.objective - J_BD) / J_BD < 1e-3
    seg = r.trajectory.segment("arc")
    assert seg.x[:, 0].max() <= L_BD + 1e-7
    # the constraint is active on [3l, 1 - 3l] = [1/3, 2/3]
    mid = (seg.t > 0.4) & (seg.t < 0.6)
    np.testing.assert_allclose(seg.x[mid, 0], L_BD, atol=1e-4)  # mesh-limited touch
    # free arc: x = l (1 - (1 - t/(3l))^3) on [0, 3l]
    early = seg.t < 0.3
    t = seg.t[early]
    np.testing.assert_allclose(seg.x[early, 0], L_BD * (1 - (1 - t / (3 * L_BD)) ** 3),
                               atol=2e-4)


@pytest.mark.parametrize("tr", TRANSCRIPTIONS, ids=lambda t: t.name)
def test_bryson_denham_three_phases(tr):
    # the objective is flat (quadratic) in the durations: a tight tolerance pins them down
    r = solve(bryson_denham_3(12), tr, options={"tol": 1e-11})
    assert r.success, r.status
    assert abs(r.objective - J_BD) / J_BD < 1e-6
    d = r.durations
    np.testing.assert_allclose([d["rise"], d["on"], d["fall"]], [3 * L_BD, 1 - 6 * L_BD,
                                                                3 * L_BD], atol=2e-5)
    assert sum(d.values()) == pytest.approx(1.0, abs=1e-8)
    traj = r.trajectory
    assert traj.names == ("rise", "on", "fall")
    assert traj.segment("on").t0 == pytest.approx(d["rise"])
    assert traj.tf == pytest.approx(1.0, abs=1e-8)
    # state continuity across both links
    for a, b in (("rise", "on"), ("on", "fall")):
        np.testing.assert_allclose(traj.segment(a).x[-1], traj.segment(b).x[0], atol=1e-8)


def _cycloid_time(x1: float, drop: float, g: float) -> float:
    """Brachistochrone time along the cycloid from rest through (x1, -drop)."""
    phi = brentq(lambda f: (f - np.sin(f)) / (1 - np.cos(f)) - x1 / drop, 1e-6, 2 * np.pi - 1e-6)
    r = drop / (1 - np.cos(phi))
    return phi * np.sqrt(r / g)


@pytest.mark.parametrize("tr,n", [(HermiteSimpson(), 20), (Radau(3), 10)],
                         ids=["hermite-simpson", "radau"])
def test_brachistochrone(tr, n):
    r = solve(brachistochrone(n), tr)
    assert r.success, r.status
    tf_cycloid = _cycloid_time(10.0, 5.0, G0)
    assert tf_cycloid == pytest.approx(1.8016, abs=1e-4)  # dymos' reference value
    assert r.durations["slide"] == pytest.approx(tf_cycloid, abs=2e-4)
    assert r.objective == pytest.approx(tf_cycloid, abs=2e-4)
    seg = r.trajectory.segment("slide")
    # energy conservation v = sqrt(2 g (y0 - y)) holds at the mesh points (interval ends)
    mesh = np.arange(0, seg.t.size, len(tr.x_tau))
    np.testing.assert_allclose(seg.x[mesh, 2],
                               np.sqrt(2 * G0 * np.maximum(10 - seg.x[mesh, 1], 0)), atol=1e-5)


def _jump_cost(w: float, target: float) -> float:
    d, e = target - w, -w
    return 6 * d**2 - 6 * d * e + 2 * e**2


@pytest.mark.parametrize("target,w_max,w_star", [(1.0, np.inf, 1.5), (1.0, 1.0, 1.0),
                                                 (-1.0, np.inf, 0.0)])
def test_link_variable_velocity_jump(target, w_max, w_star):
    r = solve(jump_problem(target, w_max), HermiteSimpson())
    assert r.success, r.status
    assert r.w["kick"][0] == pytest.approx(w_star, abs=1e-6)
    assert r.objective == pytest.approx(_jump_cost(w_star, target), rel=1e-6)
    # the jump is visible at the switch: left = before the impulse, right = after
    left = r.trajectory.sample([1.0], side="left")
    right = r.trajectory.sample([1.0])
    assert left.phase == ("rest",) and right.phase == ("go",)
    assert right.x[0, 1] - left.x[0, 1] == pytest.approx(w_star, abs=1e-6)


@pytest.mark.parametrize("tr", TRANSCRIPTIONS, ids=lambda t: t.name)
def test_brachistochrone_controls_resimulated_with_another_integrator(tr):
    """Feed the densified control to scipy's RK45: the final point is reproduced."""
    from scipy.integrate import solve_ivp

    r = solve(brachistochrone(30), tr, options={"tol": 1e-10})
    d = r.dense(8).segment("slide")

    def rhs(t, s):
        th = np.interp(t, d.t, d.u[:, 0])
        return [s[2] * np.sin(th), -s[2] * np.cos(th), G0 * np.cos(th)]

    sim = solve_ivp(rhs, (0.0, d.tf), [0.0, 10.0, 0.0], rtol=1e-10, atol=1e-10, max_step=0.01)
    np.testing.assert_allclose(sim.y[:2, -1], [10.0, 5.0], atol=1e-4)
    np.testing.assert_allclose(sim.y[2, -1], d.x[-1, 2], atol=1e-4)
