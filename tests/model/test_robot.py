"""The full robot model against independent references.

References: pinocchio (another rigid-body engine), central finite differences, a second
derivation in other coordinates (minimal and toe-pinned views), conservation laws, statics.
"""

from __future__ import annotations

import itertools

import casadi as ca
import numpy as np
import pytest

from catjump_opt.model.contact import ContactMode
from catjump_opt.model.coordinates import build_view, pinned_contact_force, redundant_to_minimal
from catjump_opt.model.robot import build_robot_model
from catjump_opt.params import ChainParams, RobotParams

RNG = np.random.default_rng(0)
SURF = (None, "floor", "wall", "roof")
ALL_MODES = [ContactMode(F=f, R=r) for f, r in itertools.product(SURF, SURF)]


@pytest.fixture(scope="module")
def model():
    return build_robot_model()


@pytest.fixture(scope="module")
def minimal():
    return build_view("minimal")


def random_state(view, rng=RNG):
    qm = rng.uniform(-1.5, 1.5, view.n)
    qm[0:2] = rng.uniform(-0.3, 0.3, 2) if view.name == "minimal" else qm[0:2]
    return qm, rng.normal(size=view.n)


def test_mass_matrix_symmetric_positive_definite(model):
    for _ in range(50):
        q = RNG.uniform(-3, 3, 12)
        M = np.array(model.M(q))
        assert np.allclose(M, M.T, atol=1e-15)
        assert np.linalg.eigvalsh(M).min() > 1e-6
    for name in ("minimal", "pinned_F", "pinned_R"):
        v = build_view(name)
        for _ in range(20):
            qv, _ = random_state(v)
            M = np.array(v.M(qv, np.zeros(v.n_params)))
            assert np.allclose(M, M.T, atol=1e-15)
            assert np.linalg.eigvalsh(M).min() > 1e-7


def test_body_constraint_jacobians_against_finite_differences(model):
    h = 1e-6
    for _ in range(10):
        q = RNG.uniform(-3, 3, 12)
        dq = RNG.normal(size=12)
        J = np.array(model.Jb(q))
        Jfd = np.column_stack([
            (np.array(model.Cb(q + h * e)) - np.array(model.Cb(q - h * e))).ravel() / (2 * h)
            for e in np.eye(12)
        ])
        assert np.abs(J - Jfd).max() < 1e-8
        dJdq_fd = (np.array(model.Jb(q + h * dq)) - np.array(model.Jb(q - h * dq))) @ dq / (2 * h)
        assert np.abs(np.array(model.dJb_dq(q, dq)).ravel() - dJdq_fd).max() < 1e-7


def test_minimal_coordinates_satisfy_body_constraint_and_round_trip(model, minimal):
    params = RobotParams()
    for _ in range(20):
        qm, _ = random_state(minimal)
        q = np.array(minimal.to_redundant(qm, [])).ravel()
        assert np.abs(np.array(model.Cb(q))).max() < 1e-13
        back = np.array(ca.evalf(redundant_to_minimal(ca.DM(q), params))).ravel()
        assert np.allclose(back, qm, atol=1e-12)


