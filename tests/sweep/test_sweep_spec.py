import hashlib
import json
import math
from pathlib import Path

import numpy as np
import pytest
import sweep_helpers as h

from catjump_opt.errors import ConfigError
from catjump_opt.sweep.spec import config_key, load_sweep, parse_sweep


@pytest.fixture
def folder(tmp_path):
    h.write_base(tmp_path)
    return tmp_path


def _spec(folder, **kw):
    table = {"sweep": {"base": "base.toml"}}
    table.update(kw)
    return parse_sweep(table, folder=folder)


def test_grid_product_linspace_and_lists(folder):
    s = _spec(folder, parameters=[
        {"path": "environment.roof_y", "values": {"start": 0.3, "stop": 0.8, "num": 6}},
        {"path": "limits.tau_max", "values": [8.0, 12.0]},
    ])
    assert len(s.points) == 12
    ys = sorted({dict(p.values)["environment.roof_y"] for p in s.points})
    assert ys == [0.3, 0.4, 0.5, 0.6, 0.7, 0.8]  # exact decimals, no 0.30000000000000004
    # the last axis varies fastest; values land in the resolved config
    assert [dict(p.values)["limits.tau_max"] for p in s.points[:4]] == [8.0, 12.0, 8.0, 12.0]
    for p in s.points:
        v = dict(p.values)
        assert p.config["environment"]["roof_y"] == v["environment.roof_y"]
        assert p.config["limits"]["tau_max"] == v["limits.tau_max"]
    assert len({p.key for p in s.points}) == 12


def test_random_axes_are_seeded_bounded_and_zipped(folder):
    rnd = {"distribution": "uniform", "low": 8.0, "high": 12.0, "n": 5, "seed": 3}
    rnd2 = dict(rnd, low=0.3, high=0.6, seed=4)
    s = _spec(folder, parameters=[{"path": "limits.tau_max", "values": rnd},
                                  {"path": "environment.roof_y", "values": rnd2}])
    assert len(s.points) == 5  # zipped, not crossed
    taus = [dict(p.values)["limits.tau_max"] for p in s.points]
    assert all(8.0 <= t < 12.0 for t in taus)
    ref = np.random.default_rng(3).uniform(8.0, 12.0, 5)
    assert np.allclose(taus, ref, rtol=1e-11)
    again = _spec(folder, parameters=[{"path": "limits.tau_max", "values": rnd},
                                      {"path": "environment.roof_y", "values": rnd2}])
    assert [p.key for p in again.points] == [p.key for p in s.points]
    other = _spec(folder, parameters=[{"path": "limits.tau_max", "values": dict(rnd, seed=9)}])
    assert [dict(p.values)["limits.tau_max"] for p in other.points] != taus


def test_variants_swap_phases_and_order_of_overrides(folder):
    s = _spec(folder,
              sweep={"base": "base.toml", "set": {"phases[*].intervals": 2,
                                                  "limits.tau_max": 11.0}},
              parameters=[{"path": "environment.roof_y", "values": [0.4, 0.5]}],
              variants=[{"name": "floor"},
                        {"name": "roof", "phases_from": "roof.toml",
                         "set": {"limits.tau_max": 12.0}}])
    assert [p.variant for p in s.points] == ["floor", "floor", "roof", "roof"]
    floor, roof = s.points[0].config, s.points[2].config
    assert floor["phases"][-1]["contact"] == "R:floor"
    assert roof["phases"][-1]["contact"] == "F:roof"
    assert all(ph["intervals"] == 2 for ph in roof["phases"])  # sweep.set after the swap
    assert floor["limits"]["tau_max"] == 11.0
    assert roof["limits"]["tau_max"] == 12.0  # variant set after sweep.set
    assert s.base["phases"][0]["intervals"] == 3  # base untouched


def test_whole_list_values(folder):
    m = [[0.15, 0.15, 0.195, 0.32], [0.15, 0.15, 0.195, 0.40]]
    s = _spec(folder, parameters=[{"path": "robot.m", "values": m}])
    assert [p.config["robot"]["m"] for p in s.points] == m


def test_config_key_is_order_independent_and_value_sensitive():
    a = {"x": {"b": 1.0, "a": [1, 2]}, "y": "s"}
    b = {"y": "s", "x": {"a": [1, 2], "b": 1.0}}
    assert config_key(a) == config_key(b)
    assert config_key(a) != config_key({"x": {"b": 1.0000001, "a": [1, 2]}, "y": "s"})
    # the documented definition: SHA-256 of canonical JSON, 16 hex digits
    canon = '{"x":{"a":[1,2],"b":1.0},"y":"s"}'
    assert config_key(a) == hashlib.sha256(canon.encode()).hexdigest()[:16]
    assert json.loads(canon) == a


def test_the_roof_height_problem_file():
    s = load_sweep(Path(__file__).resolve().parents[2] / "problems" / "sweep_roof_height.toml")
    ys = sorted({dict(p.values)["environment.roof_y"] for p in s.points})
    assert ys[0] == 0.3 and ys[-1] == 0.8
    assert {p.variant for p in s.points} == {"wall_kick", "direct"}
    kick = [p for p in s.points if p.variant == "wall_kick"][0].config
    direct = [p for p in s.points if p.variant == "direct"][0].config
    assert any(ph["contact"] == "R:wall" for ph in kick["phases"])
    assert not any(ph["contact"] == "R:wall" for ph in direct["phases"])
    assert math.isinf(s.warm_radius) or s.warm_radius > 0


