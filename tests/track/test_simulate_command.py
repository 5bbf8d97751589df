"""``catjump simulate``: config validation with key paths, and runs."""

import json

import numpy as np
import pytest

from catjump_opt.cli import main
from catjump_opt.errors import ConfigError
from catjump_opt.io import read_trajectory_csv
from catjump_opt.track.simconfig import parse_simulate_config


@pytest.mark.parametrize("cfg, key", [
    ({"controller": {"kind": "pid"}, "simulate": {"duration": 0.1}}, "controller.kind"),
    ({"simulate": {"duration": -1.0}}, "simulate.duration"),
    ({"simulate": {}}, "simulate.duration"),
    ({"simulate": {"duration": 0.1}, "initial": {"state": "custom"}}, "initial.q"),
    ({"simulate": {"duration": 0.1}, "initial": {"state": "custom", "q": [0.0] * 5}},
     "initial.q"),
    ({"simulate": {"duration": 0.1}, "controller": {"kind": "tvlqr"}}, "simulate.reference"),
    ({"simulate": {"duration": 0.1, "reference": "/nonexistent"}}, "simulate.reference"),
    ({"simulate": {"duration": 0.1}, "disturbance": {"bound": -2}}, "disturbance.bound"),
    ({"simulate": {"duration": 0.1}, "mismatch": {"sede": 1}}, "mismatch.sede"),
    ({"simulate": {"duration": 0.1}, "robot": {"m": [1, 2]}}, "robot.m"),
])
def test_bad_configs_name_the_key(cfg, key):
    with pytest.raises(ConfigError) as e:
        parse_simulate_config(cfg)
    assert key in str(e.value)


def test_hold_keeps_the_crouch_at_rest(tmp_path):
    """PD hold in double stance: no event, the posture stays within a few mrad."""
    cfg = tmp_path / "hold.toml"
    cfg.write_text('[simulate]\nduration = 0.3\n[controller]\nkind = "hold"\nkp = 30.0\n')
    assert main(["simulate", str(cfg), "--out", str(tmp_path / "o")]) == 0
    sim = read_trajectory_csv(tmp_path / "o" / "simulation.csv")
    rep = json.loads((tmp_path / "o" / "simulation.json").read_text())
    assert rep["events"] == [] and rep["final_mode"] == "F:floor+R:floor"
    assert np.all(sim["knot"] == 0)
    joints = sim.matrix(["th_F2", "th_F3", "th_F4", "th_R2", "th_R3", "th_R4"])
    assert np.abs(joints - joints[0]).max() < 0.05


def test_tvlqr_from_a_reference_lands(synthetic_run, tmp_path):
    cfg = tmp_path / "tv.toml"
    cfg.write_text(f'[simulate]\nreference = "{synthetic_run}"\n[controller]\nkind = "tvlqr"\n'
                   '[mismatch]\nmass_error = 0.1\nseed = 2\n[disturbance]\nbound = 0.2\n')
    assert main(["simulate", str(cfg), "--out", str(tmp_path / "o")]) == 0
    rep = json.loads((tmp_path / "o" / "simulation.json").read_text())
    assert rep["final_mode"] == "F:roof"
    assert [e["after"] for e in rep["events"]] == ["F:roof"]


def test_bad_config_file_exits_2(tmp_path, capsys):
    cfg = tmp_path / "bad.toml"
    cfg.write_text('[simulate]\nduration = 0.1\n[initial]\nstate = "lying"\n')
    assert main(["simulate", str(cfg), "--out", str(tmp_path / "o")]) == 2
    assert "initial.state" in capsys.readouterr().err


def test_sliding_plant_lets_the_unpowered_crouch_slip(tmp_path):
    # the crouch without torques on a floor with mu = 0.05: the no-slip plant holds both toes
    # (its contact forces may leave the cone), the Coulomb plant lets them slide apart
    reps = {}
    for sliding in ("false", "true"):
        cfg = tmp_path / f"z_{sliding}.toml"
        cfg.write_text(f'[simulate]\nduration = 0.1\nsliding = {sliding}\n[controller]\n'
                       'kind = "zero"\n[environment]\nmu = 0.05\n')
        assert main(["simulate", str(cfg), "--out", str(tmp_path / sliding)]) == 0
        reps[sliding] = json.loads((tmp_path / sliding / "simulation.json").read_text())
    assert reps["false"]["final_mode"] == "F:floor+R:floor" and reps["false"]["events"] == []
    assert reps["true"]["final_mode"] == "F:floor~right+R:floor~left"
    sim = read_trajectory_csv(tmp_path / "true" / "simulation.csv")
    assert sim["x_F"][-1] > sim["x_F"][0] and sim["x_R"][-1] < sim["x_R"][0]


def test_sliding_key_must_be_a_boolean():
    with pytest.raises(ConfigError) as e:
        parse_simulate_config({"simulate": {"duration": 0.1, "sliding": "yes"}})
    assert "simulate.sliding" in str(e.value)
