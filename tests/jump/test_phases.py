"""The clearance rows of a phase, and the floor rows that ``drop_implied_floor_rows`` leaves out.

The rows left out must be implied by the rows kept: checked on the robot's geometry (each
midpoint is the mean of its link's ends, by an independent numpy forward kinematics) and on
the rows themselves at random states (every dropped row is the mean of two kept rows).
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from catjump_opt.jump.phases import clearance_constraints, implied_floor_points
from catjump_opt.model.robot import POINT_NAMES, robot_points
from catjump_opt.params import RobotParams

ROOT = Path(__file__).resolve().parents[2]
CHAIN = ("toe", "joint1", "joint2", "joint3")


def test_implied_points_are_the_midpoints_between_two_rows():
    assert implied_floor_points(POINT_NAMES) == tuple(
        f"{c}_mid{i}" for c in ("F", "R") for i in (1, 2, 3, 4))
    # the pinned (or landing) hind toe has no row: its link's midpoint keeps its own
    no_rear_toe = [n for n in POINT_NAMES if n != "R_toe"]
    assert "R_mid1" not in implied_floor_points(no_rear_toe)
    assert "R_mid2" in implied_floor_points(no_rear_toe)
    no_junction = [n for n in POINT_NAMES if n != "junction"]
    assert set(implied_floor_points(no_junction)) == {
        f"{c}_mid{i}" for c in ("F", "R") for i in (1, 2, 3)}
    assert implied_floor_points(["F_toe", "F_joint1"]) == ()


def _numpy_chain(base, phis, lengths):
    """Joint positions and link midpoints of one chain from absolute link angles [m]."""
    joints, mids = [np.asarray(base, float)], []
    for phi, ell in zip(phis, lengths, strict=True):
        e = np.array([np.cos(phi), np.sin(phi)])
        mids.append(joints[-1] + 0.5 * ell * e)
        joints.append(joints[-1] + ell * e)
    return joints, mids


def test_each_midpoint_is_the_mean_of_its_links_ends():
    params = RobotParams()
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, 12)
        pts = np.asarray(robot_points(q, params).full())
        named = dict(zip(POINT_NAMES, pts.T, strict=True))
        for c in ("F", "R"):
            ends = [f"{c}_{n}" for n in CHAIN] + ["junction"]
            for i in range(1, 5):
                a, b = named[ends[i - 1]], named[ends[i]]
                if ends[i] == "junction" and c == "F":
                    continue  # the fore chain meets the junction only on the body constraint
                assert np.allclose(named[f"{c}_mid{i}"], 0.5 * (a + b), atol=1e-12)
        # the points agree with a numpy forward kinematics of the rear chain (q = x, y, phis)
        joints, mids = _numpy_chain(q[6:8], np.cumsum(q[8:12]), params.rear.l)
        assert np.allclose(named["R_joint3"], joints[3], atol=1e-12)
        assert np.allclose(named["R_mid4"], mids[3], atol=1e-12)


@pytest.mark.parametrize("phase", ["push", "flight1", "kick", "flight2", "land"])
def test_dropped_floor_rows_are_means_of_kept_rows(wall_jump, phase):
    pm = wall_jump.phase(phase)
    cfg = wall_jump.config
    landing = {"flight1": "R", "flight2": "F"}.get(phase)
    keep = clearance_constraints(pm, cfg, landing, drop_implied=False)
    drop = clearance_constraints(pm, cfg, landing, drop_implied=True)
    assert [c.name for c in keep] == [c.name for c in drop]
    full, pruned = keep[0], drop[0]
    assert full.name == "floor_clearance"
    n_x, n_u, n_z, n_p = (full.fn.size1_in(i) for i in range(4))
    rng = np.random.default_rng(7)
    for _ in range(4):
        args = [rng.normal(size=n) for n in (n_x, n_u, n_z, n_p)]
        a = np.asarray(full.fn(*args)).ravel()
        b = np.asarray(pruned.fn(*args)).ravel()
        assert 0 < b.size < a.size
        # the pruned rows are a subset of the full rows; every missing row lies between two
        # kept rows (a mean of them), so it is >= 0 whenever they are
        kept = [np.flatnonzero(np.isclose(a, v, atol=0, rtol=0))[0] for v in b]
        missing = sorted(set(range(a.size)) - set(kept))
        assert len(missing) == a.size - b.size
        for m in missing:
            pairs = [(i, j) for i in kept for j in kept if i < j
                     and abs(0.5 * (a[i] + a[j]) - a[m]) < 1e-12]
            assert pairs, f"{phase}: floor row {m} is not the mean of two kept rows"
    # the other rows are untouched
    for c, d in zip(keep[1:], drop[1:], strict=True):
        assert np.array_equal(c.lb, d.lb) and c.fn.size1_out(0) == d.fn.size1_out(0)


def test_the_config_key_is_checked():
    from catjump_opt.config import parse_config
    from catjump_opt.errors import ConfigError

    raw = wall_jump_raw()
    raw["problem"]["drop_implied_floor_rows"] = "yes"
    with pytest.raises(ConfigError, match="problem.drop_implied_floor_rows"):
        parse_config(raw)
    on = dict(wall_jump_raw())
    on["problem"] = {**on["problem"], "drop_implied_floor_rows": True}
    assert parse_config(on).drop_implied_floor_rows is True
    off = dict(wall_jump_raw())
    off["problem"] = {k: v for k, v in off["problem"].items() if k != "drop_implied_floor_rows"}
    assert parse_config(off).drop_implied_floor_rows is False


def wall_jump_raw() -> dict:
    return tomllib.loads((ROOT / "problems" / "wall_roof_jump.toml").read_text())
