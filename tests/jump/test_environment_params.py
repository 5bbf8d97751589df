"""The environment's geometry as phase parameters fixed by bounds, and the jump cache.

The clearance constraints are checked against the obstacle geometry written out with numpy
(the points from the view, the floor/wall/roof numbers from the config), and a warm re-solve
through the cache against an independent solve without it.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from catjump_opt.bench import with_intervals, with_roof
from catjump_opt.config import load_config
from catjump_opt.jump.phases import ENV_NAMES, implied_floor_points
from catjump_opt.jump.problem import JumpCache, build_jump_problem
from catjump_opt.jump.solve import solve_jump, transcription_of
from catjump_opt.model.robot import POINT_NAMES
from catjump_opt.ocp import build
from catjump_opt.ocp.guess import from_result
from catjump_opt.ocp.solve import nlp_fingerprint

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def cfg():
    return with_intervals(load_config(ROOT / "problems/wall_roof_jump.toml"), divisor=4)


def _moved(cfg, **env):
    return dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, **env))


def test_geometry_is_in_the_bounds_not_in_the_graph(cfg):
    cache = JumpCache()
    a = build_jump_problem(cfg, cache)
    b = build_jump_problem(_moved(cfg, roof_y=cfg.env.roof_y + 0.03,
                                  wall_x=cfg.env.wall_x - 0.02), cache)
    na, nb = build(a.spec, transcription_of(cfg)), build(b.spec, transcription_of(cfg))
    assert nlp_fingerprint(na) == nlp_fingerprint(nb)
    for ph in b.spec.phases:
        assert ph.p_names[-3:] == ENV_NAMES
        lo, hi = ph.bounds("p")
        np.testing.assert_array_equal(lo[-3:], [cfg.env.floor_y, cfg.env.wall_x - 0.02,
                                                cfg.env.roof_y + 0.03])
        np.testing.assert_array_equal(lo[-3:], hi[-3:])
    # the wall moved: a posture search of its own; the roof alone: the first one reused
    assert len(cache.postures) == 2
    c = build_jump_problem(_moved(cfg, roof_y=0.7), cache)
    assert len(cache.postures) == 2 and len(cache.views) == 1
    assert np.array_equal(c.q0, a.q0) and c.posture_source == a.posture_source


def test_clearance_uses_the_parameter_values(cfg):
    """Floor and block clearance from the phase parameters equal the geometry by hand."""
    pb = build_jump_problem(cfg)
    i = [ph.name for ph in pb.spec.phases].index("flight2")
    ph, pm = pb.spec.phases[i], pb.phases[i]
    names = [c.name for c in ph.path]
    floor = pb.spec.function(f"phases[{i}].path[{names.index('floor_clearance')}].fn")
    block = pb.spec.function(f"phases[{i}].path[{names.index('block_clearance')}].fn")
    # with regular switches the landing (fore) toe's rows are a constraint of their own,
    # held at the interior points only
    rows = [k for k, nm in enumerate(POINT_NAMES)
            if not (cfg.regular_switches and nm == "F_toe")]
    landing = None
    if cfg.regular_switches:
        landing = pb.spec.function(
            f"phases[{i}].path[{names.index('landing_clearance')}].fn")
        assert ph.path[names.index("landing_clearance")].where == "interior"
    rng = np.random.default_rng(3)
    n = pm.n
    env = np.array([0.05, -0.35, 0.62])  # not the config's: the values must come from p
    for _ in range(5):
        q = np.concatenate([[rng.uniform(-0.5, 0.2), rng.uniform(0.2, 0.9)],
                            rng.uniform(-1.5, 1.5, n - 2)])
        x = np.concatenate([q, np.zeros(ph.n_x - n)])  # velocities (and torques) unused
        pts = np.array(pm.view.points(ca.DM(q), ca.DM(0, 1)))
        got_floor = np.array(floor(x, np.zeros(6), np.zeros(n), env)).ravel()
        got_block = np.array(block(x, np.zeros(6), np.zeros(n), env)).ravel()
        # the midpoints whose floor rows their links' ends imply are left out (see
        # tests/jump/test_phases.py)
        implied = (implied_floor_points([POINT_NAMES[k] for k in rows])
                   if cfg.drop_implied_floor_rows else ())
        floor_rows = [k for k in rows if POINT_NAMES[k] not in implied]
        np.testing.assert_allclose(got_floor, pts[1, floor_rows] - env[0], atol=1e-12)
        if landing is not None:
            f = POINT_NAMES.index("F_toe")
            got = np.array(landing(x, np.zeros(6), np.zeros(n), env)).ravel()
            np.testing.assert_allclose(
                got, [pts[1, f] - env[0], max(pts[0, f] - env[1], pts[1, f] - env[2])],
                atol=1e-12)
        for r, k in enumerate(rows):
            name = POINT_NAMES[k]
            exact = max(pts[0, k] - env[1], pts[1, k] - env[2])
            if name.endswith("_toe"):
                assert got_block[r] == pytest.approx(exact, abs=1e-12)
            else:  # the smooth under-estimate, within its log(2) smoothing band
                s = cfg.clearance_smoothing
                assert exact - s * np.log(2) - 1e-12 <= got_block[r] <= exact + 1e-12


@pytest.mark.slow
def test_warm_resolve_through_the_cache_matches_an_independent_solve(cfg):
    cache = JumpCache()
    cold = solve_jump(cfg, cache=cache)
    assert cold.result.success
    moved = with_roof(cfg, 0.02)
    warm = solve_jump(moved, warm_start=from_result(cold.result), cache=cache)
    fresh = solve_jump(moved, warm_start=from_result(cold.result))
    assert warm.result.success and fresh.result.success
    assert warm.result.objective == pytest.approx(fresh.result.objective, rel=1e-8)
    assert warm.result.iterations == fresh.result.iterations
    land = warm.result.params["land"]
    assert land["Y"] == pytest.approx(cfg.env.roof_y + 0.02, abs=1e-12)
    assert land["roof_y"] == pytest.approx(cfg.env.roof_y + 0.02, abs=1e-12)
    assert warm.result.max_violation.value < 1e-6


def test_landing_floor_clearance_is_a_final_constraint_of_the_last_phase(cfg):
    from catjump_opt.config import parse_config
    from catjump_opt.errors import ConfigError

    raw = dict(cfg.raw)
    raw["problem"] = dict(raw["problem"], landing_floor_clearance=0.02)
    pb = build_jump_problem(parse_config(raw))
    last = len(pb.spec.phases) - 1
    for i, ph in enumerate(pb.spec.phases):
        names = [c.name for c in ph.path]
        assert ("landing_floor_clearance" in names) == (i == last)
    ph, pm = pb.spec.phases[last], pb.phases[last]
    c = next(c for c in ph.path if c.name == "landing_floor_clearance")
    assert c.where == "final" and np.all(np.asarray(c.lb) == 0.02)
    # the function is the height above the floor of every point but the pinned (fore) toe
    fn = pb.spec.function(f"phases[{last}].path[{ph.path.index(c)}].fn")
    q = np.array([0.1, 0.3, 0.2, 0.4, -0.3, 0.5, 0.1, -0.2, 0.3][: pm.n])
    p = np.concatenate([[-0.6, 0.5], [0.0, -0.4, 0.5]])
    pts = np.array(pm.view.points(ca.DM(q), ca.DM(p[:2])))
    keep = [k for k, nm in enumerate(POINT_NAMES) if nm != "F_toe"]
    got = np.array(fn(np.concatenate([q, np.zeros(ph.n_x - pm.n)]), np.zeros(6),
                      np.zeros(pm.n), p)).ravel()
    np.testing.assert_allclose(got, pts[1, keep], atol=1e-12)
    raw["problem"]["landing_floor_clearance"] = -0.01
    with pytest.raises(ConfigError, match="problem.landing_floor_clearance"):
        parse_config(raw)


def test_flight_block_margin_applies_to_the_chain_that_neither_leaves_nor_lands(cfg):
    from catjump_opt.config import parse_config
    from catjump_opt.errors import ConfigError

    raw = dict(cfg.raw)
    raw["problem"] = dict(raw["problem"], flight_block_margin=0.02)
    pb = build_jump_problem(parse_config(raw))
    names = [ph.name for ph in pb.spec.phases]
    # flights pin no toe: every point has a row, but the landing toe's are a constraint of
    # their own with regular switches (flight1 lands on the hind toe, flight2 on the fore toe)
    for name, margin_chain, lands in (("flight1", "F", "R"), ("flight2", None, "F"),
                                      ("push", None, None)):
        keep = [nm for nm in POINT_NAMES
                if not (pb.config.regular_switches and nm == f"{lands}_toe")]
        ph = pb.spec.phases[names.index(name)]
        c = next(c for c in ph.path if c.name == "block_clearance")
        lb = np.asarray(c.lb, dtype=float)
        if name == "push":
            assert np.all(lb == 0.0)
            continue
        assert lb.size == len(keep)
        want = [0.02 if (margin_chain and nm.startswith(margin_chain + "_")) else 0.0
                for nm in keep]
        np.testing.assert_array_equal(lb, want)
    raw["problem"]["flight_block_margin"] = "2 cm"
    with pytest.raises(ConfigError, match="problem.flight_block_margin"):
        parse_config(raw)


def test_landing_block_margin_applies_to_every_point_of_the_landing_only(cfg):
    from catjump_opt.config import parse_config
    from catjump_opt.errors import ConfigError

    raw = dict(cfg.raw)
    raw["problem"] = dict(raw["problem"], landing_block_margin=0.02)
    pb = build_jump_problem(parse_config(raw))
    by_name = {ph.name: ph for ph in pb.spec.phases}
    for name in by_name:
        c = next(c for c in by_name[name].path if c.name == "block_clearance")
        lb = np.asarray(c.lb, dtype=float)
        if name != "land":  # no flight margin in this config, no other stance gets it
            assert np.all(lb == 0.0), name
            continue
        # the landing pins the fore toe: its rows are every other point, in POINT_NAMES order
        keep = [nm for nm in POINT_NAMES if nm != "F_toe"]
        assert lb.size == len(keep)
        np.testing.assert_array_equal(lb, np.full(len(keep), 0.02))
    raw["problem"]["landing_block_margin"] = -0.02
    with pytest.raises(ConfigError, match="problem.landing_block_margin"):
        parse_config(raw)
