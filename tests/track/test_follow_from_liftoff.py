"""End to end: the tracking formulation of the wall-and-roof jump is followed from lift-off.

``problems/wall_roof_jump_tracking.toml`` (Radau(2), torques as states) is solved, its mesh
resolution is read from ``solution.json`` (re-integration defects), and the jump is simulated
from the push's lift-off under open loop and TVLQR on the nominal plant: both must land with
the fore toe within a millimetre of the reference anchor.  The push itself is not resolved
(README) and is not followed.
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
    out = tmp_path_factory.mktemp("tracking") / "run"
    code = main(["solve", str(ROOT / "problems" / "wall_roof_jump_tracking.toml"), "--out",
                 str(out), "--quiet", "--no-plots"])
    assert code == 0
    return out


def test_airborne_phases_are_resolved(run):
    res = json.loads((run / "solution.json").read_text())["resolution"]["max_position_defect"]
    for name in ("flight1", "kick", "flight2", "land"):
        assert res[name] < 1e-2, (name, res[name])


@pytest.mark.parametrize("controller", ["open-loop", "tvlqr"])
def test_followed_from_liftoff_lands(run, tmp_path, controller):
    out = tmp_path / controller
    assert main(["track", str(run), "--controller", controller, "--start-phase", "flight1",
                 "--out", str(out), "--no-plots", "--no-jit"]) == 0
    rec = json.loads((out / "tracking.json").read_text())
    r = rec["runs"][0] if "runs" in rec else rec
    assert r["error"] is None
    assert r["landed"] and r["landed_at_end"]
    assert r["landing_error_m"] < 1e-3
