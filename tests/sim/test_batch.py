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
    IntegratorOptions,
    PiecewiseConstantDisturbance,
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
