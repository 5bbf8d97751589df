"""Batched stepping with a SwitchedController (a compiled law per mode segment, on a clock
that restarts at the mode change) and with continuous schedules reproduces the Python path."""

from __future__ import annotations

import casadi as ca
import numpy as np

from catjump_opt.sim import (
    CompiledController,
    ControlSchedule,
    Guard,
    HybridSystem,
    IntegratorOptions,
    Mode,
    PiecewiseConstantDisturbance,
    RunOptions,
    Simulator,
)
from catjump_opt.sim.control import SwitchedController

KP, KD, W = 40.0, 4.0, 9.0
AMP = {"low": 1.0, "high": -0.6}


def _system() -> HybridSystem:
    """Double integrator with two modes: 'low' below x = 0.5, 'high' above (hysteresis-free
    guards on the position, identity resets)."""
    xs = ca.SX.sym("x", 2)
    us = ca.SX.sym("u", 1)
    f = ca.Function("f", [xs, us], [ca.vertcat(xs[1], us[0] - 0.3 * xs[1])])
    up = ca.Function("up", [xs, us], [0.5 - xs[0]])
    down = ca.Function("down", [xs, us], [xs[0] - 0.5])
    return HybridSystem((Mode("low", f, (Guard("up", up, -1, "high"),)),
                         Mode("high", f, (Guard("down", down, -1, "low"),))), 2, 1)


def _law_sx(mode: str) -> ca.Function:
    s = ca.SX.sym("s")
    x = ca.SX.sym("x", 2)
    r = AMP[mode] * ca.sin(W * s) + 0.5
    return ca.Function(f"law_{mode}", [s, x], [KP * (r - x[0]) - KD * x[1] + 2.0 * s])


class PythonPhaseLaw:
    """Independent reference: the same law in numpy, clock restarted at every mode change."""

    def __init__(self):
        self.mode = None
        self.t0 = 0.0
        self.calls: list[float] = []

    def __call__(self, t, x, mode):
        if mode != self.mode:
            self.mode, self.t0 = mode, t
        s = t - self.t0
        self.calls.append(t)
        r = AMP[mode] * np.sin(W * s) + 0.5
        return np.array([KP * (r - x[0]) - KD * x[1] + 2.0 * s])


class Switched(SwitchedController):
    def __init__(self):
        self.laws = {m: CompiledController(_law_sx(m)) for m in AMP}
        self.mode = None
        self.t0 = 0.0
        self.calls: list[float] = []
        self.batched: list[float] = []

    def __call__(self, t, x, mode):
        if mode != self.mode:
            self.mode, self.t0 = mode, t
        self.calls.append(t)
        return self.laws[mode](t - self.t0, x, mode)

    def compiled_law(self):
        return self.laws[self.mode], self.t0

    def record_batch(self, t, x):
        self.calls.extend(t.tolist())
        self.batched.extend(t.tolist())


def _runs(schedule, disturbance=None, t_end=3.0):
    sim = Simulator(_system(), IntegratorOptions(method="rk4"))
    x0 = np.array([0.0, 0.0])
    py = PythonPhaseLaw()
    ref = sim.run(x0, "low", (0.0, t_end), py, schedule, disturbance,
                  options=RunOptions(max_step=2e-3))
    out = {}
    for batch in (0, 16, 100):
        c = Switched()
        out[batch] = (sim.run(x0, "low", (0.0, t_end), c, schedule, disturbance,
                              options=RunOptions(max_step=2e-3, batch=batch)), c)
    return ref, py, out


def _same(a, b, tol=1e-12):
    assert [e.name for e in a.events] == [e.name for e in b.events]
    np.testing.assert_allclose([e.t for e in a.events], [e.t for e in b.events], atol=tol)
    assert a.mode == b.mode
    np.testing.assert_allclose(a.t, b.t, atol=1e-13)
    np.testing.assert_allclose(a.x, b.x, atol=tol)
    np.testing.assert_allclose(a.u, b.u, atol=tol)