@pytest.mark.parametrize("mode", ALL_MODES, ids=lambda m: m.label)
def test_redundant_and_minimal_views_give_same_acceleration(model, minimal, mode):
    fd_red = model.forward_dynamics(mode)
    fd_min = minimal.forward_dynamics(mode)
    for _ in range(5):
        qm, dqm = random_state(minimal)
        tau = RNG.normal(size=6)
        ddqm, lam_m = fd_min(qm, dqm, tau, [])
        q, dq, ddq = minimal.state_to_redundant(qm, dqm, np.array(ddqm).ravel())
        ddq_r, _, lam_r = fd_red(q, dq, tau)
        ddq_r = np.array(ddq_r).ravel()
        assert np.abs(ddq_r - ddq).max() <= 1e-9 * np.abs(ddq_r).max()
        assert np.allclose(np.array(lam_m).ravel(), np.array(lam_r).ravel(), rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("chain,surface", [("R", "floor"), ("R", "wall"), ("F", "roof")])
def test_pinned_view_matches_redundant_model_and_newton(model, chain, surface):
    v = build_view(f"pinned_{chain}")
    mode = ContactMode(**{chain: surface})
    anchor = np.array([0.1, 0.2])
    force = pinned_contact_force(v, mode)
    for _ in range(5):
        qp, dqp = random_state(v)
        tau = RNG.normal(size=6)
        ddqp, _ = v.forward_dynamics(mode)(qp, dqp, tau, anchor)
        q, dq, ddq = v.state_to_redundant(qp, dqp, np.array(ddqp).ravel(), anchor)
        ddq_r, _, lam_r = model.forward_dynamics(mode)(q, dq, tau)
        ddq_r = np.array(ddq_r).ravel()
        assert np.abs(ddq_r - ddq).max() <= 1e-9 * np.abs(ddq_r).max()
        f = np.array(force(qp, dqp, ddqp, anchor)).ravel()
        assert np.allclose(f, -np.array(lam_r).ravel(), rtol=1e-9, atol=1e-9)


def _pinocchio_chain(c: ChainParams, g: float):
    pin = pytest.importorskip("pinocchio")
    m = pin.Model()
    m.gravity.linear = np.array([0.0, -g, 0.0])
    zero = pin.Inertia(1e-300, np.zeros(3), np.zeros((3, 3)) + 0)  # massless slider links
    jx = m.addJoint(0, pin.JointModelPX(), pin.SE3.Identity(), "x")
    m.appendBodyToJoint(jx, zero, pin.SE3.Identity())
    jy = m.addJoint(jx, pin.JointModelPY(), pin.SE3.Identity(), "y")
    m.appendBodyToJoint(jy, zero, pin.SE3.Identity())
    parent = jy
    offset = pin.SE3.Identity()
    for i in range(4):
        j = m.addJoint(parent, pin.JointModelRZ(), offset, f"th{i + 1}")
        inertia = pin.Inertia(c.m[i], np.array([c.a[i], 0.0, 0.0]), np.diag([0.0, 0.0, c.J[i]]))
        m.appendBodyToJoint(j, inertia, pin.SE3.Identity())
        parent = j
        offset = pin.SE3(np.eye(3), np.array([c.l[i], 0.0, 0.0]))
    return m


def test_chain_dynamics_agree_with_pinocchio(model):
    pin = pytest.importorskip("pinocchio")
    params = RobotParams(fore=ChainParams(m=(0.1, 0.2, 0.3, 0.4), a=(0.02, 0.05, 0.07, 0.1)))
    mdl = build_robot_model(params)
    worst_M = worst_h = 0.0
    for chain, off in (("F", 0), ("R", 6)):
        pm = _pinocchio_chain(params.chain(chain), params.g)
        data = pm.createData()
        for _ in range(20):
            q = RNG.uniform(-3, 3, 12)
            dq = RNG.normal(size=12)
            qc, dqc = q[off : off + 6], dq[off : off + 6]
            Mp = pin.crba(pm, data, qc)
            Mp = np.triu(Mp) + np.triu(Mp, 1).T
            hp = pin.nonLinearEffects(pm, data, qc, dqc)
            M = np.array(mdl.M(q))[off : off + 6, off : off + 6]
            h = (np.array(mdl.Cdq(q, dq)) + np.array(mdl.G(q))).ravel()[off : off + 6]
            worst_M = max(worst_M, np.abs(M - Mp).max() / np.abs(Mp).max())
            worst_h = max(worst_h, np.abs(h - hp).max() / np.abs(hp).max())
    assert worst_M < 1e-12
    assert worst_h < 1e-12


def _integrate(model, mode, q0, dq0, tau, t_end, n_out=11):
    fd = model.forward_dynamics(mode)
    x = ca.MX.sym("x", 24)
    ode = ca.vertcat(x[12:], fd(x[:12], x[12:], tau)[0])
    grid = np.linspace(0, t_end, n_out)
    F = ca.integrator("F", "cvodes", {"x": x, "ode": ode}, 0.0, grid,
                      {"abstol": 1e-13, "reltol": 1e-13, "max_num_steps": 100000})
    return grid, np.array(F(x0=np.concatenate([q0, dq0]))["xf"])


def test_unforced_flight_conserves_energy_momentum_and_is_ballistic(minimal):
    params = RobotParams(fore=ChainParams(V=(0, 0, 0, 0)), rear=ChainParams(V=(0, 0, 0, 0)))
    mdl = build_robot_model(params)
    qm = np.array([0.0, 0.4, 2.8, 0.6, -1.0, 0.4, 0.8, -1.2, 0.5])
    dqm = np.array([0.8, 2.0, 3.0, 4.0, -3.0, 2.0, -5.0, 3.0, 1.0])
    q0, dq0 = build_view("minimal", params).state_to_redundant(qm, dqm)
    t, X = _integrate(mdl, ContactMode(), q0, dq0, np.zeros(6), 1.0)
    T0, V0 = (float(v) for v in mdl.energy(q0, dq0))
    L0 = float(mdl.angular_momentum(q0, dq0))
    c0 = np.array(mdl.com(q0)).ravel()
    v0 = np.array(mdl.com_velocity(q0, dq0)).ravel()
    for k in range(len(t)):
        q, dq = X[:12, k], X[12:, k]
        T, V = (float(v) for v in mdl.energy(q, dq))
        assert abs(T + V - T0 - V0) <= 1e-8 * (T0 + abs(V0))
        assert abs(float(mdl.angular_momentum(q, dq)) - L0) <= 1e-8 * abs(L0)
        c = np.array(mdl.com(q)).ravel()
        ballistic = c0 + v0 * t[k] + 0.5 * np.array([0.0, -params.g]) * t[k] ** 2
        assert np.abs(c - ballistic).max() < 1e-9
        assert np.abs(np.array(mdl.Cb(q))).max() < 1e-8


def _static_torques(model, q, mode):
    """Least-norm statics: G = B tau - J^T lam for tau and lam (independent linear solve)."""
    J = np.vstack([np.array(model.Jb(q)), model.contact_jacobian(mode)])
    A = np.hstack([model.B, -J.T])
    sol = np.linalg.lstsq(A, np.array(model.G(q)).ravel(), rcond=None)[0]
    return sol[:6]


def test_standing_at_rest_in_double_stance(model, minimal):
    mode = ContactMode(F="floor", R="floor")
    qm = np.array([0.0, 0.0, np.pi, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    # crouched symmetric posture: legs bent, feet on the floor
    qm[3:6] = [-1.2, 1.6, -1.0]
    qm[6:9] = [1.2, -1.6, 1.0]
    q, _ = minimal.state_to_redundant(qm, np.zeros(9))
    qm[1] -= q[7]  # lower the body until the rear toe is on the floor
    q, dq = minimal.state_to_redundant(qm, np.zeros(9))
    assert abs(q[1]) < 1e-12 and abs(q[7]) < 1e-12
    tau = _static_torques(model, q, mode)
    ddq, _, lam_v = model.forward_dynamics(mode)(q, dq, tau)
    assert np.abs(np.array(ddq)).max() < 1e-9
    f = -np.array(lam_v).ravel()
    assert abs(f[1] + f[3] - 1.63 * 9.81) < 1e-9
    t, X = _integrate(model, mode, q, dq, tau, 1.0)
    for k in range(len(t)):
        qk = X[:12, k]
        assert np.abs(np.array(model.Cb(qk))).max() < 1e-9
        assert np.abs(qk[[0, 1, 6, 7]] - q[[0, 1, 6, 7]]).max() < 1e-9


@pytest.mark.parametrize("new_contact", [("R", "floor"), ("R", "wall"), ("F", "roof")])
def test_impact_map_properties(model, minimal, new_contact):
    chain, surface = new_contact
    mode = ContactMode(**{chain: surface})
    imp = model.impact(mode)
    n = (0.0, 1.0) if surface != "wall" else (1.0, 0.0)
    o = 0 if chain == "F" else 6
    for _ in range(10):
        qm, dqm = random_state(minimal)
        # the toe approaches along the normal (no tangential velocity): for a no-slip impact
        # the normal impulse is then provably >= 0 (the contact's inverse inertia is PD).
        Tm = np.array(minimal.T(qm, []))[o : o + 2]
        tangent = np.array([n[1], -n[0]]) @ Tm
        dqm = dqm - tangent * (tangent @ dqm) / (tangent @ tangent)
        q, dq = minimal.state_to_redundant(qm, dqm)
        if float(np.dot(n, dq[o : o + 2])) > 0:
            dqm = -dqm
            q, dq = minimal.state_to_redundant(qm, dqm)
        assert float(np.dot(n, dq[o : o + 2])) < 0
        dqp, Lb, Lv = (np.array(v).ravel() for v in imp(q, dq))
        J = np.vstack([np.array(model.Jb(q)), model.contact_jacobian(mode)])
        assert np.abs(J @ dqp).max() < 1e-10
        T_minus = 0.5 * dq @ np.array(model.M(q)) @ dq
        T_plus = 0.5 * dqp @ np.array(model.M(q)) @ dqp
        assert T_plus <= T_minus + 1e-12
        impulse = -Lv  # world impulse on the toe
        assert np.dot(n, impulse) >= -1e-12
        p_minus = np.array(model.linear_momentum(q, dq)).ravel()
        p_plus = np.array(model.linear_momentum(q, dqp)).ravel()
        assert np.allclose(p_plus - p_minus, impulse, atol=1e-11)


@pytest.mark.parametrize("name", ["minimal", "pinned_F", "pinned_R"])
def test_dalembert_inertial_terms_equal_lagrangian_terms(name):
    v = build_view(name)
    p = np.array([0.1, 0.0])[: v.n_params]
    for _ in range(10):
        qv, dqv = random_state(v)
        ddqv = RNG.normal(size=v.n)
        lag = (np.array(v.M(qv, p)) @ ddqv + np.array(v.Cdq(qv, dqv, p)).ravel()
               + np.array(v.G(qv, p)).ravel())
        dal = np.array(v.inertial(qv, dqv, ddqv, p)).ravel()
        assert np.abs(dal - lag).max() <= 1e-12 * max(1.0, np.abs(lag).max())


@pytest.mark.parametrize("name", ["minimal", "pinned_F", "pinned_R"])
def test_mass_bias_equals_the_lagrangian_mass_matrix_and_bias(name):
    # the explicit M and C dq + G that compiled controllers take from the d'Alembert form
    v = build_view(name)
    qs, dqs, ps = ca.SX.sym("q", v.n), ca.SX.sym("dq", v.n), ca.SX.sym("p", v.n_params)
    M_sx, b_sx = v.mass_bias(qs, dqs, ps)
    fn = ca.Function("mb", [qs, dqs, ps], [M_sx, b_sx])
    p = np.array([0.1, 0.0])[: v.n_params]
    for _ in range(5):
        qv, dqv = random_state(v)
        M, b = (np.array(x) for x in fn(qv, dqv, p))
        np.testing.assert_allclose(M, np.array(v.M(qv, p)), rtol=0, atol=1e-13)
        lag = np.array(v.Cdq(qv, dqv, p)).ravel() + np.array(v.G(qv, p)).ravel()
        assert np.abs(b.ravel() - lag).max() <= 1e-12 * max(1.0, np.abs(lag).max())
