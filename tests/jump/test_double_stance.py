"""The double-stance start (``contact = "F:floor+R:floor"``) and ``problem.regular_switches``.

Fast tests build the phases and check their rows against independent quantities (Newton's
law for the whole robot, the fore toe's position from the redundant coordinates); the slow
test solves ``problems/wall_roof_jump_resolved.toml`` and audits it with ``catjump check``
at ``--max-defect 1e-3`` (the acceptance criterion of a reference that can be followed from
the crouch).
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from catjump_opt.config import load_config, parse_config
from catjump_opt.jump.guess import initial_guess
from catjump_opt.jump.phases import env_values
from catjump_opt.jump.problem import build_jump_problem

ROOT = Path(__file__).resolve().parents[2]
RESOLVED = ROOT / "problems" / "wall_roof_jump_resolved.toml"


@pytest.fixture(scope="module")
def jp():
    return build_jump_problem(load_config(RESOLVED))


def _path(spec, name):
    return next(c for c in spec.path if c.name == name)


def test_double_stance_phase_layout(jp):
    crouch, push = jp.spec.phases[0], jp.spec.phases[1]
    assert jp.phases[0].view.name == "pinned_R"
    assert jp.phases[0].mode.contacts == (("F", "floor"), ("R", "floor"))
    assert crouch.z_names[-6:] == ("lam_F_x", "lam_F_y", "mu_q_x", "mu_q_y", "mu_dq_x",
                                   "mu_dq_y")
    assert crouch.x0_bounds is not None and push.x0_bounds is None  # the push starts free
    assert not [b for b in push.boundary if b.name.startswith("start_")]
    link = jp.spec.links[0]
    assert (link.name, link.before, link.after) == ("release_crouch", "crouch", "push")
    assert _path(crouch, "release").where == "final"
    assert _path(crouch, "held_normal_force").where == "interior"


def test_guess_holds_the_fore_toe_at_rest(jp):
    crouch = jp.spec.phases[0]
    g = initial_guess(jp).phases["crouch"]
    n = jp.phases[0].n
    x = np.asarray(g.x, dtype=float)
    anchor = np.array([g.p["X"], g.p["Y"]])
    p = np.concatenate([anchor, env_values(jp.config)])  # p = [anchor; environment]
    hold = _path(crouch, "held_toe").fn(x, np.zeros(6), np.asarray(g.z, dtype=float), p)
    np.testing.assert_allclose(np.array(hold).ravel(), 0.0, atol=1e-12)
    # the anchor is the crouch's fore toe, on the floor
    toe = np.array(jp.phases[0].view.to_redundant(x[:n], anchor)).ravel()[0:2]
    np.testing.assert_allclose(toe, jp.q0[0:2], atol=1e-12)
    assert abs(toe[1] - jp.config.env.floor_y) < 1e-12


def test_toe_forces_split_newtons_law(jp):
    pm = jp.phases[0]
    n = pm.n
    rng = np.random.default_rng(1)
    q, dq = rng.normal(size=n), rng.normal(size=n)
    z = rng.normal(size=n + 2)
    p = np.array([0.15, 0.0])
    fF, fR = (np.array(v).ravel() for v in pm.toe_forces()(q, dq, z, p))
    np.testing.assert_allclose(fF, -z[n:])
    m, g = jp.config.robot.mass, jp.config.robot.g
    a = np.array(pm.view.com_acc(q, dq, z[:n], p)).ravel()
    np.testing.assert_allclose(fF + fR, m * (a + np.array([0.0, g])), rtol=1e-12)
    with pytest.raises(ValueError, match="toe_forces"):
        pm.toe_force()


def test_regular_switches_rows():
    raw = tomllib.loads((ROOT / "problems" / "wall_roof_jump_tracking.toml").read_text())
    plain = build_jump_problem(parse_config(raw))
    raw["problem"]["regular_switches"] = True
    reg = build_jump_problem(parse_config(raw))
    push0, push1 = plain.spec.phases[0], reg.spec.phases[0]
    assert np.size(_path(push0, "lift_off").ub) == 1
    assert np.size(_path(push1, "lift_off").ub) == 2  # normal and tangential force
    assert _path(push0, "normal_force").where == "all"
    assert _path(push1, "normal_force").where == "interior"
    assert _path(push1, "friction_cone").where == "interior"
    f0, f1 = plain.spec.phases[1], reg.spec.phases[1]  # flight1 lands on the hind toe
    assert not [c for c in f0.path if c.name == "landing_clearance"]
    land = _path(f1, "landing_clearance")
    assert land.where == "interior" and np.size(land.ub) == 2
    n1, n0 = (np.size(_path(f, "block_clearance").lb) for f in (f1, f0))
    assert n1 + 1 == n0  # the landing toe moved to landing_clearance
    land_phase = reg.spec.phases[-1]  # the landing ends the jump: no lift-off, rows at all points
    assert _path(land_phase, "normal_force").where == "all"


@pytest.mark.slow
def test_resolved_wall_jump_passes_the_check(tmp_path):
    from catjump_opt.check import check_run
    from catjump_opt.io import read_json, read_trajectory_csv
    from catjump_opt.jump.solve import solve_jump, write_run

    sol = solve_jump(load_config(RESOLVED))
    assert sol.result.status == "Solve_Succeeded"
    out = write_run(sol, tmp_path / "run", plots=False)
    rep = check_run(out, tolerances={"resolution": 1e-3})
    failed = {k: (v.worst, v.where) for k, v in rep.items.items() if not v.passed}
    assert not failed, failed
    js = read_json(out / "solution.json")
    assert [p["contact"] for p in js["phases"]] == ["F:floor+R:floor", "R:floor", "flight",
                                                    "R:wall", "flight", "F:roof"]
    assert [i["surface"] for i in js["impacts"]] == ["wall", "roof"]
    assert max(js["resolution"]["max_position_defect"].values()) < 1e-3
    assert max(js["resolution"]["max_momentum_drift"].values()) < 1e-2
    # the fore toe carries weight in the crouch and none at its release
    tab = read_trajectory_csv(out / "trajectory.csv")
    rows = np.nonzero(np.array(tab.phase) == "crouch")[0]
    assert tab["f_F_y"][rows[0]] > 1.0
    assert abs(tab["f_F_y"][rows[-1]]) < 1e-6 and abs(tab["f_F_x"][rows[-1]]) < 1e-6
    # ... with the fore leg not pivoting about the toe, so that the released toe's free
    # acceleration (the toe joint's friction stops with the contact) is the held one, zero
    assert abs(tab["d_th_F1"][rows[-1]]) < 1e-6
    from catjump_opt.model.contact import ContactMode
    from catjump_opt.model.dynamics import build_forward_dynamics
    from catjump_opt.model.robot import Q_NAMES, TAU_NAMES, build_robot_model

    model = build_robot_model(sol.problem.config.robot, sol.problem.config.env)
    i = rows[-1]
    ddq = np.array(build_forward_dynamics(model, ContactMode(R="floor"))(
        tab.matrix(Q_NAMES)[i], tab.matrix(tuple("d_" + n for n in Q_NAMES))[i],
        tab.matrix(TAU_NAMES)[i])[0]).ravel()
    assert abs(ddq[1]) < 1e-3  # y of the fore toe: no jump into the floor at the release
