"""Batched ZOH stepping (CompiledController) reproduces period-by-period stepping."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from catjump_opt.errors import ConfigError
from catjump_opt.params import ChainParams, RobotParams
from catjump_opt.sim import (
    CompiledController,
    ControlSchedule,
    Guard,
    HybridSystem,
    IntegratorOptions,
    Mode,
    PiecewiseConstantDisturbance,
    Reset,
    RunOptions,
    Simulator,
)
from catjump_opt.sim.benchmark import MODE, standing_state, static_torques
from catjump_opt.sim.robot import build_robot_hybrid

IDX = [3, 4, 5, 9, 10, 11]


def _p_control(x0, tau, kp):
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", 24)
    u = ca.DM(tau) + kp * (ca.DM(x0[IDX]) - x[IDX]) + 0.01 * ca.sin(50 * t)
    return CompiledController(ca.Function("p", [t, x], [u]))


@pytest.fixture(scope="module")
def hy():
    free = ChainParams(V=(0, 0, 0, 0))
    return build_robot_hybrid(RobotParams(fore=free, rear=free))


def test_batched_run_equals_single_steps_through_events(hy):
    x0 = standing_state(hy)
    tau0 = static_torques(hy, x0)
    # an unbalanced torque tips the undamped robot: toes lift and land again, so the batches
    # must stop at every event and hand the period over to the single-step path
    ctrl = _p_control(x0, tau0 + np.array([0.5, 0, 0, 0, 0, 0]), 0.2)
    sim = Simulator(hy.system, IntegratorOptions(method="rk4"))
    dist = PiecewiseConstantDisturbance(nu=6, bound=0.05, period=0.005, seed=3, t_end=1.0)
    runs = {}
    for batch in (0, 7, 50):
        runs[batch] = sim.run(x0, MODE, (0.0, 0.4), ctrl, ControlSchedule.zoh(1000),
                              disturbance=dist, options=RunOptions(batch=batch))
    ref = runs[0]
    assert len(ref.events) >= 2
    for batch in (7, 50):
        r = runs[batch]
        assert [e.name for e in r.events] == [e.name for e in ref.events]
        np.testing.assert_allclose([e.t for e in r.events], [e.t for e in ref.events],
                                   atol=1e-12)
        assert r.mode == ref.mode
        np.testing.assert_allclose(r.t, ref.t, atol=1e-12)
        np.testing.assert_allclose(r.x, ref.x, atol=1e-10)
        np.testing.assert_allclose(r.u, ref.u, atol=1e-10)
        assert r.n_calls < ref.n_calls  # it really batched


def test_compiled_controller_validation():
    with pytest.raises(ConfigError, match="controller"):
        CompiledController(lambda t, x: x)
    t = ca.SX.sym("t", 2)
    x = ca.SX.sym("x", 3)
    with pytest.raises(ConfigError, match="t"):
        CompiledController(ca.Function("c", [t, x], [x]))
    with pytest.raises(ConfigError, match="sim.batch"):
        RunOptions(batch=-1)


def test_batched_bouncing_ball_matches_analytic_and_single_steps():
    g, e, h0 = 9.81, 0.7, 1.0
    xs = ca.SX.sym("x", 2)
    us = ca.SX.sym("u", 1)
    f = ca.Function("ball", [xs, us], [ca.vertcat(xs[1], -g + us[0])])
    gap = ca.Function("gap", [xs, us], [xs[0]])

    def bounce(xm, u):
        return Reset(np.array([xm[0], -e * xm[1]]))

    sys_ = HybridSystem((Mode("air", f, (Guard("floor", gap, -1, "air", bounce),)),), 2, 1)
    t = ca.SX.sym("t")
    zero = CompiledController(ca.Function("zero", [t, xs], [0 * xs[0]]))
    sim = Simulator(sys_, IntegratorOptions(method="rk4"))
    runs = {b: sim.run(np.array([h0, 0.0]), "air", (0.0, 2.0), zero, ControlSchedule.zoh(200),
                       options=RunOptions(batch=b)) for b in (0, 25)}
    v1 = np.sqrt(2 * g * h0)
    expected = [v1 / g]
    while expected[-1] < 2.0:
        expected.append(expected[-1] + 2 * e ** len(expected) * v1 / g)
    got = [ev.t for ev in runs[25].events]
    np.testing.assert_allclose(got, expected[: len(got)], atol=1e-9)
    assert len(got) == sum(te < 2.0 for te in expected)
    np.testing.assert_allclose(runs[25].x, runs[0].x, atol=1e-12)
    assert runs[25].n_calls < runs[0].n_calls
