"""``[solver] coarse_start``: the jump solved on a coarse mesh first, then on the config's mesh.

The fine solution is audited by ``catjump check`` (the run's files re-checked against the
problem's constraints with its own code path) and by the sizes of the two stages; a failed
coarse stage must not be used as the fine guess.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from catjump_opt.check import check_run
from catjump_opt.cli import main
from catjump_opt.config import load_config
from catjump_opt.io import read_json
from catjump_opt.jump.solve import _coarse_stage

ROOT = Path(__file__).resolve().parents[2]
VERTICAL = ROOT / "problems/vertical_jump.toml"


@pytest.mark.slow
def test_coarse_start_solves_the_fine_mesh_from_the_coarse_solution(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["solve", str(VERTICAL), "--out", str(out), "--quiet", "--no-plots",
                 "--coarse-start", "3"]) == 0
    printed = capsys.readouterr().out
    assert "coarse start:" in printed
    sol = read_json(out / "solution.json")
    cfg = load_config(VERTICAL)
    stage = sol["solver"]["coarse_start"]
    assert stage["divisor"] == 3 and stage["used"] is True
    assert stage["intervals"] == sum(max(2, round(p.intervals / 3)) for p in cfg.phases)
    assert stage["iterations"] > 0 and stage["time_s"] > 0
    assert sol["solver"]["success"] is True
    assert sol["solver"]["max_violation"]["value"] < 1e-6
    # the written trajectory is on the config's own mesh
    assert sol["config"]["phases"][0]["intervals"] == cfg.phases[0].intervals
    assert check_run(out).passed


def test_a_failed_coarse_stage_is_not_used():
    cfg = replace(load_config(VERTICAL), coarse_start=2)
    stage, guess = _coarse_stage(cfg, None, {"max_iter": 2}, None)
    assert stage.status == "Maximum_Iterations_Exceeded"
    assert stage.used is False and guess is None
    assert stage.iterations == 2


def test_coarse_start_flag_must_be_positive(capsys):
    assert main(["solve", str(VERTICAL), "--out", "unused", "--coarse-start", "0"]) == 2
    assert "--coarse-start" in capsys.readouterr().err
