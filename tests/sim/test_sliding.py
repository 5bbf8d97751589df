"""Sliding (Coulomb) contacts of the robot simulator against independent references.

References: the full (nonsymmetric) KKT systems solved densely with numpy, the explicit
constrained inverse inertia for the Rosenbrock-W solve, the energy balance (friction power
``mu f_n |v_t|`` from finite differences of the model's energy), the whole-body momentum
balance of Coulomb's law (``dp/dt = m g + f_n (n - mu s t)``), the model's own KKT forces at
the located events, and the no-slip model itself where nothing slides.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from sim_helpers import CROUCH, redundant_state, standing

from catjump_opt.errors import ConfigError, SimulationError
from catjump_opt.model.contact import surface_normal, surface_tangent
from catjump_opt.model.coordinates import build_view
from catjump_opt.model.robot import CHAIN_OFFSET, build_robot_model
from catjump_opt.params import ChainParams, Environment, RobotParams
from catjump_opt.sim import ControlSchedule, IntegratorOptions, Simulator
from catjump_opt.sim.robot import (
    all_contact_states,
    build_robot_hybrid,
    contact_label,
    parse_mode_label,
)

UNDAMPED = RobotParams(fore=ChainParams(V=(0, 0, 0, 0)), rear=ChainParams(V=(0, 0, 0, 0)))
RK4 = IntegratorOptions(method="rk4")


@pytest.fixture(scope="module")
def hy():
    return build_robot_hybrid(UNDAMPED, sliding=True)


@pytest.fixture(scope="module")
def view():
    return build_view("minimal", UNDAMPED)


def _static_torques(model, q, cm):
    J = np.vstack([np.array(model.Jb(q)), model.contact_jacobian(cm)])
    A = np.hstack([model.B, -J.T])
    return np.linalg.lstsq(A, np.array(model.G(q)).ravel(), rcond=None)[0][:6]


def _hind_toe_sliding(hy, view, vx):
    """Hind toe on the floor moving at ``vx`` [m/s], fore toe 0.15 m up (rigid translation)."""
    qm = CROUCH.copy()
    qm[2] = np.pi - 0.2
    qm[1] -= redundant_state(view, qm, np.zeros(9))[7]
    dqm = np.zeros(9)
    dqm[0] = vx
    label = "R:floor~left" if vx < 0 else "R:floor~right"
    return hy.consistent_state(redundant_state(view, qm, dqm), label), label


def _toe(x, chain, surface, part="v"):
    """Normal and tangential toe velocity (part='v') or position of ``x``."""
    o = CHAIN_OFFSET[chain] + (12 if part == "v" else 0)
    v = x[o: o + 2]
    return float(np.dot(surface_normal(surface), v)), float(np.dot(surface_tangent(surface), v))


def _dense_rows(label, mu):
    """Constraint rows J_c and force rows A_c (k, 12) of the pinned toes, written out
    independently of the simulator: a sticking toe x, y; a sliding toe n and n - mu s t."""
    st = parse_mode_label(label)
    J, A = [], []
    for c, sf in st.mode.contacts:
        o = CHAIN_OFFSET[c]
        s = st.sign(c)
        n, t = np.array(surface_normal(sf)), np.array(surface_tangent(sf))
        if s == 0:
            for k in range(2):
                e = np.zeros(12)
                e[o + k] = 1.0
                J.append(e)
                A.append(e)
        else:
            e_n, e_a = np.zeros(12), np.zeros(12)
            e_n[o: o + 2] = n
            e_a[o: o + 2] = n - mu * s * t
            J.append(e_n)
            A.append(e_a)
    return np.array(J), np.array(A)


SLIDE_LABELS = ["R:wall~up", "F:roof~left+R:wall", "F:floor~right+R:floor~left",
                "F:roof+R:wall~down"]


def test_labels_parse_round_trip_and_sliding_modes_are_built_lazily(hy):
    states = all_contact_states()
    assert len(states) == 100 and len({s.label for s in states}) == 100
    for st in states:
        assert parse_mode_label(st.label) == st
    assert contact_label("F:roof~left+R:wall~up") == "F:roof+R:wall"
    assert hy.contact_mode("R:wall~up") == hy.contact_mode("R:wall")
    assert len(hy.system.modes) == 16 and len(hy.system.lazy) == 84
    m = hy.system.mode("R:wall~up")
    assert m.control_label == "R:wall" and hy.system.mode("R:wall~up") is m
    assert {g.kind for g in m.guards} >= {"touchdown", "liftoff", "stick", "edge"}
    for bad in ("R:wall~left", "R:ceiling", "R:wall~", "F:roof+"):
        with pytest.raises(ConfigError, match="unknown contact mode"):
            hy.contact_state(bad)
    with pytest.raises(ConfigError, match="sim.friction_check"):
        build_robot_hybrid(UNDAMPED, friction_check=True, sliding=True)
    # the no-slip model has no sliding modes at all
    assert len(build_robot_hybrid(UNDAMPED).system.lazy) == 0


@pytest.mark.parametrize("label", SLIDE_LABELS)
def test_sliding_dynamics_impact_and_stiff_solve_match_dense_numpy(label):
    env = Environment(mu_floor=0.7, mu_wall=0.4, mu_roof=0.9)
    model = build_robot_model(RobotParams(), env)  # with joint friction
    hyd = build_robot_hybrid(model=model, sliding=True)
    st = parse_mode_label(label)
    rng = np.random.default_rng(7)
    q = np.array([0.0, 0.0, np.pi / 2, -1.0, 1.4, -0.9, 0.5, 0.0, np.pi / 2, 1.0, -1.4, 0.9])
    q = q + 0.1 * rng.standard_normal(12)
    dq, tau = rng.standard_normal(12), rng.standard_normal(6)
    M = np.array(model.M(q))
    D = model.friction_vector(st.mode)
    f = (model.B @ tau - D * dq - np.array(model.Cdq(q, dq)).ravel()
         - np.array(model.G(q)).ravel())
    Jb = np.array(model.Jb(q))
    mu = env.mu(st.mode.contacts[0][1]) if len(st.mode.contacts) == 1 else None
    Jc, Ac = [], []
    for c, sf in st.mode.contacts:  # each toe with its own surface's mu
        sub = "+".join(p for p in label.split("+") if p.startswith(c))
        j, a = _dense_rows(sub, env.mu(sf))
        Jc.append(j)
        Ac.append(a)
    J, A = np.vstack([Jb, *Jc]), np.vstack([Jb, *Ac])
    k = J.shape[0]
    K = np.block([[M, A.T], [J, np.zeros((k, k))]])
    rhs = np.concatenate([f, -np.array(model.dJb_dq(q, dq)).ravel(), np.zeros(k - 3)])
    sol = np.linalg.solve(K, rhs)
    x = np.concatenate([q, dq])
    ddq, lam_v = hyd.forward_dynamics(x, tau, label)
    np.testing.assert_allclose(ddq, sol[:12], rtol=1e-9, atol=1e-9 * np.abs(sol[:12]).max())
    # the world force on each toe: -(A_c rows)^T lambda, in the sticking layout
    forces = hyd.contact_forces(x, tau, label)
    r = 3
    for c, sf in st.mode.contacts:
        if st.sign(c) == 0:
            fw = -sol[12 + r: 12 + r + 2]
            r += 2
        else:
            fw = -sol[12 + r] * (np.array(surface_normal(sf))
                                 - env.mu(sf) * st.sign(c) * np.array(surface_tangent(sf)))
            r += 1
            assert forces[c][1] == pytest.approx(-env.mu(sf) * st.sign(c) * forces[c][0],
                                                 rel=1e-12)
        ref = (float(fw @ surface_normal(sf)), float(fw @ surface_tangent(sf)))
        np.testing.assert_allclose(forces[c], ref, rtol=1e-8, atol=1e-8)
    # sliding impact: [M A^T; J 0] [dq+; Lambda] = [M dq-; 0]
    sol_i = np.linalg.solve(K, np.concatenate([M @ dq, np.zeros(k)]))
    dqp = np.array(hyd._parts.impact(st)(q, dq)[0]).ravel()
    np.testing.assert_allclose(dqp, sol_i[:12], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(J @ dqp, 0.0, atol=1e-9)
    # Rosenbrock-W solve (I - hg T)^-1 (r + T s), T = [[0, 0], [0, -W D]],
    # W = M^-1 - M^-1 A^T (J M^-1 A^T)^-1 J M^-1 (explicit, dense)
    Mi = np.linalg.inv(M)
    W = Mi - Mi @ A.T @ np.linalg.solve(J @ Mi @ A.T, J @ Mi)
    T = np.zeros((24, 24))
    T[12:, 12:] = -W @ np.diag(D)
    hg, rv, sv = 2.3e-4, rng.standard_normal(24), rng.standard_normal(24)
    want = np.linalg.solve(np.eye(24) - hg * T, rv + T @ sv)
    got = np.array(hyd.system.mode(label).stiff(x, hg, rv, sv)).ravel()
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9 * np.abs(want).max())
    assert mu is None or mu > 0


def test_sliding_power_is_the_coulomb_dissipation(hy, view):
    # dE/dt along the sliding dynamics = tau . dq_motors - mu f_n |v_t| (undamped joints):
    # E from the model's energy, differentiated by central differences along xdot
    x, label = _hind_toe_sliding(hy, view, -0.4)
    tau = np.array([0.3, -0.2, 0.1, 0.2, -0.1, 0.05])
    xdot = np.array(hy.system.mode(label).dynamics(x, tau)).ravel()
    eps = 1e-6
    dE = (hy.energy(x + eps * xdot) - hy.energy(x - eps * xdot)) / (2 * eps)
    f_n, f_t = hy.contact_forces(x, tau, label)["R"]
    v_t = _toe(x, "R", "floor")[1]
    assert f_n > 0 and v_t < 0 and f_t == pytest.approx(UNDAMPED_MU * f_n, rel=1e-12)
    p_motor = float(tau @ (hy.model.B.T @ x[12:]))
    assert dE == pytest.approx(p_motor - UNDAMPED_MU * f_n * abs(v_t), abs=1e-7)
    assert UNDAMPED_MU * f_n * abs(v_t) > 0.1  # the dissipation is a real term here


UNDAMPED_MU = Environment().mu("floor")


def test_sliding_toe_obeys_the_coulomb_momentum_balance_then_sticks(hy, view):
    # hind toe alone on the floor, sliding left: the only external forces are gravity and
    # the toe force f_n (n - mu s t), so dp_x/dt = mu f_n (s = -1) and dp_y/dt = f_n - m g:
    # p_x(t) - p_x(0) = mu (p_y(t) - p_y(0) + m g t), independent of the linkage's motion
    x0, label = _hind_toe_sliding(hy, view, -0.3)
    res = Simulator(hy.system, RK4).run(x0, label, (0.0, 0.05),
                                        schedule=ControlSchedule.zoh(2000))
    ev = res.events[0]
    assert ev.name == "stick:R:floor" and ev.mode_before == label
    m, g, mu = UNDAMPED.mass, UNDAMPED.g, UNDAMPED_MU
    p0 = np.array(hy.model.linear_momentum(x0[:12], x0[12:])).ravel()
    n_slide = 0
    for t, x, mode in zip(res.t, res.x, res.mode, strict=True):
        if t > ev.t or mode != label:
            break
        p = np.array(hy.model.linear_momentum(x[:12], x[12:])).ravel()
        assert p[0] - p0[0] == pytest.approx(mu * (p[1] - p0[1] + m * g * t), abs=1e-9)
        n_slide += 1
    assert n_slide > 20
    # the event is where v_t reaches zero; the toe then sticks with its force in the cone
    # (the model's own KKT forces) and stays put
    assert abs(_toe(ev.x_minus, "R", "floor")[1]) < 1e-8
    assert ev.mode_after == "R:floor"
    lam_v = np.array(hy.model.forward_dynamics(hy.contact_mode("R:floor"))(
        ev.x_plus[:12], ev.x_plus[12:], np.zeros(6))[2]).ravel()
    f_n, f_t = lam_v[1] * -1, -lam_v[0]
    assert f_n > 0 and abs(f_t) < mu * f_n
    stuck = [x for t, x, mode in zip(res.t, res.x, res.mode, strict=True)
             if t >= ev.t and mode == "R:floor"]
    assert len(stuck) > 10
    assert np.ptp([x[6] for x in stuck]) < 1e-12


def test_stick_to_slide_where_the_cone_margin_vanishes(view):
    # a torque ramp on the standing robot (mu = 0.3): the no-slip model with the terminal
    # slip guard and the sliding model agree up to the cone crossing; there the sliding
    # model slides the toe against its no-slip tangential force, and it really moves that way
    env = Environment(mu_floor=0.3)
    model = build_robot_model(UNDAMPED, env)
    hs = build_robot_hybrid(model=model, sliding=True)
    hn = build_robot_hybrid(model=model, friction_check=True)
    x0, mode = standing(hs, view)
    tau0 = _static_torques(model, x0[:12], hs.contact_mode(mode))

    def ramp(t, x, m):
        return tau0 + np.array([4.0 * t, 0.0, 0.0, 0.0, 0.0, 0.0])

    sched = ControlSchedule.zoh(1000)
    rn = Simulator(hn.system, RK4).run(x0, mode, (0.0, 0.3), ramp, sched)
    rs = Simulator(hs.system, RK4).run(x0, mode, (0.0, 0.3), ramp, sched)
    en, es = rn.events[-1], rs.events[0]
    assert rn.status == "terminal_event" and en.kind == "slip"
    assert es.kind == "slip" and es.name == en.name and es.t == pytest.approx(en.t, abs=1e-12)
    assert es.t > 0.01
    np.testing.assert_allclose(es.x_minus, en.x_minus, atol=1e-12)
    chain = es.name.split(":")[1]
    # the robot stands still, so the margin crosses zero where a ZOH torque step moves it:
    # inside the cone under the previous sample's torque, outside under the held one
    k = int(np.flatnonzero(rs.t == es.t)[0])
    i = 0 if chain == "F" else 2
    margins = []
    for u in (rs.u[k - 1], rs.u[k]):
        lam_v = np.array(model.forward_dynamics(hs.contact_mode(mode))(
            es.x_minus[:12], es.x_minus[12:], u)[2]).ravel()
        f = -lam_v[i: i + 2]  # world force on the toe (model KKT); x = tangent, y = normal
        margins.append(0.3 * f[1] - abs(f[0]))
    assert margins[0] > 0 > margins[1]
    s = -int(np.sign(f[0]))
    want = parse_mode_label(mode).with_toe(chain, "floor", s).label
    assert es.mode_after == want
    after = [x for t, x, m in zip(rs.t, rs.x, rs.mode, strict=True)
             if es.t < t <= es.t + 0.005 and m == want]
    assert len(after) >= 3
    assert all(s * _toe(x, chain, "floor")[1] > 0 for x in after)


def test_sliding_impact_when_the_no_slip_impulse_leaves_the_cone(hy, view):
    # the tilted posture lands on its hind toe with a large horizontal velocity
    qm = CROUCH.copy()
    qm[2] = np.pi - 0.2
    qm[1] += 0.02 - redundant_state(view, qm, np.zeros(9))[7]
    dqm = np.zeros(9)
    dqm[0], dqm[1] = 3.0, -0.5
    x0 = redundant_state(view, qm, dqm)
    res = Simulator(hy.system, RK4).run(x0, "flight", (0.0, 0.08),
                                        schedule=ControlSchedule.zoh(2000))
    ev = res.events[0]
    assert ev.name == "touchdown:R:floor" and ev.mode_after == "R:floor~right"
    P = ev.impulse[2:]
    assert P[1] > 0 and P[0] == pytest.approx(-UNDAMPED_MU * P[1], rel=1e-9)  # on the cone
    # the momentum jump is the impulse; the toe's normal velocity is zeroed, it keeps sliding
    q = ev.x_minus[:12]
    dp = (np.array(hy.model.linear_momentum(q, ev.x_plus[12:])).ravel()
          - np.array(hy.model.linear_momentum(q, ev.x_minus[12:])).ravel())
    np.testing.assert_allclose(dp, P, atol=1e-9)
    v_n, v_t = _toe(ev.x_plus, "R", "floor")
    assert abs(v_n) < 1e-9 and v_t > 0.1
    # the no-slip impulse would have needed more friction than mu allows
    Lam = np.array(hy.model.impact(hy.contact_mode("R:floor"))(q, ev.x_minus[12:])[2]).ravel()
    assert abs(Lam[0]) > UNDAMPED_MU * -Lam[1] > 0
    assert hy.kinetic_energy(ev.x_plus) < hy.kinetic_energy(ev.x_minus)
    assert res.status == "t_final"


def test_the_symmetric_collapse_slides_instead_of_a_contact_paradox(view):
    # the no-slip model stops this run at t = 0.12 s with "no consistent contact set"
    # (tests/sim/test_robot_sim.py); with Coulomb contacts the toes slide apart
    qm = np.array([0.3, 0.0, np.pi, -1.2, 1.6, -1.0, 1.2, -1.6, 1.0])
    x0 = redundant_state(view, qm, np.zeros(9))
    x0[[1, 7]] += 0.05 - x0[1]
    sched = ControlSchedule.zoh(1000)
    with pytest.raises(SimulationError, match="no consistent contact set"):
        Simulator(build_robot_hybrid(UNDAMPED).system, RK4).run(x0, "flight", (0.0, 0.2),
                                                              schedule=sched)
    hs = build_robot_hybrid(UNDAMPED, sliding=True)
    res = Simulator(hs.system, RK4).run(x0, "flight", (0.0, 0.2), schedule=sched)
    assert res.status == "t_final" and res.t[-1] == pytest.approx(0.2)
    assert res.events[0].mode_after == "F:floor+R:floor"
    assert "F:floor~right+R:floor~left" in res.mode  # the toes spread
    assert res.x[:, [1, 7]].min() > -1e-8  # no toe sinks into the floor
    # passive and undamped: energy only leaves through the impact and friction
    E = np.array([hs.energy(x) for x in res.x])
    assert np.all(np.diff(E) < 1e-6) and E[-1] < E[0] - 0.1
    assert max(max(hs.drift(x, m)) for x, m in zip(res.x, res.mode, strict=True)) < 1e-8


def test_without_sliding_the_trajectory_is_bit_identical(view):
    # a touchdown, an impact and a stance inside the friction cone: no mode slides, and the
    # sliding model reproduces the no-slip model exactly
    hn = build_robot_hybrid(UNDAMPED)
    hs = build_robot_hybrid(UNDAMPED, sliding=True)
    x0, mode = standing(hn, view)
    tau = _static_torques(hn.model, x0[:12], hn.contact_mode(mode))
    idx = [3, 4, 5, 9, 10, 11]

    def hold(t, x, m):
        return tau + 5.0 * (x0[idx] - x[idx]) - 0.2 * x[[i + 12 for i in idx]]

    xa = x0.copy()
    xa[[1, 7]] += 0.01  # dropped from 1 cm: a symmetric touchdown, then the PD stance
    runs = [Simulator(h.system, RK4).run(xa, "flight", (0.0, 0.15), hold,
                                         ControlSchedule.zoh(1000)) for h in (hn, hs)]
    a, b = runs
    assert [e.name for e in a.events] == [e.name for e in b.events] != []
    assert a.mode == b.mode and not any("~" in m for m in b.mode)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.t, b.t)


def test_rosenbrock_w_follows_a_slide_with_joint_friction(view):
    # the stiff joint friction with a sliding toe: rosw at 1 ms against CVODES
    hd = build_robot_hybrid(RobotParams(), sliding=True)
    x0, label = _hind_toe_sliding(hd, view, -0.1)
    runs = {}
    for name, opts in (("rosw", IntegratorOptions(method="rosw", n_substeps=2)),
                       ("cvodes", IntegratorOptions(method="cvodes", abstol=1e-10,
                                                    reltol=1e-10))):
        runs[name] = Simulator(hd.system, opts).run(x0, label, (0.0, 0.04),
                                                    schedule=ControlSchedule.zoh(1000))
    a, b = runs["rosw"], runs["cvodes"]
    assert [e.name for e in a.events] == [e.name for e in b.events]
    assert a.events and a.events[0].name == "stick:R:floor"
    assert abs(a.events[0].t - b.events[0].t) < 1e-7  # measured 3e-9 s
    assert math.isclose(a.x[-1, 6], b.x[-1, 6], abs_tol=1e-6)  # toe x, measured 2e-8 m


def test_engine_keeps_the_input_across_a_non_resampling_event_with_the_same_label():
    # generic engine: a double integrator switching from mode "a" to "b" at x = 0.3 (an
    # identity reset that records the input it sees); both modes show the controller the
    # label "ab" (Mode.control_label); the controller's output is its call time
    import casadi as ca

    from catjump_opt.sim import Guard, HybridSystem, Mode, Reset

    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    f = ca.Function("f", [x, u], [ca.vertcat(x[1], 1.0 + 0 * u)])
    for resample in (True, False):
        seen_by_reset = []

        def reset(xm, um, seen=seen_by_reset):
            seen.append(float(um[0]))
            return Reset(xm.copy())

        g = Guard("half", ca.Function("g", [x, u], [0.3 - x[0]]), -1, "b", reset,
                  resample=resample)
        system = HybridSystem((Mode("a", f, (g,), control_label="ab"),
                               Mode("b", f, control_label="ab")), nx=2, nu=1)
        calls = []

        def ctrl(t, xv, m, calls=calls):
            calls.append((t, m))
            return np.array([t])

        res = Simulator(system, RK4).run(np.zeros(2), "a", (0.0, 1.5), ctrl,
                                         ControlSchedule.continuous(0.1))
        te = res.events[0].t
        assert te == pytest.approx(math.sqrt(0.6), abs=1e-9)  # x = t^2 / 2
        assert {m for _, m in calls} == {"ab"} and set(res.mode) == {"a", "b"}
        assert seen_by_reset == [pytest.approx(0.7)]  # the input of the step it fired in
        at_event = [t for t, _ in calls if abs(t - te) < 1e-12]
        # re-evaluated right after the event, or kept until te + 0.1 (the next regular call)
        assert at_event == ([te] if resample else [])
        k = int(np.flatnonzero(res.t == te)[-1])  # the post-event sample
        assert res.u[k, 0] == pytest.approx(te if resample else 0.7)
