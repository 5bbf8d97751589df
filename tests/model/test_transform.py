"""Tests of the model transformation (paper section 3.1, eq. 22-26).

References independent of catjump_opt.model.transform: a numpy forward kinematics written
here (joint positions and link centres of mass in world coordinates), scipy root finding for
eps = 0, central finite differences, and a hand-derived closed-form Jacobian.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from scipy.optimize import brentq

from catjump_opt.errors import ConfigError, SingularityError
from catjump_opt.model.transform import (
    SINGULARITY_THRESHOLD,
    build_leg_transform,
    leg_xi,
    slider_coordinates,
)
from catjump_opt.params import ChainParams

TABLE2 = ChainParams()
# an asymmetric chain, so that index mix-ups (a1 vs a2, l1 vs l3, ...) cannot cancel out
ODD = ChainParams(
    m=(0.11, 0.23, 0.17, 0.4), l=(0.07, 0.13, 0.10, 0.15), a=(0.02, 0.08, 0.055, 0.07)
)
CHAINS = [TABLE2, ODD]


# ---------------------------------------------------------------- independent references
def world_points(q4: np.ndarray, c: ChainParams, toe=(0.0, 0.0)):
    """Joint positions (toe, ankle, knee, hip) and the centre of mass of links 1-3 (numpy)."""
    phi = np.cumsum(q4)
    pts = [np.array(toe, dtype=float)]
    coms = []
    for i in range(3):
        e = np.array([math.cos(phi[i]), math.sin(phi[i])])
        coms.append(pts[-1] + c.a[i] * e)
        pts.append(pts[-1] + c.l[i] * e)
    m = np.array(c.m[:3])
    com = (m[:, None] * np.array(coms)).sum(axis=0) / m.sum()
    return pts, com


def eps_reference(th2: float, th3: float, c: ChainParams) -> float:
    """eps = (leg COM - toe) x (hip - toe), computed from world positions (th1 = 0)."""
    pts, com = world_points(np.array([0.0, th2, th3, 0.0]), c)
    g, p = com - pts[0], pts[3] - pts[0]
    return float(g[0] * p[1] - g[1] * p[0])


def eps_reference_grid(th2: float, th3: np.ndarray, c: ChainParams) -> np.ndarray:
    """Vectorised eps over many th3 (same construction: COM of the link centres x toe->hip)."""
    phis = [np.full_like(th3, th2 * 0.0), np.full_like(th3, th2), th2 + th3]
    base = np.zeros((2,) + th3.shape)
    com = np.zeros_like(base)
    for i, ph in enumerate(phis):
        e = np.array([np.cos(ph), np.sin(ph)])
        com += c.m[i] * (base + c.a[i] * e)
        base = base + c.l[i] * e
    com /= sum(c.m[:3])
    return com[0] * base[1] - com[1] * base[0]


def eps_zero_posture(th2: float, c: ChainParams) -> float:
    """th3 in (-pi, 0) with eps(th2, th3) = 0, by bracketing root finding (branch +1)."""
    grid = np.linspace(-math.pi + 1e-9, -1e-9, 2001)
    vals = eps_reference_grid(th2, grid, c)
    idx = np.nonzero(np.sign(vals[:-1]) != np.sign(vals[1:]))[0]
    assert idx.size >= 1
    i = idx[-1]  # the root with the least folded knee
    return brentq(lambda t: eps_reference(th2, t, c), grid[i], grid[i + 1], xtol=1e-15)


def jacobian_closed_form(q4: np.ndarray, c: ChainParams) -> np.ndarray:
    """J_xs derived by hand (the corrected eq. 25)."""
    _, t2, t3, _ = q4
    l1, l2, l3 = c.l[:3]
    m1, m2, m3 = c.m[:3]
    a1, a2, a3 = c.a[:3]
    s2, s3, s23 = math.sin(t2), math.sin(t3), math.sin(t2 + t3)
    c2, c3, c23 = math.cos(t2), math.cos(t3), math.cos(t2 + t3)
    M = m1 + m2 + m3
    xi1 = (m1 * a1 * l2 + m2 * l1 * (l2 - a2)) / M
    xi2 = (m2 * a2 * l3 + m3 * l2 * (l3 - a3)) / M
    xi3 = (m1 * a1 * l3 + m2 * l1 * l3 + m3 * l1 * (l3 - a3)) / M
    a = l1**2 + l2**2 + l3**2 + 2 * l1 * l2 * c2 + 2 * l2 * l3 * c3 + 2 * l1 * l3 * c23
    J2 = l2**2 + l3**2 + l1 * l2 * c2 + 2 * l2 * l3 * c3 + l1 * l3 * c23
    J3 = l3**2 + l2 * l3 * c3 + l1 * l3 * c23
    L = math.sqrt(a)
    return np.array(
        [
            [1, J2 / a, J3 / a, 0],
            [0, -l1 * (l2 * s2 + l3 * s23) / L, -l3 * (l2 * s3 + l1 * s23) / L, 0],
            [0, -1 + J2 / a, -1 + J3 / a, -1],
            [0, xi1 * c2 + xi3 * c23, xi2 * c3 + xi3 * c23, 0],
        ]
    )


def random_branch_postures(c: ChainParams, n: int, seed: int) -> list[np.ndarray]:
    """Postures with eps = 0 on branch +1, away from the singular ends."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        th2 = rng.uniform(0.15, math.pi - 0.15)
        th3 = eps_zero_posture(th2, c)
        out.append(np.array([rng.uniform(-3, 3), th2, th3, rng.uniform(-3, 3)]))
    return out


