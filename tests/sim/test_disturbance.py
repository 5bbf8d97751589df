"""Seeded, bounded disturbances and their exact application by the engine."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from catjump_opt.errors import ConfigError
from catjump_opt.sim import (
    ControlSchedule,
    HybridSystem,
    IntegratorOptions,
    Mode,
    PiecewiseConstantDisturbance,
    SmoothDisturbance,
    simulate,
)


def test_piecewise_constant_is_bounded_seeded_and_masked():
    d = PiecewiseConstantDisturbance(nu=3, bound=(0.5, 1.0, 2.0), period=0.01, seed=4,
                                     t_end=1.0, mask=(1, 1, 0))
    vals = np.array([d(t) for t in np.linspace(0, 0.999, 1000)])
    assert np.all(np.abs(vals[:, 0]) <= 0.5) and np.all(np.abs(vals[:, 1]) <= 1.0)
    assert np.all(vals[:, 2] == 0.0)  # masked out
    assert np.abs(vals[:, 1]).max() > 0.8  # uses its range (uniform, 100 draws)
    again = PiecewiseConstantDisturbance(nu=3, bound=(0.5, 1.0, 2.0), period=0.01, seed=4,
                                         t_end=1.0, mask=(1, 1, 0))
    other = PiecewiseConstantDisturbance(nu=3, bound=(0.5, 1.0, 2.0), period=0.01, seed=5,
                                         t_end=1.0, mask=(1, 1, 0))
    np.testing.assert_array_equal(d.values, again.values)
    assert not np.array_equal(d.values, other.values)
    np.testing.assert_array_equal(d(0.0125), d(0.0199))  # held within an interval
    assert np.all(d(1.5) == 0)
    with pytest.raises(ConfigError, match="disturbance.bound"):
        PiecewiseConstantDisturbance(nu=2, bound=-1.0)
    with pytest.raises(ConfigError, match="disturbance.period"):
        PiecewiseConstantDisturbance(nu=2, period=0.0)


def test_smooth_disturbance_is_bounded_and_smooth():
    d = SmoothDisturbance(nu=2, bound=(0.3, 1.0), f_max=4.0, n_harmonics=5, seed=2)
    ts = np.linspace(0, 20, 20001)
    vals = np.array([d(t) for t in ts])
    assert np.all(np.abs(vals) <= np.array([0.3, 1.0]) + 1e-15)
    # Lipschitz bound from the construction: |d'| <= 2 pi f_max bound
    rate = np.abs(np.diff(vals, axis=0)).max(axis=0) / (ts[1] - ts[0])
    assert np.all(rate <= 2 * np.pi * 4.0 * np.array([0.3, 1.0]))
    np.testing.assert_array_equal(
        d(1.234), SmoothDisturbance(nu=2, bound=(0.3, 1.0), f_max=4.0, n_harmonics=5,
                                    seed=2)(1.234))


def test_engine_applies_piecewise_constant_disturbance_exactly():
    # double integrator p'' = u + d: v(T) = sum_k d_k * period (closed form), u = 0
    xs = ca.SX.sym("x", 2)
    us = ca.SX.sym("u", 1)
    f = ca.Function("f", [xs, us], [ca.vertcat(xs[1], us[0])])
    d = PiecewiseConstantDisturbance(nu=1, bound=2.0, period=0.013, seed=9, t_end=0.5)
    res = simulate(HybridSystem((Mode("m", f),), 2, 1), np.zeros(2), "m", (0.0, 0.5),
                   schedule=ControlSchedule.zoh(100.0), disturbance=d,
                   integrator=IntegratorOptions(method="rk"))
    n = int(np.ceil(0.5 / 0.013))
    widths = np.minimum(0.013 * np.arange(1, n + 1), 0.5) - 0.013 * np.arange(n)
    v_exact = float(np.sum(d.values[:, 0] * widths))
    assert res.x_final[1] == pytest.approx(v_exact, abs=1e-12)
    # the recorded input is controller (0) + disturbance
    for t, u in zip(res.t[:-1], res.u[:-1], strict=True):
        assert u[0] == d(t)[0]
