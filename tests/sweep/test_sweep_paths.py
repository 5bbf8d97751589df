import pytest

from catjump_opt.errors import ConfigError
from catjump_opt.sweep.paths import format_path, get_path, parse_path, set_path


@pytest.mark.parametrize("path, tokens", [
    ("environment.roof_y", ("environment", "roof_y")),
    ("robot.m[3]", ("robot", "m", 3)),
    ("phases[*].intervals", ("phases", "*", "intervals")),
    ("robot.fore.l[0]", ("robot", "fore", "l", 0)),
    ("a[1][2].b", ("a", 1, 2, "b")),
])
def test_parse_and_format_round_trip(path, tokens):
    assert parse_path(path) == tokens
    assert format_path(tokens) == path


@pytest.mark.parametrize("bad", ["", "a..b", "a[x]", "a[1", "1a", "a.[2]", "a]"])
def test_malformed_paths_raise_with_the_entry_path(bad):
    with pytest.raises(ConfigError) as e:
        parse_path(bad, "parameters[0].path")
    assert e.value.path == "parameters[0].path"


def test_set_path_copies_and_sets():
    cfg = {"robot": {"m": [1.0, 2.0, 3.0, 4.0]}, "phases": [{"n": 1}, {"n": 2}]}
    new = set_path(cfg, "robot.m[3]", 9.0)
    assert new["robot"]["m"] == [1.0, 2.0, 3.0, 9.0]
    assert cfg["robot"]["m"] == [1.0, 2.0, 3.0, 4.0]  # input untouched
    new = set_path(cfg, "phases[*].n", 7)
    assert [p["n"] for p in new["phases"]] == [7, 7]
    assert [p["n"] for p in cfg["phases"]] == [1, 2]
    new = set_path(cfg, "limits.tau_max", 12.0)  # missing tables are created
    assert new["limits"] == {"tau_max": 12.0}
    value = [0.1, 0.2]
    new = set_path(cfg, "robot.l", value)
    value.append(5.0)
    assert new["robot"]["l"] == [0.1, 0.2]  # value copied, not shared
    assert get_path(new, "robot.l[1]") == 0.2


@pytest.mark.parametrize("path, words", [
    ("robot.m[4]", "out of range"),
    ("robot.m[0].x", "not a table"),
    ("robot[0]", "not a list"),
    ("robot.l[0]", "not in the base config"),
])
def test_set_path_errors_name_the_path(path, words):
    cfg = {"robot": {"m": [1.0, 2.0, 3.0, 4.0]}}
    with pytest.raises(ConfigError) as e:
        set_path(cfg, path, 1.0)
    assert e.value.path == path
    assert words in e.value.message