@pytest.mark.parametrize("table, path", [
    ({"sweep": {}}, "sweep.base"),
    ({"sweep": {"base": "nope.toml"}, "parameters": [{"path": "a", "values": [1]}]},
     "sweep.base"),
    ({"parameters": []}, "sweep"),
    ({"sweep": {"base": "base.toml", "bogus": 1}}, "sweep.bogus"),
    ({"sweep": {"base": "base.toml"}}, "parameters"),
    ({"sweep": {"base": "base.toml", "warm_radius": -1}, "parameters": [
        {"path": "limits.tau_max", "values": [9.0]}]}, "sweep.warm_radius"),
    ({"sweep": {"base": "base.toml"}, "parameters": [{"values": [1]}]}, "parameters[0].path"),
    ({"sweep": {"base": "base.toml"}, "parameters": [{"path": "limits.tau_max"}]},
     "parameters[0].values"),
    ({"sweep": {"base": "base.toml"}, "parameters": [
        {"path": "limits.tau_max", "values": {"start": 1, "stop": 2, "num": 0}}]},
     "parameters[0].values.num"),
    ({"sweep": {"base": "base.toml"}, "parameters": [
        {"path": "limits.tau_max", "values": {"start": 1, "stop": 2}}]},
     "parameters[0].values.num"),
    ({"sweep": {"base": "base.toml"}, "parameters": [
        {"path": "limits.tau_max", "values": {"distribution": "normal", "low": 1, "high": 2,
                                              "n": 3, "seed": 0}}]},
     "parameters[0].values.distribution"),
    ({"sweep": {"base": "base.toml"}, "parameters": [
        {"path": "limits.tau_max", "values": {"distribution": "uniform", "low": 3, "high": 2,
                                              "n": 3, "seed": 0}}]},
     "parameters[0].values.high"),
    ({"sweep": {"base": "base.toml"}, "parameters": [
        {"path": "limits.tau_max", "values": {"distribution": "uniform", "low": 1, "high": 2,
                                              "n": 3, "seed": 0}},
        {"path": "environment.roof_y", "values": {"distribution": "uniform", "low": 0.4,
                                                  "high": 0.6, "n": 4, "seed": 0}}]},
     "parameters[1].values.n"),
    ({"sweep": {"base": "base.toml"}, "parameters": [
        {"path": "limits.tau_max", "values": [9.0]},
        {"path": "limits.tau_max", "values": [8.0]}]}, "parameters[1].path"),
    ({"sweep": {"base": "base.toml"}, "parameters": [
        {"path": "limits..tau_max", "values": [9.0]}]}, "parameters[0].path"),
    # values that the problem config refuses: the problem's key path is named
    ({"sweep": {"base": "base.toml"}, "parameters": [
        {"path": "environment.roof_y", "values": [0.5, "high"]}]}, "environment.roof_y"),
    ({"sweep": {"base": "base.toml"}, "parameters": [
        {"path": "limits.tau_max", "values": [10.0, -1.0]}]}, "limits.tau_max"),
    ({"sweep": {"base": "base.toml"}, "parameters": [
        {"path": "environment.roofy", "values": [0.5]}]}, "environment.roofy"),
    ({"sweep": {"base": "base.toml"}, "parameters": [
        {"path": "phases[5].intervals", "values": [3]}]}, "phases[5].intervals"),
    ({"sweep": {"base": "base.toml"}, "parameters": [
        {"path": "phases[*].duration.max", "values": [0.01]}]}, "phases[0].duration.max"),
    ({"sweep": {"base": "base.toml"}, "parameters": [
        {"path": "robot.m[2]", "values": [0.2]}]}, "robot.m[2]"),
    ({"sweep": {"base": "base.toml"}, "variants": [{"name": "a", "phases_from": "x.toml"}]},
     "variants[0].phases_from"),
    ({"sweep": {"base": "base.toml"}, "variants": [{"name": "a"}, {"name": "a"}]},
     "variants[1].name"),
    ({"sweep": {"base": "base.toml"}, "variants": [{"name": "a b"}]}, "variants[0].name"),
    ({"sweep": {"base": "base.toml"}, "variants": [
        {"name": "a", "phases": [{"name": "p", "contact": "flight",
                                  "duration": {"min": 0.1, "max": 0.2}}]}]},
     "phases"),
    ({"sweep": {"base": "base.toml"}, "parameters": [
        {"path": "limits.tau_max", "values": [10.0, 10.0]}]}, "parameters"),
])
def test_bad_sweeps_name_the_key_path(folder, table, path):
    with pytest.raises(ConfigError) as e:
        parse_sweep(table, folder=folder)
    assert e.value.path == path, str(e.value)


def test_load_sweep_resolves_base_relative_to_the_file(folder, tmp_path):
    sub = tmp_path / "studies"
    sub.mkdir()
    (sub / "s.toml").write_text('[sweep]\nbase = "../base.toml"\n[[parameters]]\n'
                                'path = "limits.tau_max"\nvalues = [9.0, 11.0]\n')
    s = load_sweep(sub / "s.toml")
    assert s.name == "s" and len(s.points) == 2
    (sub / "bad.toml").write_text("[sweep\n")
    with pytest.raises(ConfigError) as e:
        load_sweep(sub / "bad.toml")
    assert "not valid TOML" in e.value.message