def test_switched_controller_batches_continuous_schedule_like_python():
    # steps of 2 ms, re-evaluated every step and right after every event; a disturbance whose
    # switches (every 13.7 ms) are not on the step grid cuts the batches
    dist = PiecewiseConstantDisturbance(nu=1, bound=0.5, period=0.0137, seed=4, t_end=4.0)
    ref, py, out = _runs(ControlSchedule.continuous(2e-3), dist)
    assert len(ref.events) >= 4  # several mode changes, each restarting the clock
    for batch, (res, c) in out.items():
        _same(res, ref)
        # the same evaluations, in the same order (the batch accumulates the phase clock
        # itself, so instants after an event may differ in the last bit)
        np.testing.assert_allclose(c.calls, py.calls, rtol=0, atol=1e-13)
        if batch:
            assert res.n_calls < ref.n_calls / 2  # it really batched
            assert len(c.batched) > len(c.calls) // 2


def test_switched_controller_batches_zoh_like_python():
    ref, py, out = _runs(ControlSchedule.zoh(500.0))  # one step per sample: batchable
    assert len(ref.events) >= 4
    for batch, (res, c) in out.items():
        _same(res, ref)
        np.testing.assert_allclose(c.calls, py.calls, rtol=0, atol=1e-13)
        if batch:
            assert res.n_calls < ref.n_calls / 2


def test_compiled_controller_batches_continuous_schedule():
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", 2)
    law = CompiledController(ca.Function("c", [t, x], [KP * (0.7 - x[0]) - KD * x[1]
                                                      + ca.sin(3 * t)]))
    sim = Simulator(_system(), IntegratorOptions(method="rk4"))
    runs = {b: sim.run(np.array([0.0, 0.0]), "low", (0.0, 2.0), law,
                       ControlSchedule.continuous(1e-3), options=RunOptions(batch=b))
            for b in (0, 100)}
    assert runs[0].events
    _same(runs[100], runs[0])
    assert runs[100].n_calls < runs[0].n_calls / 10


class LateHorizon(Switched):
    """:class:`Switched` announcing each segment's next event ``HORIZON`` s after its start,
    well before the real one: the batches run past the expected time."""

    HORIZON = 0.02

    def batch_horizon(self):
        return self.t0 + self.HORIZON


def test_batches_after_a_passed_horizon_are_short_and_doubling_and_exact():
    from catjump_opt.sim import hybrid

    sim = Simulator(_system(), IntegratorOptions(method="rk4"))
    x0 = np.array([0.0, 0.0])
    schedule = ControlSchedule.continuous(2e-3)
    py = PythonPhaseLaw()
    ref = sim.run(x0, "low", (0.0, 3.0), py, schedule, options=RunOptions(max_step=2e-3))
    c = LateHorizon()
    lengths: list[tuple[float, int]] = []  # (start time, periods) of every batch call
    for m in ("low", "high"):
        sim.runtime(m).stepper.batch = _spy_of(sim, m, c, lengths)
    res = sim.run(x0, "low", (0.0, 3.0), c, schedule, options=RunOptions(max_step=2e-3,
                                                                          batch=100))
    _same(res, ref)
    np.testing.assert_allclose(c.calls, py.calls, rtol=0, atol=1e-13)
    assert len(ref.events) >= 4 and res.n_calls < ref.n_calls / 2
    # per segment: the first batch ends at the horizon; after it lengths 8, 16, 32, ...
    # (``_batch_size`` rounds up to a power of two <= 4 or a multiple of 4)
    seg_starts = [0.0] + [e.t for e in res.events]
    for t_seg, t_next in zip(seg_starts, seg_starts[1:] + [3.0], strict=True):
        late = [n for t, n in lengths if t_seg + LateHorizon.HORIZON < t - 1e-12 < t_next]
        assert late, "every segment outlasts its horizon here"
        caps = [8 * 2**i for i in range(len(late))]  # LATE_CAP_MIN = 8, doubling
        assert all(n <= cap for n, cap in zip(late, caps, strict=True)), (late, caps)
    assert hybrid.LATE_CAP_MIN == 8


def _spy_of(sim, mode, c, lengths):
    """``Stepper.batch`` of ``mode`` wrapped to log ``(start time, length)`` of each call."""
    batch = sim.runtime(mode).stepper.batch

    def spy(law, n):
        fn = batch(law, n)

        def call(z, h, d):
            lengths.append((float(z[-1]) + c.t0, n))
            return fn(z, h, d)
        return call
    return spy
