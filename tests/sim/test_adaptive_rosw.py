"""Adaptive sub-stepping of the Rosenbrock-W scheme (``IntegratorOptions(tol=...)``): the
embedded error estimate, the accuracy of adaptive steps against closed forms, and the engine's
batched and single-step paths giving the same trajectory."""

import casadi as ca
import numpy as np
import pytest
from sim_helpers import oscillator

from catjump_opt.errors import ConfigError
from catjump_opt.sim import (
    CompiledController,
    ControlSchedule,
    Guard,
    HybridSystem,
    IntegratorOptions,
    Mode,
    RunOptions,
    Simulator,
)
from catjump_opt.sim.hybrid import _step_times
from catjump_opt.sim.integrators import ROS34PW2_B, ROS34PW2_BHAT, Stepper


def _exact(c: float, w: float, x0: np.ndarray, t: float) -> np.ndarray:
    """Closed-form solution of the free oscillator (distinct real or complex roots)."""
    lam = np.roots([1.0, c, w**2]).astype(complex)
    a = np.linalg.solve(np.array([[1, 1], lam]), np.asarray(x0, dtype=complex))
    return np.real(np.array([a @ np.exp(lam * t), (a * lam) @ np.exp(lam * t)]))


def _rosw(dyn, stiff, **kw) -> Stepper:
    return Stepper(dyn, None, IntegratorOptions(method="rosw", **kw), "osc", stiff_fn=stiff)


def test_embedded_weights_are_consistent_and_second_order():
    """``sum b = sum b_hat = 1``; the estimate ``|x1 - x1_hat|`` shrinks like ``h^3`` and bounds
    the true (fourth-order local) error of ``x1`` at small steps."""
    assert abs(sum(ROS34PW2_B) - 1.0) < 1e-14 and abs(sum(ROS34PW2_BHAT) - 1.0) < 1e-14
    c, w = 2.0, 10.0
    dyn, stiff = oscillator(c, w)
    st = _rosw(dyn, stiff, tol=1.0)  # tol large: never sub-divides; the estimate is output 3
    x0 = np.array([1.0, 0.0])
    est, err = [], []
    for h in (4e-3, 2e-3, 1e-3):
        x1, _, _, e = st._fast_step(x0, np.zeros(1), h)
        est.append(float(e[0]))
        err.append(np.abs(x1 - _exact(c, w, x0, h)).max())
    for k in range(2):
        assert 2.7 < np.log2(est[k] / est[k + 1]) < 3.3, est
        assert 3.5 < np.log2(err[k] / err[k + 1]) < 4.5, err
    assert all(a < b for a, b in zip(err, est, strict=True))


def test_adaptive_steps_resolve_a_stiff_transient_to_the_tolerance():
    """Friction-like damping (time constant 1/3 ms) started with a velocity: the first 1 ms
    step is a transient that one fixed sub-step (or two) gets wrong by far more than the
    tolerance; the adaptive steps follow the closed form to a few tolerances over 50 steps."""
    c, w, h, n = 3000.0, 10.0, 1e-3, 50
    dyn, stiff = oscillator(c, w)
    x0 = np.array([0.0, 1.0])
    ref = [_exact(c, w, x0, (k + 1) * h) for k in range(n)]
    errs = {}
    for name, kw in {"fixed1": {}, "fixed2": {"n_substeps": 2},
                     "adaptive": {"tol": 1e-9, "error_weights": (1.0, 0.0)}}.items():
        st = _rosw(dyn, stiff, **kw)
        x, e = x0.copy(), []
        for k in range(n):
            x = st.step(x, np.zeros(1), h)[0]
            e.append(abs(x[0] - ref[k][0]))
        errs[name] = np.array(e)
        if name == "adaptive":
            assert st.n_refined_calls > 0  # the first step was sub-divided
    assert errs["adaptive"].max() < 1e-8  # positions, 50 steps at tol 1e-9 (5.4e-9)
    assert errs["fixed1"][0] > 100 * errs["adaptive"][0]
    assert errs["fixed2"][0] > 10 * errs["adaptive"][0]


def test_adaptive_pendulum_conserves_energy_to_the_tolerance_class():
    """A nonlinear pendulum swung up to 170 deg, 1 ms steps, 2 s: the energy drift is bounded
    by the tolerance class (and far below the fixed single sub-step's)."""
    g_l = 9.81
    x = ca.SX.sym("x", 2)
    u = ca.SX.sym("u", 1)
    dyn = ca.Function("pend", [x, u], [ca.vertcat(x[1], -g_l * ca.sin(x[0]))])

    def energy(xx):
        return 0.5 * xx[1] ** 2 - g_l * np.cos(xx[0])

    drift = {}
    for name, kw in {"fixed1": {}, "adaptive": {"tol": 1e-10}}.items():
        st = Stepper(dyn, None, IntegratorOptions(method="rosw", **kw), "pend")
        xk = np.array([np.deg2rad(170.0), 0.0])
        e0, worst = energy(xk), 0.0
        for _ in range(2000):
            xk = st.step(xk, np.zeros(1), 1e-3)[0]
            worst = max(worst, abs(energy(xk) - e0))
        drift[name] = worst / abs(e0)
    assert drift["adaptive"] < 1e-6
    assert drift["adaptive"] < 0.1 * drift["fixed1"]


