"""The generic hybrid engine on systems with closed-form solutions (no robot needed)."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from catjump_opt.errors import ConfigError, SimulationError
from catjump_opt.sim import (
    ControlSchedule,
    Guard,
    HybridSystem,
    IntegratorOptions,
    Mode,
    Reset,
    RunOptions,
    Simulator,
    simulate,
)

G = 9.81


def _ball_dynamics() -> ca.Function:
    x = ca.SX.sym("x", 2)  # [height y (m), velocity v (m/s)]
    u = ca.SX.sym("u", 1)  # extra vertical acceleration (m/s^2)
    return ca.Function("ball", [x, u], [ca.vertcat(x[1], -G + u[0])])


def _height_guard() -> ca.Function:
    x = ca.SX.sym("x", 2)
    u = ca.SX.sym("u", 1)
    return ca.Function("gap", [x, u], [x[0]])


def _ball(e: float, terminal: bool = False) -> HybridSystem:
    def bounce(xm: np.ndarray, u: np.ndarray) -> Reset:
        return Reset(np.array([xm[0], -e * xm[1]]), impulse=np.array([-(1 + e) * xm[1]]))

    guard = Guard("floor", _height_guard(), direction=-1, next_mode="flight",
                  reset=None if terminal else bounce, terminal=terminal, kind="touchdown")
    return HybridSystem((Mode("flight", _ball_dynamics(), (guard,)),), nx=2, nu=1)


@pytest.mark.parametrize("method", ["cvodes", "rk", "collocation", "rk4"])
def test_drop_with_zero_restitution_stops_at_analytic_time(method):
    h0 = 0.7
    res = simulate(_ball(0.0, terminal=True), np.array([h0, 0.0]), "flight", (0.0, 2.0),
                   integrator=IntegratorOptions(method=method, n_substeps=2),
                   schedule=ControlSchedule.continuous(1e-2))
    assert res.status == "terminal_event"
    t_hit = math.sqrt(2 * h0 / G)
    assert abs(res.t_final - t_hit) < 1e-8
    assert abs(res.events[0].t - t_hit) < 1e-8
    assert abs(res.x_final[0]) < 1e-7  # on the floor
    assert res.events[0].kind == "touchdown"


def test_bouncing_ball_hits_at_analytic_times_and_records_pre_post():
    h0, e = 1.0, 0.8
    res = simulate(_ball(e), np.array([h0, 0.0]), "flight", (0.0, 2.5),
                   integrator=IntegratorOptions(method="cvodes", abstol=1e-12, reltol=1e-12),
                   schedule=ControlSchedule.continuous(5e-3))
    v1 = math.sqrt(2 * G * h0)
    expected = [v1 / G]
    for k in range(1, 8):
        expected.append(expected[-1] + 2 * e**k * v1 / G)
    expected = [te for te in expected if te < 2.5]
    got = [ev.t for ev in res.events]
    assert len(got) == len(expected)
    np.testing.assert_allclose(got, expected, atol=1e-6, rtol=0)
    for k, ev in enumerate(res.events):
        # pre-impact speed e^k v1 downward, reset reverses it with factor e
        assert ev.x_minus[1] == pytest.approx(-(e**k) * v1, abs=1e-6)
        assert ev.x_plus[1] == pytest.approx(e ** (k + 1) * v1, abs=1e-6)
        assert ev.impulse[0] == pytest.approx((1 + e) * e**k * v1, abs=1e-6)
        assert ev.mode_before == ev.mode_after == "flight"
        i = np.flatnonzero(res.t == ev.t)
        assert len(i) == 2  # the same time appears twice: pre and post
        np.testing.assert_array_equal(res.x[i[0]], ev.x_minus)
        np.testing.assert_array_equal(res.x[i[1]], ev.x_plus)
    assert np.all(np.diff(res.t) >= 0)
    assert res.x.shape == (len(res.t), 2) and res.u.shape == (len(res.t), 1)
    assert len(res.mode) == len(res.t)


def _pendulum(length: float = 0.5) -> HybridSystem:
    x = ca.SX.sym("x", 2)
    u = ca.SX.sym("u", 1)
    f = ca.Function("pend", [x, u], [ca.vertcat(x[1], -G / length * ca.sin(x[0]) + u[0])])
    return HybridSystem((Mode("swing", f),), nx=2, nu=1)


def test_energy_conserved_in_passive_motion():
    length = 0.5
    res = simulate(_pendulum(length), np.array([2.5, 0.0]), "swing", (0.0, 3.0),
                   integrator=IntegratorOptions(abstol=1e-13, reltol=1e-13),
                   schedule=ControlSchedule.continuous(1e-2))

    def energy(xx):  # per unit mass
        return 0.5 * (length * xx[:, 1]) ** 2 - G * length * np.cos(xx[:, 0])

    e = energy(res.x)
    assert np.max(np.abs(e - e[0])) / abs(e[0]) < 1e-8


def test_event_time_matches_closed_form_with_direction():
    # harmonic oscillator x = cos(w t): downward zero at pi/(2w), upward zero at 3pi/(2w)
    w = 3.0
    xs = ca.SX.sym("x", 2)
    us = ca.SX.sym("u", 1)
    f = ca.Function("osc", [xs, us], [ca.vertcat(xs[1], -(w**2) * xs[0])])
    g = ca.Function("g", [xs, us], [xs[0]])
    for direction, t_exp in ((-1, math.pi / (2 * w)), (+1, 3 * math.pi / (2 * w))):
        sys_ = HybridSystem((Mode("m", f),), nx=2, nu=1)
        res = simulate(sys_, np.array([1.0, 0.0]), "m", (0.0, 5.0),
                       stop_guards=[Guard("zero", g, direction=direction)],
                       integrator=IntegratorOptions(abstol=1e-13, reltol=1e-13),
                       schedule=ControlSchedule.continuous(0.05))
        assert res.status == "terminal_event"
        assert abs(res.t_final - t_exp) < 1e-9


def test_event_on_non_polynomial_guard_with_rk():
    # x' = 1 - x, x(0)=0 -> x(t) = 1 - exp(-t); guard x - 1/2 crosses upward at ln 2
    xs = ca.SX.sym("x", 1)
    us = ca.SX.sym("u", 1)
    f = ca.Function("f", [xs, us], [1 - xs])
    g = ca.Function("g", [xs, us], [xs - 0.5])
    res = simulate(HybridSystem((Mode("m", f),), 1, 1), np.zeros(1), "m", (0.0, 2.0),
                   integrator=IntegratorOptions(method="rk", n_substeps=20),
                   stop_guards=[Guard("half", g, direction=+1)],
                   schedule=ControlSchedule.continuous(1e-2))
    assert abs(res.t_final - math.log(2)) < 1e-9


def test_nan_dynamics_raise_with_time_and_mode():
    xs = ca.SX.sym("x", 1)
    us = ca.SX.sym("u", 1)
    f = ca.Function("f", [xs, us], [-ca.sqrt(xs)])  # reaches x < 0 -> sqrt -> NaN
    sys_ = HybridSystem((Mode("sinking", f),), 1, 1)
    with pytest.raises(SimulationError) as err:
        simulate(sys_, np.ones(1), "sinking", (0.0, 5.0),
                 integrator=IntegratorOptions(method="rk"),
                 schedule=ControlSchedule.continuous(0.1))
    msg = str(err.value)
    assert "t=" in msg and "'sinking'" in msg


def test_diverging_system_raises_with_time_and_mode():
    xs = ca.SX.sym("x", 1)
    us = ca.SX.sym("u", 1)
    f = ca.Function("f", [xs, us], [xs**2])  # x = 1/(1 - t): blows up at t = 1
    sys_ = HybridSystem((Mode("blowup", f),), 1, 1)
    for method in ("rk", "cvodes"):
        with pytest.raises(SimulationError) as err:
            simulate(sys_, np.ones(1), "blowup", (0.0, 2.0),
                     integrator=IntegratorOptions(method=method),
                     schedule=ControlSchedule.continuous(1e-2),
                     options=RunOptions(max_state_norm=1e6))
        msg = str(err.value)
        assert "'blowup'" in msg and "t=" in msg
        t_fail = float(msg.split("t=")[1].split()[0].rstrip("],"))
        assert 0.9 < t_fail <= 1.01


def test_zoh_matches_exact_discretisation():
    # double integrator, u = -k1 p - k2 v held at 50 Hz: exact x_{k+1} = A x_k + B u_k
    Ts, k1, k2 = 0.02, 40.0, 6.0
    xs = ca.SX.sym("x", 2)
    us = ca.SX.sym("u", 1)
    f = ca.Function("f", [xs, us], [ca.vertcat(xs[1], us[0])])
    calls = []

    def ctrl(t, x, mode):
        calls.append(t)
        return np.array([-k1 * x[0] - k2 * x[1]])

    res = simulate(HybridSystem((Mode("m", f),), 2, 1), np.array([1.0, 0.0]), "m", (0.0, 1.0),
                   controller=ctrl, schedule=ControlSchedule.zoh(1 / Ts),
                   integrator=IntegratorOptions(method="rk"),
                   options=RunOptions(max_step=Ts / 4))
    A = np.array([[1, Ts], [0, 1]])
    B = np.array([Ts**2 / 2, Ts])
    xk = np.array([1.0, 0.0])
    for _ in range(50):
        xk = A @ xk + B * (-k1 * xk[0] - k2 * xk[1])
    np.testing.assert_allclose(res.x_final, xk, atol=1e-12)
    np.testing.assert_allclose(calls, Ts * np.arange(50), atol=1e-12)
    # the input is held: within each sample interval u is constant
    for k in range(50):
        sel = (res.t >= k * Ts - 1e-12) & (res.t < (k + 1) * Ts - 1e-12)
        assert np.ptp(res.u[sel, 0]) == 0.0


def test_input_dependent_guard_fires_at_the_sample_where_input_jumps():
    xs = ca.SX.sym("x", 1)
    us = ca.SX.sym("u", 1)
    f = ca.Function("f", [xs, us], [ca.SX(1)])
    g = ca.Function("force", [xs, us], [1 - us[0]])  # a "normal force" cut by the input

    def ctrl(t, x, mode):
        return np.array([0.0 if t < 0.3 - 1e-12 else 2.0])

    res = simulate(HybridSystem((Mode("m", f),), 1, 1), np.zeros(1), "m", (0.0, 1.0),
                   controller=ctrl, schedule=ControlSchedule.zoh(100.0),
                   stop_guards=[Guard("liftoff", g, direction=-1)])
    assert abs(res.t_final - 0.3) < 1e-12


def test_stop_condition_and_python_guard():
    sys_ = _ball(0.5)
    res = simulate(sys_, np.array([1.0, 0.0]), "flight", (0.0, 5.0),
                   stop_when=[lambda t, x, m: t >= 0.25],
                   schedule=ControlSchedule.continuous(0.01))
    assert res.status == "stop_condition" and abs(res.t_final - 0.25) < 1e-12
    # a Python-callable guard is located like a CasADi one
    res2 = simulate(_pendulum(), np.array([0.3, 0.0]), "swing", (0.0, 2.0),
                    stop_guards=[Guard("vertical", lambda x, u: x[0], direction=-1)],
                    schedule=ControlSchedule.continuous(0.01))
    t_small_angle = 0.25 * 2 * math.pi * math.sqrt(0.5 / G)
    assert abs(res2.t_final - t_small_angle) < 5e-3  # small-angle sanity only
    assert abs(res2.x_final[0]) < 1e-8


def test_simulator_reuse_and_config_errors():
    sim = Simulator(_ball(0.5))
    r1 = sim.run(np.array([1.0, 0.0]), "flight", (0.0, 0.1))
    r2 = sim.run(np.array([1.0, 0.0]), "flight", (0.0, 0.1))
    np.testing.assert_array_equal(r1.x, r2.x)
    with pytest.raises(ConfigError, match="unknown mode 'air'"):
        sim.run(np.array([1.0, 0.0]), "air", (0.0, 0.1))
    with pytest.raises(ConfigError, match="x0"):
        sim.run(np.zeros(3), "flight", (0.0, 0.1))
    with pytest.raises(ConfigError, match="t_span"):
        sim.run(np.zeros(2), "flight", (1.0, 0.0))
    with pytest.raises(ConfigError, match="direction"):
        Guard("g", _height_guard(), direction=2)
    with pytest.raises(ConfigError, match="next_mode"):
        HybridSystem((Mode("a", _ball_dynamics(), (Guard("g", _height_guard(),
                                                          next_mode="b"),)),), 2, 1)
    with pytest.raises(ConfigError, match="integrator.method"):
        IntegratorOptions(method="euler")
    with pytest.raises(ConfigError, match="control.rate_hz"):
        ControlSchedule.zoh(0.0)
    with pytest.raises(SimulationError, match="controller returned"):
        sim.run(np.array([1.0, 0.0]), "flight", (0.0, 0.1),
                controller=lambda t, x, m: np.array([np.nan]))


def test_fire_on_entry_guard_fires_at_start_only_when_flagged():
    xs = ca.SX.sym("x", 1)
    us = ca.SX.sym("u", 1)
    f = ca.Function("f", [xs, us], [ca.SX(1)])  # x = x0 + t
    g = ca.Function("g", [xs, us], [xs[0]])  # starts negative, crosses upward at t = 0.5
    sys_ = HybridSystem((Mode("m", f),), 1, 1)
    start = np.array([-0.5])
    eager = simulate(sys_, start, "m", (0.0, 1.0),
                     stop_guards=[Guard("pos", g, direction=-1, fire_on_entry=True)])
    assert eager.status == "terminal_event" and eager.t_final == 0.0
    lazy = simulate(sys_, start, "m", (0.0, 1.0), stop_guards=[Guard("pos", g, direction=-1)])
    assert lazy.status == "t_final"  # it never crosses downward


def test_continuous_control_is_reevaluated_every_step_and_after_events():
    calls = []

    def ctrl(t, x, mode):
        calls.append(t)
        return np.zeros(1)

    dt = 0.01
    res = simulate(_ball(0.5), np.array([0.3, 0.0]), "flight", (0.0, 0.5), controller=ctrl,
                   schedule=ControlSchedule.continuous(dt))
    assert res.events  # it bounces
    ev_times = [e.t for e in res.events]
    for te in ev_times:
        assert te in calls  # evaluated right after the event
    # every other evaluation is one internal step after the previous evaluation
    for a, b in zip(calls, calls[1:], strict=False):
        assert b - a <= dt + 1e-12
