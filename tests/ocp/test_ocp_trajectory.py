"""The shared Trajectory type (catjump_opt.trajectory)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from catjump_opt.errors import CatjumpError, ConfigError
from catjump_opt.trajectory import Segment, Trajectory


def _seg(name, t0, t1, slope, offset, n=5):
    t = np.linspace(t0, t1, n)
    x = np.column_stack([offset + slope * (t - t0), -t])
    return Segment(name=name, t=t, x=x, u=(2 * t)[:, None], z=np.zeros((n, 0)),
                   knot=np.ones(n, bool), x_names=("a", "b"), u_names=("u",),
                   params={"k": 3})


def _traj():
    return Trajectory((_seg("one", 0.0, 1.0, 1.0, 0.0), _seg("two", 1.0, 3.0, -2.0, 5.0)))


def test_sample_linear_data_is_exact_and_boundary_side():
    tr = _traj()
    s = tr.sample([0.25, 2.0, 3.0])
    np.testing.assert_allclose(s.x[:, 0], [0.25, 5.0 - 2.0, 5.0 - 4.0])
    np.testing.assert_allclose(s.u[:, 0], [0.5, 4.0, 6.0])
    assert s.phase == ("one", "two", "two")
    assert tr.sample([1.0]).x[0, 0] == pytest.approx(5.0)  # later phase wins
    assert tr.sample([1.0], side="left").x[0, 0] == pytest.approx(1.0)
    assert tr.phase_at(1.0) == "two" and tr.phase_at(1.0, side="left") == "one"
    assert tr.t0 == 0.0 and tr.tf == 3.0
    with pytest.raises(CatjumpError):
        tr.sample([3.5])
    with pytest.raises(CatjumpError):
        tr.segment("three")


def test_dict_round_trip_through_json():
    tr = _traj()
    text = json.dumps(tr.to_dict(lists=True))
    back = Trajectory.from_dict(json.loads(text))
    for a, b in zip(tr.segments, back.segments, strict=True):
        assert a.name == b.name and a.x_names == b.x_names and a.params == b.params
        np.testing.assert_array_equal(a.t, b.t)
        np.testing.assert_array_equal(a.x, b.x)
        np.testing.assert_array_equal(a.u, b.u)
        assert a.z.shape == b.z.shape == (5, 0)
        np.testing.assert_array_equal(a.knot, b.knot)


def test_npz_round_trip(tmp_path):
    tr = _traj()
    flat = {f"{i}.{k}": np.asarray(v) for i, s in enumerate(tr.to_dict()["segments"])
            for k, v in s.items() if k != "params"}
    np.savez(tmp_path / "traj.npz", **flat)
    data = np.load(tmp_path / "traj.npz")
    segs = [{k.split(".", 1)[1]: data[k] for k in data.files if k.startswith(f"{i}.")}
            for i in range(2)]
    back = Trajectory.from_dict({"segments": [dict(s, name=str(s["name"])) for s in segs]})
    np.testing.assert_array_equal(back.segment("two").x, tr.segment("two").x)


def test_validation():
    with pytest.raises(ConfigError) as info:
        Segment("s", t=[0, 1], x=np.zeros((3, 1)), u=np.zeros((2, 0)), z=np.zeros((2, 0)),
                knot=[True, True], x_names=("a",))
    assert info.value.path == "segment[s].x"
    with pytest.raises(ConfigError):
        Segment("s", t=[1, 0], x=[[0], [0]], u=np.zeros((2, 0)), z=np.zeros((2, 0)),
                knot=[True, True], x_names=("a",))
    with pytest.raises(ConfigError) as info:
        Trajectory((_seg("one", 0, 2, 1, 0), _seg("two", 1, 3, 1, 0)))
    assert info.value.path == "segments[1].t"
    with pytest.raises(ConfigError):
        Trajectory((_seg("one", 0, 1, 1, 0), _seg("one", 1, 3, 1, 0)))


def test_sampling_segments_with_different_variables_refuses():
    a = _seg("one", 0.0, 1.0, 1.0, 0.0)
    b = Segment("two", t=[1.0, 2.0], x=[[0.0], [1.0]], u=np.zeros((2, 0)), z=np.zeros((2, 0)),
                knot=[True, True], x_names=("q",))
    tr = Trajectory((a, b))
    assert tr.sample([0.5]).x.shape == (1, 2)
    with pytest.raises(CatjumpError):
        tr.sample([0.5, 1.5])
    np.testing.assert_allclose(b.sample([1.5])[0], [[0.5]])
