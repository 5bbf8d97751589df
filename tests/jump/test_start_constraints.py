"""Start-of-jump constraints (``jump.problem.start_constraints``) against the redundant model.

At ``t = 0`` the robot is at rest in the crouch; the first phase pins the rear toe and
releases the fore toe.  The constraints are built in the pinned view from its own Lagrangian
and a numeric ``M0⁻¹``; the reference here is the independent KKT forward dynamics of the
12 redundant coordinates (body constraint + rear-toe contact, Lagrange multipliers).
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from catjump_opt.config import parse_config
from catjump_opt.errors import ConfigError
from catjump_opt.jump.problem import build_jump_problem
from catjump_opt.model.contact import ContactMode
from catjump_opt.model.dynamics import build_forward_dynamics, contact_forces
from catjump_opt.model.robot import POINT_NAMES, Q_NAMES, build_robot_model

ROOT = Path(__file__).resolve().parents[2]


def _raw(**problem):
    raw = tomllib.loads((ROOT / "problems" / "wall_roof_jump.toml").read_text())
    raw["problem"].update(problem)
    return raw


@pytest.fixture(scope="module")
def jump():
    return build_jump_problem(parse_config(_raw(torque_rate_weight=1e-4)))


def _fns(jp):
    return {c.name: c.fn for c in jp.spec.phases[0].boundary}


def test_start_constraints_match_the_redundant_kkt_dynamics(jump):
    fns = _fns(jump)
    assert {"start_normal_force", "start_friction_cone", "start_accel",
            "start_release_accel"} <= set(fns)
    cfg = jump.config
    model = build_robot_model(cfg.robot, cfg.env)
    fd = build_forward_dynamics(model, ContactMode(R="floor"))
    pm = jump.phases[0]
    n = pm.n
    q0 = jump.q0
    weight = cfg.robot.mass * cfg.robot.g
    idx = [Q_NAMES.index(nm) for nm in pm.view.names]
    k = POINT_NAMES.index("F_toe")
    import casadi as ca

    qs = ca.SX.sym("q", 12)
    jac = ca.Function("j", [qs], [ca.jacobian(model.points(qs)[1, k], qs)])
    rng = np.random.default_rng(3)
    x0 = np.asarray(jump.spec.phases[0].x0_bounds[0], float)
    for _ in range(5):
        tau = rng.uniform(-5, 5, 6)
        x = x0.copy()
        x[2 * n:] = tau
        ddq, _, lam_v = (np.array(v).ravel() for v in fd(q0, np.zeros(12), tau))
        f_r = contact_forces(ContactMode(R="floor"), lam_v)["R"]
        args = (x, x, [], 0.5)
        fn = float(fns["start_normal_force"](*args))
        assert fn == pytest.approx(f_r[1] / weight, rel=1e-8, abs=1e-10)
        cone = np.array(fns["start_friction_cone"](*args)).ravel()
        mu = cfg.env.mu("floor")
        np.testing.assert_allclose(cone, [(mu * f_r[1] - f_r[0]) / weight,
                                          (mu * f_r[1] + f_r[0]) / weight], atol=1e-9)
        acc = np.array(fns["start_accel"](*args)).ravel()
        np.testing.assert_allclose(acc, ddq[idx], rtol=1e-8, atol=1e-8)
        up = float(fns["start_release_accel"](*args))
        assert up == pytest.approx(float(jac(q0) @ ddq), rel=1e-8, abs=1e-8)


def test_bounds_follow_the_config():
    raw = _raw(torque_rate_weight=1e-4)
    raw["initial"].update(release_accel=3.0, min_normal_force=0.25, max_start_accel=70.0)
    jp = build_jump_problem(parse_config(raw))
    b = {c.name: c for c in jp.spec.phases[0].boundary}
    assert b["start_release_accel"].lb == 3.0
    assert b["start_normal_force"].lb == 0.25
    assert np.all(np.asarray(b["start_accel"].ub) == 70.0)


def test_no_start_constraints_without_torque_states():
    jp = build_jump_problem(parse_config(_raw()))
    assert not [c for c in jp.spec.phases[0].boundary if c.name.startswith("start_")]


@pytest.mark.parametrize("key,value,match", [
    (("initial", "release_accel"), -1.0, "initial.release_accel"),
    (("initial", "max_start_accel"), 0.0, "initial.max_start_accel"),
    (("problem", "normal_force_margin"), -0.1, "problem.normal_force_margin"),
    (("limits", "torque_rate_max"), 100.0, "limits.torque_rate_max"),  # needs torque states
    (("phases", 0, "mesh"), [1.0, 2.0], r"phases\[0\].mesh"),
    (("phases", 1, "torque_rate_max"), 50.0, r"phases\[1\].torque_rate_max"),
    (("phases", 1, "torque_rate_max"), -5.0, r"phases\[1\].torque_rate_max"),
    (("phases", 0, "mesh"), [1.0] * 11 + [-1.0], r"phases\[0\].mesh\[11\]"),
])
def test_bad_values_are_named(key, value, match):
    raw = _raw()
    t = raw
    for part in key[:-1]:
        t = t[part]
    t[key[-1]] = value
    with pytest.raises(ConfigError, match=match):
        parse_config(raw)


def test_torque_rate_bounds_per_phase():
    raw = _raw(torque_rate_weight=1e-4)
    raw["limits"]["torque_rate_max"] = 400.0
    raw["phases"][0]["torque_rate_max"] = 100.0
    raw["phases"][0]["mesh"] = [1.0] * 11 + [2.0]
    jp = build_jump_problem(parse_config(raw))
    push, flight = jp.spec.phases[0], jp.spec.phases[1]
    np.testing.assert_array_equal(push.u_bounds[1], np.full(6, 100.0))
    np.testing.assert_array_equal(flight.u_bounds[0], np.full(6, -400.0))
    f = push.mesh_fractions()
    assert f[-1] == pytest.approx(2 * f[0]) and f.sum() == pytest.approx(1.0)