def _stiff_system(c: float = 3000.0, w: float = 10.0) -> HybridSystem:
    dyn, stiff = oscillator(c, w)
    xs, us = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    cross = Guard("cross", ca.Function("g", [xs, us], [xs[0] + 0.025]), -1, "after")
    return HybridSystem((Mode("osc", dyn, (cross,), stiff=stiff),
                         Mode("after", dyn, (), stiff=stiff)), 2, 1)


def test_batched_adaptive_run_equals_single_steps():
    """A forced stiff oscillator whose input jumps every 20 ms (a transient per jump that the
    compiled refinement, and at the tight tolerance the Python sub-step controller, resolve):
    batches of 50 periods give the same trajectory and event as period-by-period steps, and
    the event is located on the adaptive re-integration (guard at the event ~0)."""
    t, xs = ca.SX.sym("t"), ca.SX.sym("x", 2)
    law = CompiledController(ca.Function("sq", [t, xs], [
        -3000.0 * ca.if_else(ca.fmod(ca.floor(t / 0.02), 2) == 0, 1.0, -0.5) - 20 * xs[1]]))
    for tol in (1e-7, 1e-11):
        sim = Simulator(_stiff_system(), IntegratorOptions(method="rosw", tol=tol,
                                                           error_weights=(1.0, 0.0)))
        runs = {b: sim.run(np.array([0.0, 0.0]), "osc", (0.0, 0.1), law,
                           ControlSchedule.continuous(1e-3), options=RunOptions(batch=b))
                for b in (0, 50)}
        ref, bat = runs[0], runs[50]
        if tol > 1e-9:
            assert bat.n_calls < 0.5 * ref.n_calls  # it really batched
        else:  # most periods are above tol: batching backs off to single steps
            assert bat.n_calls < 1.2 * ref.n_calls
            assert sim.runtime("osc").stepper.n_refined_calls > 0  # the Python controller ran
        # (a batch's steps are h = 1 ms exactly, single steps t_next - t: ulp differences)
        np.testing.assert_allclose(bat.t, ref.t, rtol=0, atol=1e-15)
        np.testing.assert_allclose(bat.x, ref.x, rtol=0, atol=1e-13)
        np.testing.assert_allclose(bat.u, ref.u, rtol=0, atol=1e-13)
        assert bat.mode == ref.mode
        assert len(ref.events) == len(bat.events) == 1  # y = -0.025 during the 2nd push
        assert abs(bat.events[0].t - ref.events[0].t) < 1e-15
        assert abs(ref.events[0].x_minus[0] + 0.025) < 1e-10


def test_adaptive_options_are_validated():
    with pytest.raises(ConfigError, match="integrator.tol"):
        IntegratorOptions(method="rk4", tol=1e-6)
    with pytest.raises(ConfigError, match="integrator.tol"):
        IntegratorOptions(method="rosw", tol=-1.0)
    with pytest.raises(ConfigError, match="integrator.refine"):
        IntegratorOptions(method="rosw", tol=1e-6, refine=0)
    with pytest.raises(ConfigError, match="integrator.max_substeps"):
        IntegratorOptions(method="rosw", tol=1e-6, max_substeps=0)
    with pytest.raises(ConfigError, match="integrator.error_weights"):
        IntegratorOptions(method="rosw", tol=1e-6, error_weights=(1.0, float("nan")))
    dyn, stiff = oscillator(2.0, 10.0)
    with pytest.raises(ConfigError, match="integrator.error_weights"):
        _rosw(dyn, stiff, tol=1e-6, error_weights=(1.0, 1.0, 1.0))


def test_too_many_sub_steps_is_an_error():
    dyn, stiff = oscillator(3000.0, 10.0)
    st = _rosw(dyn, stiff, tol=1e-14, max_substeps=3)
    with pytest.raises(RuntimeError, match="sub-steps"):
        st.step(np.array([0.0, 1.0]), np.zeros(1), 1e-3)


def test_batch_step_times_are_the_single_step_sums():
    """The batch's sample times equal the single-step path's ``t += h`` sums bit for bit."""
    rng = np.random.default_rng(3)
    for _ in range(300):
        t, h = float(rng.uniform(0, 1)), float(10 ** rng.uniform(-4, -2))
        n, limit = int(rng.integers(0, 120)), float(t + rng.uniform(0, 0.3))
        ref, tn = [t], t
        for _ in range(n):
            tn = tn + h
            if tn > limit:
                break
            ref.append(tn)
        assert _step_times(t, h, n, limit) == ref
