"""Tests of the stochastic dynamic manipulability measure and the initial-posture selection.

Independent references: Monte Carlo over sampled torques through the constrained dynamics,
Newton's law for the COM (m a_com = toe force + weight), the toe-pinned coordinate view (a
second derivation of the dynamics in other coordinates), numpy forward kinematics written here,
and static moment balance.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from catjump_opt.errors import ConfigError
from catjump_opt.model.contact import ContactMode
from catjump_opt.model.coordinates import build_view, pinned_to_redundant
from catjump_opt.model.manipulability import (
    DOUBLE_STANCE,
    HIND_STANCE,
    com_acceleration_map,
    double_stance_normal_forces,
    holding_torques,
    manipulability,
    select_initial_posture,
)
from catjump_opt.model.robot import build_robot_model
from catjump_opt.params import Environment, RobotParams

PARAMS = RobotParams()
ENV = Environment()
MODEL = build_robot_model(PARAMS, ENV)
TAU_MAX = np.array([0.8, 1.0, 1.2, 1.5, 1.3, 0.9])
DIRECTION = np.array([-0.5, math.sqrt(3) / 2])
LIMITS = np.array([[-2.8, 2.8]] * 6)
BODY_HEIGHT = (0.08, 0.16)


def q_of(z, x_rear: float = 0.0) -> np.ndarray:
    return np.array(pinned_to_redundant("R", z, [x_rear, 0.0], PARAMS)).ravel()


# a crouched posture (hind toe pinned at the origin), not necessarily in double stance
Z0 = np.array([1.3, 0.9, -1.6, 2.6, 0.6, -1.1, 1.2])
Q0 = q_of(Z0)


# ------------------------------------------------------------------------- the measure
def test_measure_against_monte_carlo_with_newtons_law() -> None:
    """E[(d.a)^2] and Var(d.a) from sampled torques; a_com from the toe force (Newton)."""
    rng = np.random.default_rng(0)
    n = 20000
    w = rng.uniform(-math.sqrt(3), math.sqrt(3), size=(6, n))  # zero mean, unit variance
    tau = TAU_MAX[:, None] * w
    fd = MODEL.forward_dynamics(HIND_STANCE).map(n)
    _, _, lam_v = fd(np.tile(Q0[:, None], n), np.zeros((12, n)), tau)
    force = -np.array(lam_v)  # world force on the hind toe
    acc = force / PARAMS.mass + np.array([[0.0], [-PARAMS.g]])
    s = DIRECTION @ acc
    res = manipulability(MODEL, Q0, DIRECTION, TAU_MAX)
    # standard errors of the sample mean of s^2 and of the sample variance
    se_m2 = np.std(s**2) / math.sqrt(n)
    assert abs(np.mean(s**2) - res.second_moment) < 5 * se_m2
    se_var = np.std((s - s.mean()) ** 2) / math.sqrt(n)
    assert abs(np.var(s) - res.value) < 5 * se_var
    assert abs(np.mean(s) - res.drift) < 5 * np.std(s) / math.sqrt(n)
    assert res.value > 1.0  # not trivially zero


def test_affine_map_against_pinned_view_dynamics() -> None:
    """A, b from the redundant KKT model equal those of the toe-pinned view (7 coordinates)."""
    view = build_view("pinned_R", PARAMS)
    p = np.array([0.0, 0.0])
    M = np.array(view.M(Z0, p))
    G = np.array(view.G(Z0, p)).ravel()
    B = np.array(view.B(Z0, p))
    ddq_b = np.linalg.solve(M, -G)
    ddq_a = np.linalg.solve(M, B)
    zero = np.zeros(7)
    b_ref = np.array(view.com_acc(Z0, zero, ddq_b, p)).ravel()
    A_ref = np.column_stack(
        [np.array(view.com_acc(Z0, zero, ddq_a[:, j], p)).ravel() - np.array(
            view.com_acc(Z0, zero, zero, p)).ravel() for j in range(6)]
    )
    A, b = com_acceleration_map(MODEL, HIND_STANCE)(Q0)
    assert np.allclose(np.array(A), A_ref, atol=1e-9)
    assert np.allclose(np.array(b).ravel(), b_ref, atol=1e-9)


def test_invariances() -> None:
    base = manipulability(MODEL, Q0, DIRECTION, TAU_MAX)
    for k in (0.5, 3.0):
        scaled = manipulability(MODEL, Q0, DIRECTION, k * TAU_MAX)
        assert scaled.value == pytest.approx(k**2 * base.value, rel=1e-12)
        assert scaled.drift == pytest.approx(base.drift, rel=1e-12)
    flipped = manipulability(MODEL, Q0, -DIRECTION, TAU_MAX)
    assert flipped.value == pytest.approx(base.value, rel=1e-12)
    assert flipped.drift == pytest.approx(-base.drift, rel=1e-12)
    # the direction is normalised
    assert manipulability(MODEL, Q0, 7 * DIRECTION, TAU_MAX).value == pytest.approx(base.value)
    # horizontal translation of the whole robot changes nothing
    moved = manipulability(MODEL, q_of(Z0, x_rear=0.37), DIRECTION, TAU_MAX)
    assert moved.value == pytest.approx(base.value, rel=1e-10)
    assert np.allclose(moved.A, base.A, atol=1e-10)
    # the value is the quadratic form of the ellipse matrix
    E = base.ellipse
    for ang in np.linspace(0, math.pi, 5):
        d = np.array([math.cos(ang), math.sin(ang)])
        assert manipulability(MODEL, Q0, d, TAU_MAX).value == pytest.approx(d @ E @ d, rel=1e-10)
    # permuting tau_max changes the value in general: each motor has its own column of A
    assert manipulability(MODEL, Q0, DIRECTION, TAU_MAX[::-1]).value != pytest.approx(
        base.value, rel=1e-3
    )


def test_flight_mode_torques_cannot_move_the_com() -> None:
    res = manipulability(MODEL, Q0, DIRECTION, TAU_MAX, mode=ContactMode())
    assert np.allclose(res.A, 0.0, atol=1e-10)
    assert np.allclose(res.b, [0.0, -PARAMS.g], atol=1e-10)
    assert res.value == pytest.approx(0.0, abs=1e-16)


def test_double_stance_map_obeys_newtons_law() -> None:
    """Other modes: in double stance a = (f_F + f_R) / m - g e_y for any torque."""
    gen = np.random.default_rng(5)
    q = None
    while q is None:
        q = random_crouched_posture(gen)
    A, b = (np.array(x) for x in com_acceleration_map(MODEL, DOUBLE_STANCE)(q))
    rng = np.random.default_rng(7)
    for _ in range(5):
        tau = rng.normal(size=6)
        _, _, lam_v = MODEL.forward_dynamics(DOUBLE_STANCE)(q, np.zeros(12), tau)
        lam_v = np.array(lam_v).ravel()
        acc = -(lam_v[0:2] + lam_v[2:4]) / PARAMS.mass - np.array([0.0, PARAMS.g])
        assert np.allclose(A @ tau + b.ravel(), acc, atol=1e-9)


def test_bad_arguments_are_named() -> None:
    with pytest.raises(ConfigError, match="direction"):
        manipulability(MODEL, Q0, [0.0, 0.0], TAU_MAX)
    with pytest.raises(ConfigError, match=r"tau_max\[2\]"):
        manipulability(MODEL, Q0, DIRECTION, [1, 1, -1, 1, 1, 1])
    with pytest.raises(ConfigError, match="q"):
        manipulability(MODEL, Q0[:9], DIRECTION, TAU_MAX)
    with pytest.raises(ConfigError, match=r"joint_limits\[1\]"):
        bad = LIMITS.copy()
        bad[1] = (1.0, -1.0)
        select_initial_posture(PARAMS, ENV, DIRECTION, TAU_MAX, bad)
    with pytest.raises(ConfigError, match="body_height"):
        select_initial_posture(PARAMS, ENV, DIRECTION, TAU_MAX, LIMITS, body_height=(0.2, 0.1))


# ------------------------------------------------------------------------- double stance
def numpy_points(q: np.ndarray) -> dict[str, np.ndarray]:
    """Joint positions and link COMs of both chains, written independently with numpy."""
    out: dict[str, np.ndarray] = {}
    coms, masses = [], []
    for name, o, c in (("F", 0, PARAMS.fore), ("R", 6, PARAMS.rear)):
        p = q[o : o + 2].astype(float)
        phi = 0.0
        out[f"{name}0"] = p
        for i in range(4):
            phi += q[o + 2 + i]
            e = np.array([math.cos(phi), math.sin(phi)])
            coms.append(p + c.a[i] * e)
            masses.append(c.m[i])
            p = p + c.l[i] * e
            out[f"{name}{i + 1}"] = p
    m = np.array(masses)
    out["com"] = (m[:, None] * np.array(coms)).sum(axis=0) / m.sum()
    return out


def double_stance_posture(z: np.ndarray) -> np.ndarray | None:
    """Close the fore leg on the floor by rotating it about the shoulder (th_F4), if possible."""
    grid = np.linspace(LIMITS[2, 0], LIMITS[2, 1], 60)

    def y_toe(t):
        zz = z.copy()
        zz[6] = t
        return q_of(zz)[1]

    vals = np.array([y_toe(t) for t in grid])
    idx = np.nonzero(np.sign(vals[:-1]) != np.sign(vals[1:]))[0]
    if idx.size == 0:
        return None
    z = z.copy()
    z[6] = brentq(y_toe, grid[idx[0]], grid[idx[0] + 1], xtol=1e-14)
    return q_of(z)


def independent_feasibility(q: np.ndarray, margin: float = 0.01, clearance: float = 0.005):
    """Every constraint of select_initial_posture, checked with numpy kinematics."""
    pts = numpy_points(q)
    problems = []
    if abs(q[1]) > 1e-7 or abs(q[7]) > 1e-7:
        problems.append("toe off the floor")
    if np.linalg.norm(pts["F4"] - pts["R4"]) > 1e-7:
        problems.append("junctions differ")
    joints = q[[3, 4, 5, 9, 10, 11]]
    if np.any(joints < LIMITS[:, 0] - 1e-7) or np.any(joints > LIMITS[:, 1] + 1e-7):
        problems.append("joint limit")
    for k in ("F1", "F2", "F3", "R1", "R2", "R3", "R4"):
        if pts[k][1] < clearance - 1e-7:
            problems.append(f"{k} below floor clearance")
    for k in ("F0", "R0", "F1", "F2", "F3", "R1", "R2", "R3", "R4"):
        if pts[k][0] < ENV.wall_x + clearance - 1e-7:
            problems.append(f"{k} in the wall")
    xc = pts["com"][0]
    if not (q[0] + margin - 1e-7 <= xc <= q[6] - margin + 1e-7):
        problems.append("COM not between the toes")
    if np.linalg.norm(pts["R3"] - pts["R0"]) > 0.75 * sum(PARAMS.rear.l[:3]) + 1e-7:
        problems.append("hind leg not crouched")
    for k in ("F3", "R3"):
        if not BODY_HEIGHT[0] - 1e-7 <= pts[k][1] <= BODY_HEIGHT[1] + 1e-7:
            problems.append(f"body end {k} height")
    return problems


def test_normal_forces_statics_match_kkt_holding_forces() -> None:
    rng = np.random.default_rng(1)
    checked = 0
    while checked < 4:
        q = double_stance_posture(np.concatenate([
            rng.uniform([0.8, 0.4, -2.2, 2.0], [2.0, 1.6, -0.6, 3.0]), rng.uniform(-1.5, 1.5, 3)
        ]))
        if q is None:
            continue
        checked += 1
        nf, nr = double_stance_normal_forces(MODEL, q)
        tau, forces = holding_torques(MODEL, q)
        ddq, _, _ = MODEL.forward_dynamics(DOUBLE_STANCE)(q, np.zeros(12), tau)
        assert np.max(np.abs(np.array(ddq))) < 1e-8  # the torques really hold the posture
        assert forces["F"][1] == pytest.approx(nf, abs=1e-8)
        assert forces["R"][1] == pytest.approx(nr, abs=1e-8)
        assert nf + nr == pytest.approx(PARAMS.mass * PARAMS.g, rel=1e-12)
        # force balance of the whole robot at rest
        assert forces["F"][0] + forces["R"][0] == pytest.approx(0.0, abs=1e-8)


# ------------------------------------------------------------------------- initial posture
@pytest.fixture(scope="module")
def selected():
    return select_initial_posture(
        PARAMS, ENV, DIRECTION, TAU_MAX, LIMITS, body_height=BODY_HEIGHT, seed=3
    )


def test_selected_posture_satisfies_every_constraint(selected) -> None:
    q = selected.q
    assert independent_feasibility(q) == []
    nf, nr = selected.normal_forces
    _, forces = holding_torques(MODEL, q)
    assert min(forces["F"][1], forces["R"][1]) > 0
    assert forces["F"][1] == pytest.approx(nf, abs=1e-8)
    # minimal coordinates map back to the same posture
    qm = selected.q_minimal
    pts = numpy_points(q)
    assert np.allclose(qm[:2], pts["R4"], atol=1e-10)
    assert qm[2] == pytest.approx(q[8:12].sum(), abs=1e-12)
    assert 0.0 <= qm[2] < 2 * math.pi  # body angle normalised (level, facing the wall: pi)
    assert np.allclose(qm[3:], q[[3, 4, 5, 9, 10, 11]], atol=1e-12)
    # the reported measure is the measure at the returned posture
    again = manipulability(MODEL, q, DIRECTION, TAU_MAX)
    assert again.value == pytest.approx(selected.measure.value, rel=1e-10)
    assert selected.n_converged >= 1


def wrap(a: float) -> float:
    return math.remainder(a, 2 * math.pi)


def random_crouched_posture(rng: np.random.Generator) -> np.ndarray | None:
    """A random double-stance posture built geometrically (two-link IK), or None."""
    th_b = math.pi + rng.uniform(-0.3, 0.3)
    hip = np.array([rng.uniform(-0.25, 0.15), rng.uniform(*BODY_HEIGHT)])
    e = np.array([math.cos(th_b), math.sin(th_b)])
    shoulder = hip + (PARAMS.rear.l[3] + PARAMS.fore.l[3]) * e
    toes = {"R": np.array([0.0, 0.0]),
            "F": np.array([shoulder[0] + rng.uniform(-0.15, 0.15), 0.0])}
    tops = {"R": hip, "F": shoulder}
    phi4 = {"R": th_b, "F": th_b - math.pi}
    q = np.zeros(12)
    for name, o, c in (("F", 0, PARAMS.fore), ("R", 6, PARAMS.rear)):
        phi1 = rng.uniform(0.0, math.pi)
        p1 = toes[name] + c.l[0] * np.array([math.cos(phi1), math.sin(phi1)])
        v = tops[name] - p1
        d = float(np.hypot(*v))
        cg = (d**2 - c.l[1] ** 2 - c.l[2] ** 2) / (2 * c.l[1] * c.l[2])
        if abs(cg) > 1:
            return None
        t3 = rng.choice([-1.0, 1.0]) * math.acos(cg)
        phi2 = math.atan2(v[1], v[0]) - math.atan2(c.l[2] * math.sin(t3),
                                                   c.l[1] + c.l[2] * math.cos(t3))
        q[o : o + 2] = toes[name]
        t2, t4 = wrap(phi2 - phi1), wrap(phi4[name] - phi2 - t3)
        # th1 absorbs the 2 pi windings so that th1 + .. + th4 = phi4 exactly (body constraint)
        q[o + 2 : o + 6] = [phi4[name] - t2 - t3 - t4, t2, t3, t4]
    return q


def test_selected_posture_beats_random_feasible_postures(selected) -> None:
    rng = np.random.default_rng(2)
    acc_map = com_acceleration_map(MODEL, HIND_STANCE)
    feasible = []
    for _ in range(3000):
        q = random_crouched_posture(rng)
        if q is not None and not independent_feasibility(q):
            assert np.max(np.abs(np.array(MODEL.Cb(q)))) < 1e-12  # a valid robot posture
            feasible.append(manipulability(MODEL, q, DIRECTION, TAU_MAX, acc_map=acc_map).value)
    assert len(feasible) >= 20, "the random sampler found too few feasible postures"
    assert selected.measure.value > max(feasible)


def test_hind_leg_on_slider_manifold_option() -> None:
    res = select_initial_posture(
        PARAMS, ENV, DIRECTION, TAU_MAX, LIMITS, body_height=BODY_HEIGHT, n_starts=4,
        hind_leg_eps_zero=True,
    )
    assert independent_feasibility(res.q) == []
    assert abs(res.hind_leg_slider[3]) < 1e-9
    # the hind leg's COM is on the toe-hip line (numpy check)
    pts = numpy_points(res.q)
    c = PARAMS.rear
    phi = np.cumsum(res.q[8:12])
    p, com, mass = pts["R0"], np.zeros(2), 0.0
    for i in range(3):
        e = np.array([math.cos(phi[i]), math.sin(phi[i])])
        com += c.m[i] * (p + c.a[i] * e)
        mass += c.m[i]
        p = p + c.l[i] * e
    g, h = com / mass - pts["R0"], pts["R3"] - pts["R0"]
    assert abs(g[0] * h[1] - g[1] * h[0]) < 1e-9
