"""ILC update law: filter, alignment, saturation; convergence on a plant with a known answer."""

import numpy as np
import pytest

from catjump_opt.control.trial_ilc import ILCOptions, ilc_update, moving_average, run_ilc
from catjump_opt.errors import ConfigError


def test_moving_average_is_zero_phase_and_respects_the_mask():
    a = np.arange(10.0)[:, None]
    out = moving_average(a, 3)
    np.testing.assert_allclose(out[1:-1, 0], a[1:-1, 0])  # a line is reproduced (no lag)
    valid = np.ones(10, dtype=bool)
    valid[5:] = False
    out = moving_average(a, 3, valid)
    assert np.all(out[5:] == 0.0)
    assert out[4, 0] == pytest.approx((3.0 + 4.0) / 2)  # only valid neighbours averaged


def test_update_adds_gain_times_filtered_feedback_on_reached_samples_and_clips():
    u = np.zeros((6, 6))
    k = np.array([0, 1, 2])
    fb = np.full((3, 6), 2.0)
    new = ilc_update(u, k, fb, ILCOptions(gain=0.5, window=1), tau_max=10.0)
    np.testing.assert_allclose(new[:3], 1.0)
    np.testing.assert_allclose(new[3:], 0.0)  # not reached in the trial: unchanged
    new = ilc_update(u, k, fb * 100, ILCOptions(gain=1.0, window=1), tau_max=10.0)
    assert new.max() == 10.0
    lead = ilc_update(u, k, np.arange(3.0)[:, None] * np.ones(6), ILCOptions(gain=1.0, window=1,
                                                                             lead=1), 10.0)
    np.testing.assert_allclose(lead[:2, 0], [1.0, 2.0])  # the error one sample ahead


def test_feedback_error_learning_converges_geometrically_on_a_static_plant():
    """Plant y = g u + d with proportional feedback u_fb = k (r - y): the feed-forward that
    zeroes the error is (r - d)/g and the error contracts by 1 - gain k/(1 + k g) per trial."""
    g, d, k_fb, gain = 2.0, 0.7, 3.0, 0.8
    r = np.linspace(0.0, 1.0, 21)[:, None] * np.ones(6)

    class Phase:
        name, u = "p", np.zeros((21, 6))

    class Ref:
        phases = (Phase,)
        tau_max = 100.0

        def __init__(self, u=None):
            self.u = u

        def with_feedforward(self, ff):
            return Ref(ff["p"])

    def trial(ref):
        u_ff = ref.u if ref.u is not None else np.zeros((21, 6))
        u = (u_ff + k_fb * (r - d)) / (1 + k_fb * g)  # u = u_ff + k (r - g u - d)
        e = r - (g * u + d)
        pe = {"p": {"k": np.arange(21), "u_fb": k_fb * e}}
        return float(np.mean(e**2)), pe, None

    hist = run_ilc(Ref(), trial, ILCOptions(gain=gain, window=1, trials=8))
    rho = (1 - gain * k_fb * g / (1 + k_fb * g)) ** 2
    ratios = np.array(hist.criterion[1:]) / np.array(hist.criterion[:-1])
    np.testing.assert_allclose(ratios, rho, rtol=1e-9)
    np.testing.assert_allclose(hist.feedforward["p"], (r - d) / g, atol=1e-2)


def test_options_validation():
    with pytest.raises(ConfigError, match="ilc.window"):
        ILCOptions(window=4)
    with pytest.raises(ConfigError, match="ilc.gain"):
        ILCOptions(gain=0.0)
    with pytest.raises(ConfigError, match="ilc.trials"):
        ILCOptions(trials=0)