def random_postures(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(-3.0, 3.0, size=(n, 4))


# ---------------------------------------------------------------- forward map
@pytest.mark.parametrize("c", CHAINS)
def test_forward_map_matches_world_geometry(c: ChainParams) -> None:
    tr = build_leg_transform(c)
    for q in random_postures(50, 1):
        pts, com = world_points(q, c, toe=(0.3, -0.2))
        p = pts[3] - pts[0]
        g = com - pts[0]
        psi1, length, psi2, eps = tr.forward(q)
        assert length == pytest.approx(np.hypot(*p), abs=1e-14)
        # psi1 is the direction of the toe -> hip vector (modulo 2 pi)
        assert np.allclose([math.cos(psi1), math.sin(psi1)], p / np.hypot(*p), atol=1e-13)
        # psi2 = angle of the hip -> toe direction measured from the body direction (link 4)
        body = math.fsum(q)
        ref = math.atan2(-p[1], -p[0]) - body
        assert math.remainder(psi2 - ref, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
        # eps is a cross product: the same in the world frame as in the leg frame
        assert eps == pytest.approx(g[0] * p[1] - g[1] * p[0], abs=1e-15)


@pytest.mark.parametrize("c", CHAINS)
def test_eps_closed_form_and_xi(c: ChainParams) -> None:
    xi1, xi2, xi3 = leg_xi(c)
    for q in random_postures(30, 2):
        t2, t3 = q[1], q[2]
        closed = xi1 * math.sin(t2) + xi2 * math.sin(t3) + xi3 * math.sin(t2 + t3)
        assert closed == pytest.approx(eps_reference(t2, t3, c), abs=1e-15)


@pytest.mark.parametrize("c", CHAINS)
def test_eps_zero_puts_leg_com_on_the_toe_hip_segment(c: ChainParams) -> None:
    tr = build_leg_transform(c)
    for q in random_branch_postures(c, 10, 3):
        x_s = np.array([1.1, tr.forward(q)[1], 0.4, 0.0])
        qi = tr.inverse(x_s)
        pts, com = world_points(qi, c, toe=(-0.1, 0.05))
        p = pts[3] - pts[0]
        g = com - pts[0]
        dist = abs(g[0] * p[1] - g[1] * p[0]) / np.hypot(*p)
        assert dist < 1e-12
        t = g @ p / (p @ p)
        assert 0.0 < t < 1.0  # between the toe and the hip, not on the extension


# ---------------------------------------------------------------- Jacobian
def central_fd_jacobian(f, q: np.ndarray, h: float = 1e-6) -> np.ndarray:
    cols = []
    for k in range(4):
        e = np.zeros(4)
        e[k] = h
        cols.append((f(q + e) - f(q - e)) / (2 * h))
    return np.array(cols).T


@pytest.mark.parametrize("c", CHAINS)
def test_jacobian_against_finite_differences_and_hand_derivation(c: ChainParams) -> None:
    tr = build_leg_transform(c)
    for q in random_postures(40, 4):
        jac = tr.jacobian(q)
        assert np.allclose(jac, central_fd_jacobian(tr.forward, q), atol=1e-8, rtol=1e-7)
        assert np.allclose(jac, jacobian_closed_form(q, c), atol=1e-13)


def test_jacobian_of_casadi_expression_in_mx_matches_sx() -> None:
    q = ca.MX.sym("q", 4)
    f = ca.Function("f", [q], [ca.jacobian(slider_coordinates(q, ODD), q)])
    tr = build_leg_transform(ODD)
    for qv in random_postures(5, 5):
        assert np.allclose(np.array(f(qv)), tr.jacobian(qv), atol=1e-14)


@pytest.mark.parametrize("c", CHAINS)
def test_printed_eq25_entries(c: ChainParams) -> None:
    """The printed closed forms: the correct ones agree, the misprinted ones provably differ."""
    tr = build_leg_transform(c)
    l1, l2, l3 = c.l[:3]
    m1, m2, m3, m4 = c.m
    a1, a2, a3 = c.a[:3]
    M = m1 + m2 + m3
    xi1, xi2, xi3 = leg_xi(c)
    # printed xi2 with the unsubscripted 'a' read as a2 is right
    assert (m2 * a2 * l3 + m3 * l2 * (l3 - a3)) / M == pytest.approx(xi2, rel=1e-14)
    # printed xi1 and xi3 are not (whatever 'a' means)
    for a_guess in (a1, a2, a3):
        assert abs((m2 * a_guess * l3 + m3 * l2 * (l2 - a1)) / M - xi1) > 1e-4
        assert abs((m4 * a_guess * l3 + m3 * l3 + l1 * l3 * (m2 + m3)) / M - xi3) > 1e-4
    for q in random_branch_postures(c, 5, 6):
        t2, t3 = q[1], q[2]
        s2, s3, s23 = math.sin(t2), math.sin(t3), math.sin(t2 + t3)
        c2, c3, c23 = math.cos(t2), math.cos(t3), math.cos(t2 + t3)
        a = l1**2 + l2**2 + l3**2 + 2 * l1 * l2 * c2 + 2 * l2 * l3 * c3 + 2 * l1 * l3 * c23
        J2 = l2**2 + l3**2 + l1 * l2 * c2 + 2 * l2 * l3 * c3 + l1 * l3 * c23
        J3 = l3**2 + l2 * l3 * c3 + l1 * l3 * c23
        length = math.sqrt(a)
        jac = tr.jacobian(q)
        # correct as printed
        assert tr.forward(q)[1] ** 2 == pytest.approx(a, rel=1e-13)
        assert jac[1, 1] == pytest.approx(-l1 * (l2 * s2 + l3 * s23) / length, abs=1e-13)
        assert jac[2, 1] == pytest.approx(-1 + J2 / a, abs=1e-13)
        assert jac[2, 2] == pytest.approx(-1 + J3 / a, abs=1e-13)
        assert jac[2, 3] == -1.0
        assert jac[3, 1] == pytest.approx(xi1 * c2 + xi3 * c23, abs=1e-15)
        assert jac[3, 2] == pytest.approx(xi2 * c3 + xi3 * c23, abs=1e-15)
        assert np.allclose(jac[:, 0], [1, 0, 0, 0]) and np.allclose(jac[[0, 1, 3], 3], 0)
        # misprinted: row 1 lacks the division by a; entry (2,3) has l3 s23 for l1 s23
        assert jac[0, 1] == pytest.approx(J2 / a, abs=1e-13)
        assert abs(jac[0, 1] - J2) > 1e-3 and abs(jac[0, 2] - J3) > 1e-3
        printed_23 = -l3 * (l2 * s3 + l3 * s23) / length
        assert jac[1, 2] - printed_23 == pytest.approx(-l3 * (l1 - l3) * s23 / length, abs=1e-14)
        if c.l[0] != c.l[2] and abs(s23) > 0.1:  # Table 2 has l1 = l3: misprint is hidden
            assert abs(jac[1, 2] - printed_23) > 1e-5
        # misprinted p_y = l1 + l2 s2 + l3 s23 (the true one has no l1 term)
        pts, _ = world_points(np.array([0.0, t2, t3, 0.0]), c)
        assert pts[3][1] == pytest.approx(l2 * s2 + l3 * s23, abs=1e-15)
        assert abs(pts[3][1] - (l1 + l2 * s2 + l3 * s23)) == pytest.approx(l1)


# ---------------------------------------------------------------- inverse map
@pytest.mark.parametrize("c", CHAINS)
def test_round_trip_on_eps_zero_postures(c: ChainParams) -> None:
    tr = build_leg_transform(c)
    for q in random_branch_postures(c, 40, 7):
        x_s = tr.forward(q)
        assert abs(x_s[3]) < 1e-15
        qi = tr.inverse(x_s)
        assert np.allclose(qi, q, atol=1e-10, rtol=0)
        assert np.allclose(tr.forward(qi), x_s, atol=1e-12, rtol=0)


def test_round_trip_mirror_branch() -> None:
    tr = build_leg_transform(ODD)
    for q in random_branch_postures(ODD, 10, 8):
        qm = np.array([q[0], -q[1], -q[2], q[3]])
        qi = tr.inverse(tr.forward(qm), branch=-1)
        assert np.allclose(qi, qm, atol=1e-10, rtol=0)
        assert qi[1] < 0 < qi[2]


def test_inverse_with_nonzero_eps_on_branch() -> None:
    tr = build_leg_transform(TABLE2)
    rng = np.random.default_rng(9)
    for _ in range(20):
        q = np.array([rng.uniform(-2, 2), rng.uniform(0.6, 2.4), 0.0, rng.uniform(-2, 2)])
        q[2] = eps_zero_posture(q[1], TABLE2) + rng.uniform(-0.1, 0.1)
        qi = tr.inverse(tr.forward(q))
        assert np.allclose(qi, q, atol=1e-10, rtol=0)


def test_inverse_branch_is_paper_branch_and_knee_not_inverted() -> None:
    tr = build_leg_transform(TABLE2)
    for length in np.linspace(0.065, 0.295, 12):
        q = tr.inverse([0.5, length, 1.2, 0.0])
        assert 0 < q[1] < math.pi and -math.pi < q[2] < 0
        assert tr.forward(q)[1] == pytest.approx(length, abs=1e-13)


# ---------------------------------------------------------------- singularities
def test_singular_postures_have_zero_margin() -> None:
    tr = build_leg_transform(TABLE2)
    assert tr.margin([0.3, 0.0, 0.0, 1.0]) < 1e-12  # stretched leg
    assert tr.margin([0.3, math.pi, -math.pi, 1.0]) < 1e-12  # fully folded leg
    assert tr.margin([0.3, 1.2, -1.1, 1.0]) > 10 * SINGULARITY_THRESHOLD


def test_inverse_raises_near_singularities() -> None:
    tr = build_leg_transform(TABLE2)
    L = sum(TABLE2.l[:3])
    l_fold = TABLE2.l[0] - TABLE2.l[1] + TABLE2.l[2]
    for length in (L, L + 1e-3, L - 1e-7, l_fold, l_fold + 1e-7, l_fold - 1e-3, 0.01):
        with pytest.raises(SingularityError):
            tr.inverse([0.0, length, 0.0, 0.0])
    with pytest.raises(SingularityError, match="margin"):
        tr.joint_velocity([0.0, 1e-5, -1e-5, 0.0], np.ones(4))
    with pytest.raises(SingularityError):
        tr.joint_acceleration([0.0, 0.0, 0.0, 0.0], np.zeros(4), np.ones(4))
    # the refusal zone is exactly where the margin is below the threshold
    strict = build_leg_transform(TABLE2, threshold=0.05)
    with pytest.raises(SingularityError, match="threshold"):
        strict.inverse([0.0, 0.12, 0.0, 0.0])
    q = build_leg_transform(TABLE2).inverse([0.0, 0.12, 0.0, 0.0])
    assert tr.margin(q) < 0.05


def test_bad_input_is_refused_with_named_value() -> None:
    tr = build_leg_transform(TABLE2)
    with pytest.raises(ConfigError, match=r"x_s\[1\]"):
        tr.inverse([0.0, float("nan"), 0.0, 0.0])
    with pytest.raises(ConfigError, match="x_s"):
        tr.inverse([0.0, 0.2, 0.0])
    with pytest.raises(ConfigError, match="branch"):
        tr.inverse([0.0, 0.2, 0.0, 0.0], branch=2)
    with pytest.raises(ConfigError, match="threshold"):
        build_leg_transform(TABLE2, threshold=-1.0)


# ---------------------------------------------------------------- velocity and acceleration
@pytest.mark.parametrize("c", CHAINS)
def test_velocity_maps_are_inverse_and_match_finite_differences(c: ChainParams) -> None:
    tr = build_leg_transform(c)
    rng = np.random.default_rng(10)
    for q in random_branch_postures(c, 10, 11):
        dq = rng.normal(size=4)
        dxs = tr.slider_velocity(q, dq)
        h = 1e-6
        fd = (tr.forward(q + h * dq) - tr.forward(q - h * dq)) / (2 * h)
        assert np.allclose(dxs, fd, atol=1e-8)
        assert np.allclose(tr.joint_velocity(q, dxs), dq, atol=1e-10)


@pytest.mark.parametrize("c", CHAINS)
def test_acceleration_eq26_against_finite_differences(c: ChainParams) -> None:
    tr = build_leg_transform(c)
    rng = np.random.default_rng(12)
    for q in random_branch_postures(c, 10, 13):
        dq, ddq = rng.normal(size=4), rng.normal(size=4)

        def path(t, q=q, dq=dq, ddq=ddq):
            return tr.forward(q + dq * t + 0.5 * ddq * t**2)

        h = 1e-4
        fd = (path(h) - 2 * path(0.0) + path(-h)) / h**2
        ddxs = tr.slider_acceleration(q, dq, ddq)
        assert np.allclose(ddxs, fd, atol=1e-6)
        assert np.allclose(tr.joint_acceleration(q, dq, ddxs), ddq, atol=1e-9)
