"""Frame instants and the sampling of q, against an analytic piecewise-linear motion."""

from __future__ import annotations

import numpy as np
import pytest
from plot_fixtures import LIN_Q0, LIN_Q1, LIN_V, LIN_W, linear_q

from catjump_opt.errors import ConfigError
from catjump_opt.io import read_trajectory_csv
from catjump_opt.plots.animate import frame_times
from catjump_opt.plots.trajectory import sample_q, snapshot_times


@pytest.mark.parametrize("t0, t1, fps, speed", [(0.0, 0.65, 25, 1.0), (0.1, 1.37, 30, 0.25),
                                                (0.0, 0.65, 10, 2.0), (2.0, 2.001, 25, 1.0)])
def test_frame_times_evenly_spaced_and_count(t0, t1, fps, speed):
    t = frame_times(t0, t1, fps, speed)
    assert t[0] == pytest.approx(t0, abs=1e-15) and t[-1] == pytest.approx(t1, abs=1e-12)
    d = np.diff(t)
    assert np.allclose(d, d[0], rtol=0, atol=1e-12)
    # count: duration x fps / speed within one; spacing close to speed / fps
    expected = (t1 - t0) * fps / speed
    assert abs(t.size - expected) <= 1.0 or t.size == 2
    if expected >= 4:
        assert d[0] == pytest.approx(speed / fps, rel=0.15)


def test_frame_times_degenerate_and_bad_values():
    assert frame_times(1.0, 1.0).tolist() == [1.0]
    for kw, key in (({"fps": 0}, "fps"), ({"fps": float("nan")}, "fps"), ({"speed": -1}, "speed")):
        with pytest.raises(ConfigError) as e:
            frame_times(0.0, 1.0, **kw)
        assert e.value.path == key
    with pytest.raises(ConfigError):
        frame_times(1.0, 0.0)


def test_sample_q_matches_analytic_linear_motion(linear_csv):
    table = read_trajectory_csv(linear_csv)
    rng = np.random.default_rng(3)
    times = np.concatenate([rng.uniform(0, 1.25, 40), [0.0, 0.05, 0.21, 0.5, 1.0, 1.25]])
    q, rows = sample_q(table, times)
    ref = np.array([linear_q(t) for t in times])
    np.testing.assert_allclose(q, ref, atol=1e-12)
    phase = np.array(table.phase)[rows]
    assert all(p == ("a" if t < 0.5 else "b") for p, t in zip(phase, times, strict=True))


def test_sample_q_takes_post_impact_row_at_repeated_time(linear_csv):
    table = read_trajectory_csv(linear_csv)
    q, rows = sample_q(table, [0.5, 0.5 - 1e-9, 0.5 + 1e-9])
    np.testing.assert_allclose(q[0], LIN_Q1, atol=1e-14)          # the post row exactly
    np.testing.assert_allclose(q[1], LIN_Q0 + LIN_V * (0.5 - 1e-9), atol=1e-12)
    np.testing.assert_allclose(q[2], LIN_Q1 + LIN_W * 1e-9, atol=1e-12)
    assert table.phase[rows[0]] == "b" and table.phase[rows[1]] == "a"
    # the two rows at t = 0.5 really differ (otherwise the test proves nothing)
    assert np.max(np.abs(LIN_Q1 - (LIN_Q0 + 0.5 * LIN_V))) > 0.05


def test_sample_q_clamps_outside_and_snapshot_times(linear_csv):
    table = read_trajectory_csv(linear_csv)
    q, _ = sample_q(table, [-1.0, 9.0])
    np.testing.assert_allclose(q[0], LIN_Q0, atol=1e-14)
    np.testing.assert_allclose(q[1], LIN_Q1 + LIN_W * 0.75, atol=1e-12)
    np.testing.assert_allclose(snapshot_times(table, 6), np.linspace(0.0, 1.25, 6))
    assert snapshot_times(table, 1).tolist() == [0.0]
    with pytest.raises(ConfigError, match="n_frames"):
        snapshot_times(table, 0)
