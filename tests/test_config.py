"""Problem configs: the shipped ones load; bad ones are refused naming the key path."""

import copy
import tomllib
from pathlib import Path

import numpy as np
import pytest

from catjump_opt.config import load_config, parse_config
from catjump_opt.errors import ConfigError

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"


@pytest.mark.parametrize("name", ["wall_roof_jump", "vertical_jump", "roof_direct",
                                  "wall_roof_jump_tracking", "wall_roof_jump_push_rate"])
def test_shipped_configs_load(name):
    cfg = load_config(PROBLEMS / f"{name}.toml")
    assert cfg.phases[0].contact == "R:floor"
    assert not cfg.phases[-1].is_flight


def test_resolved_config_starts_in_double_stance():
    cfg = load_config(PROBLEMS / "wall_roof_jump_resolved.toml")
    assert [p.contact for p in cfg.phases] == ["F:floor+R:floor", "R:floor", "flight",
                                               "R:wall", "flight", "F:roof"]
    crouch = cfg.phases[0]
    assert crouch.is_double and not crouch.is_flight
    assert crouch.toe == "R" and crouch.surface == "floor"  # the hind toe is the pinned one
    assert not cfg.phases[1].is_double and cfg.phases[1].toe == "R"
    assert cfg.regular_switches is True
    assert load_config(PROBLEMS / "vertical_jump.toml").regular_switches is False  # the default


def _double(base):
    base["phases"].insert(0, {"name": "crouch", "contact": "F:floor+R:floor",
                              "duration": {"min": 0.02, "max": 0.4}, "intervals": 6})
    return base


def test_double_stance_parses(base):
    cfg = parse_config(_double(base))
    assert cfg.phases[0].is_double and cfg.phases[1].contact == "R:floor"


@pytest.mark.parametrize("edit,path", [
    (lambda b: b["phases"][0].update(contact="F:wall+R:wall"), "phases[0].contact"),
    (lambda b: b["phases"][0].update(contact="F:floor+R:roof"), "phases[0].contact"),
    (lambda b: b["phases"][0].update(contact="R:floor+F:floor"), "phases[0].contact"),
    (lambda b: b["phases"].insert(2, dict(b["phases"][0], name="again")), "phases[2].contact"),
    (lambda b: b["phases"][1].update(contact="F:floor"), "phases[1].contact"),
    (lambda b: b["phases"].pop(1), "phases[1].contact"),  # a flight right after the crouch
])
def test_double_stance_errors_name_the_key(base, edit, path):
    base = _double(base)
    edit(base)
    _expect(base, path)


def test_regular_switches_must_be_a_boolean(base):
    base["problem"]["regular_switches"] = 1
    _expect(base, "problem.regular_switches")


def test_wall_roof_sequence_is_the_papers():
    cfg = load_config(PROBLEMS / "wall_roof_jump.toml")
    assert [p.contact for p in cfg.phases] == ["R:floor", "flight", "R:wall", "flight", "F:roof"]
    assert cfg.env.wall_x == -0.4 and cfg.env.roof_y == 0.5
    assert cfg.tau_max == 10.0


@pytest.fixture()
def base():
    return tomllib.loads((PROBLEMS / "wall_roof_jump.toml").read_text())


def _expect(cfg, path):
    with pytest.raises(ConfigError) as e:
        parse_config(cfg)
    assert e.value.path == path, str(e.value)


def test_unknown_top_level_key(base):
    base["solverz"] = {}
    _expect(base, "solverz")


def test_min_above_max(base):
    base["phases"][2]["duration"]["min"] = 0.9
    _expect(base, "phases[2].duration.max")


def test_wrong_type(base):
    base["limits"]["tau_max"] = "ten"
    _expect(base, "limits.tau_max")


def test_unknown_surface(base):
    base["phases"][2]["contact"] = "R:ceiling"
    _expect(base, "phases[2].contact")


def test_impossible_sequence_two_flights(base):
    base["phases"].insert(2, copy.deepcopy(base["phases"][1]))
    base["phases"][2]["name"] = "flight1b"
    _expect(base, "phases[2].contact")


def test_must_start_on_floor(base):
    base["phases"][0]["contact"] = "R:wall"
    _expect(base, "phases[0].contact")


def test_duplicate_phase_names(base):
    base["phases"][3]["name"] = "flight1"
    _expect(base, "phases[3].name")


def test_unknown_phase_key(base):
    base["phases"][1]["colour"] = "red"
    _expect(base, "phases[1].colour")


def test_bad_robot_value_inside_config(base):
    base["robot"]["m"][2] = 0.0
    _expect(base, "robot.m[2]")


def test_missing_file_and_bad_toml(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "nope.toml")
    p = tmp_path / "bad.toml"
    p.write_text("[problem\nname=")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(p)


def test_solver_parallel_is_checked_and_passed_on():
    raw = tomllib.loads((PROBLEMS / "vertical_jump.toml").read_text())
    assert parse_config(raw).parallel == "serial"
    raw.setdefault("solver", {})["parallel"] = "thread"
    assert parse_config(raw).parallel == "thread"
    raw["solver"]["parallel"] = "openmp"
    with pytest.raises(ConfigError, match="solver.parallel"):
        parse_config(raw)


def test_coarse_start_parses_and_rejects_bad_values(base):
    assert parse_config(base).coarse_start == 1
    base["solver"] = {"coarse_start": 4}
    assert parse_config(base).coarse_start == 4
    for bad in (0, -2, 2.5, True, "4"):
        base["solver"] = {"coarse_start": bad}
        _expect(base, "solver.coarse_start")


def test_warm_predictor_and_implied_floor_rows_parse_and_reject_bad_values(base):
    cfg = parse_config(base)
    assert cfg.warm_predictor is True and cfg.drop_implied_floor_rows is True  # the config's
    base["problem"].pop("drop_implied_floor_rows")
    assert parse_config(base).drop_implied_floor_rows is False  # the default
    base["solver"] = {"warm_predictor": False}
    assert parse_config(base).warm_predictor is False
    for bad in (0, "no", 1.0):
        base["solver"] = {"warm_predictor": bad}
        _expect(base, "solver.warm_predictor")
    base.pop("solver")
    base.setdefault("problem", {})["drop_implied_floor_rows"] = 1
    _expect(base, "problem.drop_implied_floor_rows")


def test_with_intervals_scales_counts_and_keeps_the_grading():
    from catjump_opt.config import with_intervals

    cfg = load_config(PROBLEMS / "wall_roof_jump_resolved.toml")
    graded = [p for p in cfg.phases if p.mesh is not None]
    assert graded, "the resolved config has graded meshes"
    for factor, divisor in ((2, 1), (1, 2), (1, 3)):
        new = with_intervals(cfg, factor=factor, divisor=divisor)
        for old, p in zip(cfg.phases, new.phases, strict=True):
            assert p.intervals == max(2, round(old.intervals * factor / divisor))
            if old.mesh is None:
                assert p.mesh is None
                continue
            assert len(p.mesh) == p.intervals
            rel_old = np.cumsum(old.mesh) / np.sum(old.mesh)
            rel_new = np.cumsum(p.mesh) / np.sum(p.mesh)
            # every new interval end is an old one (merged or split, never moved)
            if factor > 1:
                assert np.allclose(rel_new[factor - 1::factor], rel_old)
            else:
                assert all(np.isclose(rel_old, e).any() for e in rel_new)
    with pytest.raises(ConfigError, match="divisor"):
        with_intervals(cfg, divisor=0)
    with pytest.raises(ConfigError, match="factor"):
        with_intervals(cfg, factor=float("nan"))
