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


def test_the_landing_keeps_its_margins(run):
    """Every point but the fore toe stays 2 cm from the block at the landing's collocation
    points (the rows of the margin; between them and at the impact instant, where Radau has no
    point, within 5 mm of it) and 3 cm above the floor at its end, by the redundant kinematics
    of the written trajectory and the obstacle geometry in numpy (the NLP rows use the pinned
    view and a smooth under-estimate of the block clearance)."""
    import casadi as ca
    import numpy as np

    from catjump_opt.config import load_config
    from catjump_opt.io import read_trajectory_csv
    from catjump_opt.model.robot import POINT_NAMES, Q_NAMES, robot_points

    cfg = load_config(ROOT / "problems" / "wall_roof_jump_resolved.toml")
    assert (cfg.landing_block_margin, cfg.landing_floor_clearance) == (0.02, 0.03)
    tab = read_trajectory_csv(run / "trajectory.csv")
    rows = np.flatnonzero(np.array(tab.phase) == "land")
    assert rows.size > 10
    q = tab.matrix(list(Q_NAMES))[rows]
    qs = ca.SX.sym("q", 12)
    pts = ca.Function("p", [qs], [robot_points(qs, cfg.robot)])
    others = [i for i, nm in enumerate(POINT_NAMES) if nm != "F_toe"]
    env = cfg.env
    knot = tab["knot"][rows] > 0.5
    block, floor = [], []
    for k in range(q.shape[0]):
        P = np.array(pts(q[k]))[:, others]
        block.append(float(np.maximum(P[0] - env.wall_x, P[1] - env.roof_y).min()))
        floor.append(float((P[1] - env.floor_y).min()))
    block = np.array(block)
    assert knot.sum() >= 10
    assert block[knot].min() >= 0.02 - 1e-6, block[knot].min()
    assert block.min() >= 0.015, block.min()
    assert floor[-1] >= 0.03 - 1e-6, floor[-1]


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
