"""The speed benchmark scenario, the JIT path and the model-KKT dynamics path."""

from __future__ import annotations

import math
import shutil

import casadi as ca
import numpy as np
import pytest

from catjump_opt.errors import ConfigError
from catjump_opt.model.coordinates import build_view
from catjump_opt.params import ChainParams, RobotParams
from catjump_opt.sim import (
    ControlSchedule,
    Guard,
    HybridSystem,
    IntegratorOptions,
    Mode,
    Simulator,
)
from catjump_opt.sim.benchmark import robot_speed_benchmark
from catjump_opt.sim.robot import build_robot_hybrid


def test_benchmark_scenario_runs_at_fixed_rate_without_events_or_drift():
    rep = robot_speed_benchmark(duration=0.05, method="rk4", jit=False)
    assert rep.n_steps == 50 and rep.n_events == 0
    assert rep.max_drift < 1e-8
    assert rep.realtime_factor == pytest.approx(0.05 / rep.wall_time)
    assert rep.cpu_realtime_factor == pytest.approx(0.05 / rep.cpu_time)
    batched = robot_speed_benchmark(duration=0.05, method="rk4", jit=False, compiled=True,
                                    batch=10)
    assert batched.n_steps == 50 and batched.n_events == 0 and batched.max_drift < 1e-8


@pytest.mark.skipif(shutil.which("gcc") is None, reason="JIT needs a C compiler")
def test_jit_step_gives_the_same_trajectory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # nothing may land in the working directory either
    xs = ca.SX.sym("x", 2)
    us = ca.SX.sym("u", 1)
    f = ca.Function("pend", [xs, us], [ca.vertcat(xs[1], -9.81 / 0.5 * ca.sin(xs[0]) + us[0])])
    g = ca.Function("g", [xs, us], [xs[0]])
    sys_ = HybridSystem((Mode("swing", f, (Guard("cross", g, 0),)),), 2, 1)

    def run(jit):
        opts = IntegratorOptions(method="rk4", jit=jit, jit_dir=str(tmp_path))
        return Simulator(sys_, opts).run(np.array([1.0, 0.0]), "swing", (0.0, 2.0),
                                         lambda t, x, m: np.array([0.1]),
                                         ControlSchedule.zoh(200))

    a, b = run(False), run(True)
    assert len(a.events) >= 2
    np.testing.assert_allclose(b.x, a.x, atol=1e-12)
    np.testing.assert_allclose([e.t for e in b.events], [e.t for e in a.events], atol=1e-12)
    built = [p.name for p in tmp_path.iterdir()]
    assert built and all(name.startswith("catjump_jit_") for name in built)


def test_model_kkt_path_gives_the_same_touchdown():
    params = RobotParams(fore=ChainParams(V=(0, 0, 0, 0)), rear=ChainParams(V=(0, 0, 0, 0)))
    view = build_view("minimal", params)
    qm = np.array([0.3, 0.0, np.pi + 0.05, -1.2, 1.6, -1.0, 1.2, -1.6, 1.0])
    q, dq = view.state_to_redundant(qm, np.zeros(9))
    x0 = np.concatenate([np.array(q).ravel(), np.array(dq).ravel()])
    x0[[1, 7]] += 0.05 - min(x0[1], x0[7])
    t_exp = math.sqrt(2 * min(x0[1], x0[7]) / params.g)
    out = {}
    for dyn in ("sx", "model"):
        hy = build_robot_hybrid(params, dynamics=dyn)
        res = Simulator(hy.system, IntegratorOptions(method="rk4")).run(
            x0, "flight", (0.0, 0.12), schedule=ControlSchedule.zoh(1000))
        out[dyn] = res
        assert abs(res.events[0].t - t_exp) < 1e-6
    np.testing.assert_allclose(out["sx"].x_final, out["model"].x_final, atol=1e-8)
    with pytest.raises(ConfigError, match="sim.dynamics"):
        build_robot_hybrid(params, dynamics="explicit")
    with pytest.raises(ConfigError, match="sim.n_projection_iter"):
        build_robot_hybrid(params, n_projection_iter=-1)


def test_tracking_speed_times_repeated_runs_of_the_same_jump(tmp_path):
    import statistics

    from catjump_opt.sim.benchmark import main, tracking_speed
    from catjump_opt.track.reference import load_reference
    from catjump_opt.track.runner import RunSettings
    from catjump_opt.track.synthetic import write_synthetic_run

    run = write_synthetic_run(tmp_path / "run")
    r = tracking_speed(run, runs=3, settings=RunSettings(jit=False))
    t_end = load_reference(run, 1e-3).t_end
    assert math.isclose(r.simulated, t_end, rel_tol=0, abs_tol=1e-12)  # every run reached it
    assert len(r.cpu_times) == 3 and min(r.cpu_times) > 0
    assert r.best == r.simulated / min(r.cpu_times)
    assert r.median == r.simulated / statistics.median(r.cpu_times)
    assert r.n_events >= 1  # the roof touchdown
    assert r.n_periods >= math.floor(t_end / 1e-3)  # 1 ms periods (+ the events' pieces)
    assert r.n_calls < r.n_periods / 3  # batched
    for bad in (0, 2.5, True):
        with pytest.raises(ConfigError, match="runs"):
            tracking_speed(run, runs=bad)
    with pytest.raises(ConfigError, match="runs"):
        main([str(run), "--runs", "0"])
