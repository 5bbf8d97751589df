"""The robot's hybrid simulation against independent references.

References: conservation laws, the ballistic fall of a rigid posture (closed form), a root
found with scipy ``brentq`` on a dense DOP853 re-integration of the model's flight dynamics,
Carnot's theorem for perfectly inelastic impacts, the momentum balance of an impulse, a
least-squares statics solve, and the exact mass-scaling symmetry of the equations of motion.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq
from sim_helpers import CROUCH, redundant_state, standing

from catjump_opt.errors import ConfigError, SimulationError
from catjump_opt.model.contact import ContactMode
from catjump_opt.model.coordinates import build_view
from catjump_opt.params import ChainParams, RobotParams
from catjump_opt.sim import ControlSchedule, IntegratorOptions, RunOptions, Simulator
from catjump_opt.sim.robot import all_contact_modes, build_robot_hybrid

UNDAMPED = RobotParams(fore=ChainParams(V=(0, 0, 0, 0)), rear=ChainParams(V=(0, 0, 0, 0)))
TIGHT = IntegratorOptions(method="cvodes", abstol=1e-12, reltol=1e-12)


@pytest.fixture(scope="module")
def hy():
    return build_robot_hybrid(UNDAMPED)


@pytest.fixture(scope="module")
def view():
    return build_view("minimal", UNDAMPED)


def _energy(hy, x):
    return hy.energy(x)


def test_sixteen_modes_and_bad_labels(hy):
    assert len(hy.system.modes) == 16 == len(all_contact_modes())
    assert hy.contact_mode("F:roof+R:wall") == ContactMode(F="roof", R="wall")
    with pytest.raises(ConfigError, match="unknown contact mode"):
        hy.contact_mode("R:ceiling")
    with pytest.raises(ConfigError, match="x0"):
        hy.consistent_state(np.zeros(10), "flight")


def test_passive_flight_conserves_energy_and_angular_momentum(hy, view):
    qm = np.array([0.5, 1.3, 2.8, 0.6, -1.0, 0.4, 0.8, -1.2, 0.5])
    dqm = np.array([0.8, 2.0, 3.0, 4.0, -3.0, 2.0, -5.0, 3.0, 1.0])
    x0 = redundant_state(view, qm, dqm)
    res = Simulator(hy.system, TIGHT).run(x0, "flight", (0.0, 0.5),
                                          schedule=ControlSchedule.continuous(0.01))
    assert res.events == () and set(res.mode) == {"flight"}
    E = np.array([_energy(hy, x) for x in res.x])
    L = np.array([float(hy.model.angular_momentum(x[:12], x[12:])) for x in res.x])
    T0 = hy.kinetic_energy(x0)
    assert np.max(np.abs(E - E[0])) <= 1e-8 * T0
    assert np.max(np.abs(L - L[0])) <= 1e-8 * abs(L[0])
    assert max(max(hy.drift(x, "flight")) for x in res.x) < 1e-8


@pytest.mark.parametrize("method", ["cvodes", "rk4"])
def test_rigid_posture_touches_down_at_ballistic_time(hy, view, method):
    # zero joint rates in uniform gravity: the posture stays rigid and falls like a point
    x0 = redundant_state(view, CROUCH, np.zeros(9))
    lowest = min(x0[1], x0[7])
    shift = 0.12 - lowest
    x0[[1, 7]] += shift
    vy = -0.4
    x0[[13, 19]] = vy  # translate both toes (hence the whole body) downward
    x0[[12, 18]] = 0.25
    h0 = min(x0[1], x0[7])
    g = UNDAMPED.g
    t_exp = (vy + math.sqrt(vy**2 + 2 * g * h0)) / g
    opts = TIGHT if method == "cvodes" else IntegratorOptions(method="rk4")
    res = Simulator(hy.system, opts).run(x0, "flight", (0.0, t_exp + 0.002),
                                         schedule=ControlSchedule.zoh(1000))
    td = res.events_of("touchdown")
    assert td, "no touchdown found"
    chain = "F" if x0[1] < x0[7] else "R"
    assert td[0].name == f"touchdown:{chain}:floor"
    assert abs(td[0].t - t_exp) < 1e-6
    assert td[0].mode_before == "flight" and td[0].mode_after in (f"{chain}:floor", "flight")


def _flight_rhs(model):
    fd = model.forward_dynamics(ContactMode())
    z = np.zeros(6)

    def rhs(t, x):
        return np.concatenate([x[12:], np.array(fd(x[:12], x[12:], z)[0]).ravel()])

    return rhs


def test_spinning_drop_touchdown_matches_brentq_on_dense_reintegration(hy, view):
    dqm = np.array([0.3, -0.2, 2.0, 1.5, -2.0, 1.0, -1.0, 2.0, -1.5])
    x0 = redundant_state(view, CROUCH, dqm)
    x0[[1, 7]] += 0.15 - min(x0[1], x0[7])
    res = Simulator(hy.system, IntegratorOptions(method="rk4")).run(
        x0, "flight", (0.0, 0.2), schedule=ControlSchedule.continuous(0.001))
    first = res.events[0]
    assert first.kind == "touchdown"
    chain = first.name.split(":")[1]
    iy = 1 if chain == "F" else 7
    ref = solve_ivp(_flight_rhs(hy.model), (0.0, first.t + 0.01), x0, method="DOP853",
                    rtol=1e-12, atol=1e-12, dense_output=True)
    ts = np.linspace(0.0, first.t + 0.01, 2001)
    y = ref.sol(ts)[iy]
    k = int(np.flatnonzero(y <= 0.0)[0])
    t_ref = brentq(lambda t: ref.sol(t)[iy], ts[k - 1], ts[k], xtol=1e-14)
    other = 7 if iy == 1 else 1
    assert np.all(ref.sol(np.linspace(0, t_ref, 500))[other] > 0)  # the other toe is above
    assert abs(first.t - t_ref) < 1e-6


def test_impacts_lose_exactly_the_carnot_energy(hy, view):
    dqm = np.array([0.3, -0.2, 2.0, 1.5, -2.0, 1.0, -1.0, 2.0, -1.5])
    x0 = redundant_state(view, CROUCH, dqm)
    x0[[1, 7]] += 0.15 - min(x0[1], x0[7])
    # CVODES: joint rates reach ~150 rad/s in the collapse, too fast for RK4 at 1 ms to close
    # the energy balance to 1e-8 (it leaves 4e-5 J)
    res = Simulator(hy.system, TIGHT).run(x0, "flight", (0.0, 0.3),
                                          schedule=ControlSchedule.continuous(0.005))
    impacts = res.events_of("touchdown")
    assert len(impacts) >= 1
    loss = 0.0
    for ev in impacts:
        q = ev.x_minus[:12]
        M = np.array(hy.model.M(q))
        jump = ev.x_minus[12:] - ev.x_plus[12:]
        carnot = 0.5 * jump @ M @ jump  # kinetic energy of the velocity jump
        dT = hy.kinetic_energy(ev.x_minus) - hy.kinetic_energy(ev.x_plus)
        assert dT == pytest.approx(carnot, rel=1e-9, abs=1e-12)
        assert carnot > 0
        np.testing.assert_allclose(ev.x_minus[:12], ev.x_plus[:12], atol=1e-9)  # no jump in q
        # linear momentum jumps by the world impulses on the toes
        p_m = np.array(hy.model.linear_momentum(q, ev.x_minus[12:])).ravel()
        p_p = np.array(hy.model.linear_momentum(q, ev.x_plus[12:])).ravel()
        np.testing.assert_allclose(p_p - p_m, ev.impulse[0:2] + ev.impulse[2:4], atol=1e-10)
        loss += carnot
    # no damping, no torque: everything else conserves energy (lift-offs included)
    E0, E1 = _energy(hy, res.x[0]), _energy(hy, res.x[-1])
    assert abs((E0 - loss) - E1) <= 1e-8 * hy.kinetic_energy(x0)


def _static_torques(model, q, mode):
    """Least-norm statics: G = B tau - J^T lam (an independent linear solve)."""
    J = np.vstack([np.array(model.Jb(q)), model.contact_jacobian(mode)])
    A = np.hstack([model.B, -J.T])
    return np.linalg.lstsq(A, np.array(model.G(q)).ravel(), rcond=None)[0][:6]


def test_standing_at_rest_stays_at_rest_without_drift(hy, view):
    x0, mode = standing(hy, view)
    tau = _static_torques(hy.model, x0[:12], hy.contact_mode(mode))
    ddq = np.array(hy.model.forward_dynamics(hy.contact_mode(mode))(x0[:12], x0[12:], tau)[0])
    assert np.abs(ddq).max() < 1e-9  # the statics solve is an equilibrium of the simulator
    # constant torques leave the 5-dof stance linkage (marginally) unstable, so round-off grows;
    # a PD about the posture on top of the static torques holds it
    idx = [3, 4, 5, 9, 10, 11]

    def hold(t, x, m):
        return tau + 5.0 * (x0[idx] - x[idx]) - 0.2 * x[[i + 12 for i in idx]]

    res = Simulator(hy.system, IntegratorOptions(method="rk4")).run(
        x0, mode, (0.0, 1.0), controller=hold, schedule=ControlSchedule.zoh(1000))
    assert res.events == () and set(res.mode) == {mode}
    assert np.max(np.abs(res.x - x0)) < 1e-9
    assert max(max(hy.drift(x, mode)) for x in res.x) < 1e-8
    f = hy.normal_forces(x0, tau, mode)
    assert f["F"] + f["R"] == pytest.approx(UNDAMPED.mass * UNDAMPED.g, rel=1e-10)


def test_liftoff_fires_when_the_normal_force_reaches_zero(hy, view):
    x0, mode = standing(hy, view)
    tau = _static_torques(hy.model, x0[:12], hy.contact_mode(mode))
    tau = tau + np.array([0.5, 0.0, 0.0, 0.0, 0.0, 0.0])  # unbalanced: it tips, a toe unloads
    assert min(hy.normal_forces(x0, tau, mode).values()) > 0  # both toes push at the start
    # (stop before t = 0.173 s, where this passive no-slip scenario runs out of consistent
    # contact sets: see test_symmetric_landing_pins_both_toes_in_one_impact)
    res = Simulator(hy.system, IntegratorOptions(method="rk4")).run(
        x0, mode, (0.0, 0.17), controller=lambda t, x, m: tau,
        schedule=ControlSchedule.zoh(1000))
    lifts = res.events_of("liftoff")
    assert lifts and lifts[0].name == "liftoff:F:floor" and lifts[0].mode_after == "R:floor"
    for ev in lifts:
        chain = ev.name.split(":")[1]
        f_at = hy.normal_forces(ev.x_minus, tau, ev.mode_before)[chain]
        assert abs(f_at) < 1e-6  # zero crossing located (force rate ~ 1e2..1e3 N/s)
        i = int(np.flatnonzero(res.t == ev.t)[0])
        f_before = hy.normal_forces(res.x[i - 1], tau, ev.mode_before)[chain]
        assert f_before > 0
    # the free toe leaves upward, the constraint drift stays at round-off in every mode
    assert max(max(hy.drift(x, m)) for x, m in zip(res.x, res.mode, strict=True)) < 1e-8


def test_mass_mismatch_plant_is_simulated(view):
    # M, C, G are linear in the masses: a plant with masses x s driven by s tau moves exactly
    # like the nominal plant driven by tau; driven by tau itself it does not.
    s = 1.3
    nominal = build_robot_hybrid(UNDAMPED)
    heavy = build_robot_hybrid(UNDAMPED.scaled(mass_scale=s))
    x0 = redundant_state(view, CROUCH, np.zeros(9))
    x0[[1, 7]] += 0.05 - min(x0[1], x0[7])
    ref = x0[[3, 4, 5, 9, 10, 11]] + 0.3

    def pd(t, x, m):  # designed on the nominal plant
        return 2.0 * (ref - x[[3, 4, 5, 9, 10, 11]]) - 0.05 * x[[15, 16, 17, 21, 22, 23]]

    opts = IntegratorOptions(method="rk4")
    sched = ControlSchedule.zoh(1000)
    r_nom = Simulator(nominal.system, opts).run(x0, "flight", (0.0, 0.2), pd, sched)
    r_heavy_scaled = Simulator(heavy.system, opts).run(
        x0, "flight", (0.0, 0.2), lambda t, x, m: s * pd(t, x, m), sched)
    r_heavy = Simulator(heavy.system, opts).run(x0, "flight", (0.0, 0.2), pd, sched)
    assert len(r_nom.events) >= 1
    assert [e.name for e in r_nom.events] == [e.name for e in r_heavy_scaled.events]
    # the second event is the hind toe's re-touchdown 0.2 ms after a bounce, approached at
    # 1.3 mm/s: rounding-level state differences (5e-11 m) move that root by 4e-8 s
    np.testing.assert_allclose([e.t for e in r_nom.events],
                               [e.t for e in r_heavy_scaled.events], atol=1e-7)
    np.testing.assert_allclose(r_nom.x_final, r_heavy_scaled.x_final, atol=1e-7)
    assert np.max(np.abs(r_nom.x_final - r_heavy.x_final)) > 1e-3


def test_robot_nan_torque_raises_with_mode(hy, view):
    x0 = redundant_state(view, CROUCH, np.zeros(9))
    x0[[1, 7]] += 0.2
    with pytest.raises(SimulationError, match="'flight'"):
        Simulator(hy.system, IntegratorOptions(method="rk4")).run(
            x0, "flight", (0.0, 0.05), lambda t, x, m: np.full(6, np.inf if t > 0.01 else 0.0),
            ControlSchedule.zoh(1000), options=RunOptions())


def test_friction_check_stops_where_the_cone_margin_vanishes(view):
    from catjump_opt.model.robot import build_robot_model
    from catjump_opt.params import Environment

    env = Environment(mu_floor=0.3)
    model = build_robot_model(UNDAMPED, env)
    hy_f = build_robot_hybrid(model=model, friction_check=True)
    x0, mode = standing(hy_f, view)
    tau0 = _static_torques(hy_f.model, x0[:12], hy_f.contact_mode(mode))
    f0 = hy_f.contact_forces(x0, tau0, mode)
    assert all(abs(ft) < 0.3 * fn for fn, ft in f0.values())  # starts inside the cone
    tau = tau0 + np.array([0.5, 0.0, 0.0, 0.0, 0.0, 0.0])
    res = Simulator(hy_f.system, IntegratorOptions(method="rk4")).run(
        x0, mode, (0.0, 0.2), controller=lambda t, x, m: tau, schedule=ControlSchedule.zoh(1000))
    assert res.status == "terminal_event" and res.events[-1].kind == "slip"
    ev = res.events[-1]
    chain = ev.name.split(":")[1]
    # independent evaluation with the model's own KKT solve
    from catjump_opt.model.dynamics import contact_forces

    cm = hy_f.contact_mode(ev.mode_before)
    lam_v = np.array(model.forward_dynamics(cm)(ev.x_minus[:12], ev.x_minus[12:], tau)[2])
    f = contact_forces(cm, lam_v)[chain]
    assert abs(0.3 * f[1] - abs(f[0])) < 1e-6
    assert res.t_final == ev.t


def test_a_pulling_contact_at_the_start_is_released_at_once(hy, view):
    x0, mode = standing(hy, view)
    tau = _static_torques(hy.model, x0[:12], hy.contact_mode(mode))
    tau = tau + np.array([3.0, 0.0, 0.0, 0.0, 0.0, 0.0])  # large unbalanced torque
    f = hy.normal_forces(x0, tau, mode)
    pulling = [c for c, v in f.items() if v < 0]
    assert pulling  # the scenario really starts with a pulling toe
    res = Simulator(hy.system, IntegratorOptions(method="rk4")).run(
        x0, mode, (0.0, 0.01), controller=lambda t, x, m: tau, schedule=ControlSchedule.zoh(1000))
    first = res.events[0]
    assert first.t == 0.0 and first.kind == "liftoff" and first.name.split(":")[1] in pulling


def test_disturbance_torques_are_seeded_bounded_and_applied(hy, view):
    from catjump_opt.sim import PiecewiseConstantDisturbance, SmoothDisturbance

    x0, mode = standing(hy, view)
    tau = _static_torques(hy.model, x0[:12], hy.contact_mode(mode))
    idx = [3, 4, 5, 9, 10, 11]

    def hold(t, x, m):
        return tau + 5.0 * (x0[idx] - x[idx]) - 0.2 * x[[i + 12 for i in idx]]

    sim = Simulator(hy.system, IntegratorOptions(method="rk4"))
    sched = ControlSchedule.zoh(1000)

    def run(dist):
        return sim.run(x0, mode, (0.0, 0.1), hold, sched, disturbance=dist)

    d1 = PiecewiseConstantDisturbance(nu=6, bound=0.05, period=0.01, seed=1, t_end=1.0)
    a, b = run(d1), run(PiecewiseConstantDisturbance(nu=6, bound=0.05, period=0.01, seed=1,
                                                     t_end=1.0))
    c = run(PiecewiseConstantDisturbance(nu=6, bound=0.05, period=0.01, seed=2, t_end=1.0))
    np.testing.assert_array_equal(a.x, b.x)  # reproducible
    assert np.abs(a.x_final - c.x_final).max() > 1e-9  # the seed matters
    assert np.abs(a.x_final - x0).max() > 1e-7  # the disturbance moves the robot
    for t, xk, uk in zip(a.t[:-1], a.x[:-1], a.u[:-1], strict=True):
        # recorded input = controller (sampled at the 1 kHz ticks) + disturbance
        np.testing.assert_allclose(uk, hold(t, xk, mode) + d1(t), atol=1e-12)
    s = run(SmoothDisturbance(nu=6, bound=0.05, f_max=20.0, seed=3))
    assert s.events == () and max(max(hy.drift(x, mode)) for x in s.x) < 1e-8


@pytest.mark.parametrize("surface", ["wall", "roof"])
def test_touchdown_on_wall_and_roof_at_ballistic_time(hy, view, surface):
    # a rigid posture translating without rotation: every point moves ballistically
    env = hy.env
    x0 = redundant_state(view, CROUCH, np.zeros(9))
    toes_x, toes_y = x0[[0, 6]], x0[[1, 7]]
    g = UNDAMPED.g
    if surface == "wall":
        # toes 0.1 m right of the wall, below the roof top and well above the floor
        x0[[0, 6]] += env.wall_x + 0.1 - toes_x.min()
        x0[[1, 7]] += 0.3 - toes_y.max()
        vx, vy = -1.0, 0.8
        k = int(np.argmin(x0[[0, 6]]))
        t_exp = (x0[[0, 6]][k] - env.wall_x) / -vx
        assert 0.3 + vy * t_exp - 0.5 * g * t_exp**2 < env.roof_y  # still beside the wall
    else:
        # toes 0.1 m above the roof, left of the wall edge
        x0[[0, 6]] += env.wall_x - 0.05 - toes_x.max()
        x0[[1, 7]] += env.roof_y + 0.1 - toes_y.min()
        vx, vy = -0.2, -0.3
        k = int(np.argmin(x0[[1, 7]]))
        h0 = x0[[1, 7]][k] - env.roof_y
        t_exp = (vy + math.sqrt(vy**2 + 2 * g * h0)) / g
    x0[[12, 18]] = vx
    x0[[13, 19]] = vy
    res = Simulator(hy.system, IntegratorOptions(method="rk4")).run(
        x0, "flight", (0.0, t_exp + 0.001), schedule=ControlSchedule.zoh(1000))
    chain = "FR"[k]
    td = res.events_of("touchdown")[0]
    assert td.name == f"touchdown:{chain}:block"
    assert abs(td.t - t_exp) < 1e-6
    assert td.mode_after == f"{chain}:{surface}"
    n = np.array([1.0, 0.0]) if surface == "wall" else np.array([0.0, 1.0])
    j = 0 if chain == "F" else 2
    assert td.impulse[j: j + 2] @ n > 0  # the surface pushes


def test_projection_keeps_drift_at_round_off_where_raw_rk4_drifts():
    from catjump_opt.sim.benchmark import MODE, standing_state, static_torques

    idx = [3, 4, 5, 9, 10, 11]
    worst = {}
    for proj in (True, False):
        hy_p = build_robot_hybrid(project=proj)
        x0 = standing_state(hy_p)
        tau0 = static_torques(hy_p, x0)
        ref = x0[idx] + 0.3 * np.array([1, -1, 1, -1, 1, -1])

        def pd(t, x, m, tau0=tau0, ref=ref):
            return tau0 + 5.0 * (ref - x[idx]) - 0.2 * x[[i + 12 for i in idx]]

        r = Simulator(hy_p.system, IntegratorOptions(method="rk4")).run(
            x0, MODE, (0.0, 1.0), pd, ControlSchedule.zoh(1000))
        assert r.events == ()
        assert np.abs(r.x[-1, idx] - x0[idx]).max() > 0.2  # the joints really move
        worst[proj] = max(max(hy_p.drift(x, m)) for x, m in zip(r.x, r.mode, strict=True))
    assert worst[True] < 1e-12
    assert worst[False] > 1e-9  # RK4 at 1 ms alone violates the constraints measurably


def test_symmetric_landing_pins_both_toes_in_one_impact(hy, view):
    # a mirror-symmetric posture falling flat: both toes reach the floor at the same instant
    qm = np.array([0.3, 0.0, np.pi, -1.2, 1.6, -1.0, 1.2, -1.6, 1.0])
    x0 = redundant_state(view, qm, np.zeros(9))
    assert abs(x0[1] - x0[7]) < 1e-12
    x0[[1, 7]] += 0.05 - x0[1]
    t_exp = math.sqrt(2 * 0.05 / UNDAMPED.g)
    sim = Simulator(hy.system, IntegratorOptions(method="rk4"))
    res = sim.run(x0, "flight", (0.0, t_exp + 0.01), schedule=ControlSchedule.zoh(1000))
    td = res.events[0]
    assert abs(td.t - t_exp) < 1e-6
    assert td.mode_after == "F:floor+R:floor"
    assert np.all(td.impulse[[1, 3]] > 0)  # both toes received a normal impulse
    assert res.x[:, [1, 7]].min() > -1e-8  # no toe sinks into the floor
    # the passive robot then collapses until no contact set is consistent (a toe would have to
    # pull to stay, and sinks when released): a clear error instead of a silent penetration
    with pytest.raises(SimulationError, match="no consistent contact set.*t=0.12"):
        sim.run(x0, "flight", (0.0, 0.2), schedule=ControlSchedule.zoh(1000))
