"""End to end: the resolved wall-and-roof jump is followed from the release of the fore toe.

``problems/wall_roof_jump_resolved.toml`` (double-stance crouch, regular contact switches, a
2 cm block margin in the first flight) is solved and checked by ``catjump check --max-defect
1e-3`` (re-integration with the redundant KKT dynamics, independent of the collocation); then
TVLQR on the nominal plant follows it from the push (the crouch's double stance is not
tracked) through the wall kick to the roof: it must land with the fore toe within a few
millimetres of the reference anchor, and every phase within 1e-2 rad of the reference.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from catjump_opt.cli import main

ROOT = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("resolved") / "run"
    assert main(["solve", str(ROOT / "problems" / "wall_roof_jump_resolved.toml"), "--out",
                 str(out), "--quiet", "--no-plots"]) == 0
    return out


def test_resolved_everywhere(run):
    assert main(["check", str(run), "--max-defect", "1e-3"]) == 0


def test_tvlqr_follows_it_from_the_release_to_the_roof(run, tmp_path, capsys):
    out = tmp_path / "tvlqr"
    assert main(["track", str(run), "--controller", "tvlqr", "--start-phase", "push",
                 "--out", str(out), "--no-plots", "--no-jit"]) == 0
    rec = json.loads((out / "tracking.json").read_text())
    r = rec["runs"][0] if "runs" in rec else rec
    assert r["error"] is None and r["landed"], r
    assert r["landing_error_m"] < 5e-3
    errs = {k: v for k, v in r["max_tracking_error"].items() if v is not None}
    assert set(errs) == {"push", "flight1", "kick", "flight2", "land"}
    assert max(errs.values()) < 1e-2, errs
    # the double stance itself is refused with a hint, not followed silently
    code = main(["track", str(run), "--controller", "tvlqr", "--out", str(tmp_path / "x"),
                 "--no-plots"])
    assert code != 0 and "--start-phase push" in capsys.readouterr().err
