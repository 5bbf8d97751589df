"""``problem.impact_start_forces``: the toe force at a stance's first instant after an impact.

The rows live in the impact link and are built in the pinned view (its implicit equations of
motion, the whole-robot momentum rate as the toe force).  The reference is the independent
KKT forward dynamics of the 12 redundant coordinates (body constraint and wall contact with
Lagrange multipliers): with its accelerations as the link's start accelerations, the
equations-of-motion rows vanish and the force rows equal its contact force.  The slow test
solves the tracking config with the option and re-computes the kick's start force with the
simulator's contact model.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from catjump_opt.config import parse_config
from catjump_opt.errors import ConfigError
from catjump_opt.jump.links import START_ACCEL_SCALE, start_accel_names
from catjump_opt.jump.phases import env_values
from catjump_opt.jump.problem import build_jump_problem
from catjump_opt.model.contact import ContactMode, surface_normal, surface_tangent
from catjump_opt.model.dynamics import build_forward_dynamics, contact_forces
from catjump_opt.model.robot import Q_NAMES, build_robot_model

ROOT = Path(__file__).resolve().parents[2]
TRACKING = ROOT / "problems" / "wall_roof_jump_tracking.toml"


def _raw(**problem):
    raw = tomllib.loads(TRACKING.read_text())
    raw["problem"].update(problem)
    return raw


@pytest.fixture(scope="module", params=[1.0, 0.8])
def jump(request):
    return build_jump_problem(parse_config(_raw(impact_start_forces=True,
                                                impact_start_cone=request.param)))


def test_start_rows_match_the_redundant_kkt_dynamics(jump):
    cfg = jump.config
    link = next(lk for lk in jump.spec.links if lk.name == "impact_kick")
    pm = jump.phase("kick")
    n = pm.n
    assert link.w_names[2:] == start_accel_names(pm)
    assert len(link.lb) == 21 + n + 3
    model = build_robot_model(cfg.robot, cfg.env)
    fd = build_forward_dynamics(model, ContactMode(R="wall"))
    idx = [Q_NAMES.index(nm) for nm in pm.view.names]
    weight = cfg.robot.mass * cfg.robot.g
    mu = cfg.plan_mu("wall") * cfg.impact_start_cone
    nrm, tan = np.array(surface_normal("wall")), np.array(surface_tangent("wall"))
    anchor = np.array([cfg.env.wall_x, 0.25])
    X = np.concatenate([anchor, env_values(cfg)])
    qv0 = jump.q0[idx]  # any posture: the view puts the hind toe at the anchor
    rng = np.random.default_rng(7)
    xf = np.zeros(2 * 9 + 6)
    for _ in range(4):
        qv = qv0 + rng.uniform(-0.3, 0.3, n)
        dqv = rng.uniform(-3.0, 3.0, n)
        tau = rng.uniform(-8.0, 8.0, 6)
        q, dq = pm.view.state_to_redundant(qv, dqv, p=anchor)
        assert np.allclose(q[6:8], anchor) and np.allclose(dq[6:8], 0.0, atol=1e-12)
        ddq, _, lam_v = (np.array(v).ravel() for v in fd(q, dq, tau))
        f = contact_forces(ContactMode(R="wall"), lam_v)["R"]
        w = np.concatenate([[0.0, 0.0], ddq[idx] / START_ACCEL_SCALE])
        x0 = np.concatenate([qv, dqv, tau])
        g = np.array(link.fn(xf, env_values(cfg), x0, X, w)).ravel()[21:]
        scale = np.abs(ddq).max()
        np.testing.assert_allclose(g[:n], 0.0, atol=1e-9 * scale)  # equations of motion
        fn, ft = f @ nrm / weight, f @ tan / weight
        np.testing.assert_allclose(g[n:], [fn, mu * fn - ft, mu * fn + ft], rtol=1e-8,
                                   atol=1e-9)


def test_bad_values_are_named():
    raw = _raw(impact_start_forces=True)
    raw["problem"]["torque_rate_weight"] = 0.0
    with pytest.raises(ConfigError, match="impact_start_forces"):
        parse_config(raw)
    with pytest.raises(ConfigError, match="impact_start_forces"):
        parse_config(_raw(impact_start_forces="yes"))
    for bad in (0.0, 1.5):
        with pytest.raises(ConfigError, match="impact_start_cone"):
            parse_config(_raw(impact_start_cone=bad))


def test_without_the_option_the_link_has_only_the_impulse():
    jp = build_jump_problem(parse_config(_raw(impact_start_forces=False)))
    link = next(lk for lk in jp.spec.links if lk.name == "impact_kick")
    assert link.w_names == ("Lambda_x", "Lambda_y") and len(link.lb) == 21


@pytest.mark.slow
def test_solved_kick_starts_inside_the_friction_cone(tmp_path):
    """Without the option the tracking config's kick starts at f_n = 193 N, f_t = -240 N
    (outside mu = 1: the no-slip simulator hid it, a Coulomb one slides); with it the start
    force, recomputed by the simulator's redundant no-slip model, is inside the cone."""
    import csv

    from catjump_opt.jump.solve import solve_jump, write_run
    from catjump_opt.sim.robot import build_robot_hybrid

    cfg = parse_config(_raw(impact_start_forces=True))
    sol = solve_jump(cfg)
    assert sol.success, sol.result.status
    write_run(sol, tmp_path / "run", plots=False)
    rows = list(csv.DictReader(open(tmp_path / "run" / "trajectory.csv")))
    hy = build_robot_hybrid(cfg.robot, cfg.env)
    weight = cfg.robot.mass * cfg.robot.g
    for phase, mode, chain, surface in (("kick", ContactMode(R="wall"), "R", "wall"),
                                        ("land", ContactMode(F="roof"), "F", "roof")):
        r = next(r for r in rows if r["phase"] == phase)
        q = np.array([float(r[k]) for k in Q_NAMES])
        dq = np.array([float(r["d_" + k]) for k in Q_NAMES])
        tau = np.array([float(r[f"tau_{c}{j}"]) for c in "FR" for j in (2, 3, 4)])
        x = hy.consistent_state(np.concatenate([q, dq]), mode, tol=1e-10)
        fn, ft = hy.contact_forces(x, tau, mode)[chain]
        mu = cfg.env.mu(surface)
        assert fn > 0.0
        assert mu * fn - abs(ft) >= -1e-5 * weight, (phase, fn, ft)
