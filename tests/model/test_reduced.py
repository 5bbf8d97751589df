"""Reduced 3-link models: the CasADi derivation against independent references.

References used: the paper's printed closed forms (where they are right), corrected closed
forms written out here, and a numpy computation of the angular momentum from positions with
finite-difference velocities.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from catjump_opt.errors import ConfigError
from catjump_opt.model.reduced import (
    AirConstants,
    AirModel,
    LegPosture,
    RigidLink,
    StanceModel,
    ThreeLinks,
    body_link,
    locked_leg,
)
from catjump_opt.params import ChainParams, RobotParams

RNG = np.random.default_rng(1)
M_H, M_B, M_F = 0.5, 0.64, 0.45
LEN_H, LEN_B, LEN_F = 0.24, 0.3, 0.2  # full lengths
RODS = ThreeLinks(RigidLink.rod(M_H, LEN_H), RigidLink.rod(M_B, LEN_B), RigidLink.rod(M_F, LEN_F))


def _momentum_fd(links: ThreeLinks, pos_fn, q: np.ndarray, qd: np.ndarray, about_com: bool):
    """L = Σ J w + m (r - r_ref) x (v - v_ref) from positions, central differences."""
    eps = 1e-6
    r0, phi0 = pos_fn(q)
    rp, php = pos_fn(q + eps * qd)
    rm, phm = pos_fn(q - eps * qd)
    v = (rp - rm) / (2 * eps)
    w = (php - phm) / (2 * eps)
    m = np.array([links.hind.mass, links.body.mass, links.fore.mass])
    J = np.array([links.hind.inertia, links.body.inertia, links.fore.inertia])
    ref, vref = np.zeros(2), np.zeros(2)
    if about_com:
        ref = (m[:, None] * r0).sum(0) / m.sum()
        vref = (m[:, None] * v).sum(0) / m.sum()
    d, dv = r0 - ref, v - vref
    return float(np.sum(J * w) + np.sum(m * (d[:, 0] * dv[:, 1] - d[:, 1] * dv[:, 0])))


def _rot(a):
    return np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])


def _stance_positions(links: ThreeLinks):
    def pos(x):
        ph = np.array([x[0], x[0] + x[1], x[0] + x[1] + x[2]])
        hip = links.hind.length * np.array([math.cos(ph[0]), math.sin(ph[0])])
        sh = hip + links.body.length * np.array([math.cos(ph[1]), math.sin(ph[1])])
        r = np.array([_rot(ph[0]) @ links.hind.com, hip + _rot(ph[1]) @ links.body.com,
                      sh + _rot(ph[2]) @ links.fore.com])
        return r, ph
    return pos


def _air_positions(links: ThreeLinks):
    def pos(q):  # q = [base x, base y, psi_F2, psi_H2, theta_b]; base = hind toe
        th = q[4]
        ph = np.array([th - q[3], th, th + q[2]])
        toe = q[:2]
        hip = toe + links.hind.length * np.array([math.cos(ph[0]), math.sin(ph[0])])
        sh = hip + links.body.length * np.array([math.cos(ph[1]), math.sin(ph[1])])
        r = np.array([toe + _rot(ph[0]) @ links.hind.com, hip + _rot(ph[1]) @ links.body.com,
                      sh + _rot(ph[2]) @ links.fore.com])
        return r, ph
    return pos


@pytest.mark.parametrize("links", [RODS, ThreeLinks.from_robot()])
def test_stance_momentum_matches_finite_differences(links):
    model = StanceModel.from_links(links)
    for _ in range(5):
        x, xd = RNG.uniform(-3, 3, 3), RNG.normal(size=3)
        L_ref = _momentum_fd(links, _stance_positions(links), x, xd, about_com=False)
        assert model.momentum_row(x) @ xd == pytest.approx(L_ref, rel=1e-7, abs=1e-12)


def test_stance_printed_alpha_beta_with_half_lengths():
    """Eq. 28 closed forms hold when l_h, l_b, l_f are HALF lengths (COM at mid-link)."""
    lh, lb, lf = LEN_H / 2, LEN_B / 2, LEN_F / 2
    Jh, Jb, Jf = (RODS.hind.inertia, RODS.body.inertia, RODS.fore.inertia)
    a1 = Jh + (4 * (M_B + M_F) + M_H) * lh**2
    a2 = Jb + (M_B + 4 * M_F) * lb**2
    a3 = Jf + M_F * lf**2
    b1, b2, b3 = 2 * (M_B + 2 * M_F) * lh * lb, 2 * M_F * lf * lb, 2 * M_F * lf * lh
    model = StanceModel.from_links(RODS)
    for _ in range(5):
        x = RNG.uniform(-3, 3, 3)
        C1, C2, C3 = math.cos(x[1]), math.cos(x[2]), math.cos(x[1] + x[2])
        Hp = a1 + a2 + a3 + 2 * b1 * C1 + 2 * b2 * C2 + 2 * b3 * C3
        Ha1 = a2 + a3 + b1 * C1 + 2 * b2 * C2 + b3 * C3
        Ha2 = a3 + b2 * C2 + b3 * C3
        np.testing.assert_allclose(model.momentum_row(x), [Hp, Ha1, Ha2], rtol=1e-12)


def test_stance_printed_gravity_with_full_lengths_and_sign():
    """Printed G (with its 1/2) holds for FULL lengths; dL/dt = -G (eq. 28), not +G (eq. 30)."""
    model = StanceModel.from_links(RODS)
    g = model.g
    for _ in range(5):
        x = RNG.uniform(-3, 3, 3)
        G = 0.5 * g * ((M_H + 2 * M_B + 2 * M_F) * LEN_H * math.cos(x[0])
                       + (M_B + 2 * M_F) * LEN_B * math.cos(x[0] + x[1])
                       + M_F * LEN_F * math.cos(x.sum()))
        assert model.gravity_moment(x) == pytest.approx(G, rel=1e-12)
        # gravity moment about the toe: r x (-m g e_y) summed = -g Σ m x_i = -G
        r, _ = _stance_positions(RODS)(x)
        m = np.array([M_H, M_B, M_F])
        torque = float(np.sum(-m * g * r[:, 0]))
        assert model.rhs(x, 0.0, np.zeros(2))[1] == pytest.approx(torque, rel=1e-12)


def test_stance_rhs_reproduces_momentum():
    model = StanceModel.from_robot()
    x, L, u = np.array([1.4, 1.0, 1.7]), 0.3, np.array([0.7, -1.2])
    xd, _ = model.rhs(x, L, u)
    assert model.momentum_row(x) @ xd == pytest.approx(L, rel=1e-12)
    np.testing.assert_allclose(xd[1:], u)


def test_air_momentum_matches_finite_differences_and_ignores_base_velocity():
    links = ThreeLinks.from_robot(posture=LegPosture(0.9, -0.3, 0.4, -1.1))
    model = AirModel.from_links(links)
    pos = _air_positions(links)
    for _ in range(5):
        q = np.concatenate([RNG.normal(size=2), RNG.uniform(-2, 2, 3)])
        qd = RNG.normal(size=5)
        L_ref = _momentum_fd(links, pos, q, qd, about_com=True)
        H = model.momentum_row(q[2:4])
        assert H @ qd[2:] == pytest.approx(L_ref, rel=1e-6, abs=1e-10)


def _air_closed_form(l_f, l_b, l_h, m_f, m_b, m_h, J_f, J_b, J_h):
    """Corrected eq. 36-38 constants, re-derived by hand (reduced-mass pair sums)."""
    M = m_f + m_b + m_h
    return dict(
        h_F=J_f + l_f**2 * m_f * (m_b + m_h) / (4 * M),
        h_H=-(J_h + l_h**2 * m_h * (m_b + m_f) / (4 * M)),
        h_B=(J_f + J_b + J_h + l_b**2 * (m_b * m_f + m_h * m_b + 4 * m_f * m_h) / (4 * M)
             + (l_f**2 * m_f * (m_b + m_h) + l_h**2 * m_h * (m_b + m_f)) / (4 * M)),
        h_1=l_b * l_f * m_f * (m_b + 2 * m_h) / (4 * M),
        h_2=l_b * l_h * m_h * (m_b + 2 * m_f) / (4 * M),
        h_3=l_f * l_h * m_f * m_h / (4 * M),
    )


def test_air_constants_against_closed_forms_and_printed_typos():
    h = AirConstants.from_links(RODS)
    ref = _air_closed_form(LEN_F, LEN_B, LEN_H, M_F, M_B, M_H, RODS.fore.inertia,
                           RODS.body.inertia, RODS.hind.inertia)
    for k, v in ref.items():
        assert getattr(h, k) == pytest.approx(v, rel=1e-10), k
    # printed h_H = J_h - (...) and printed h_B with (m_b m_f + m_h m_b + m_f m_h) are wrong
    M = M_F + M_B + M_H
    printed_hH = RODS.hind.inertia - LEN_H**2 * M_H * (M_B + M_F) / (4 * M)
    printed_hB = ref["h_B"] - LEN_B**2 * 3 * M_F * M_H / (4 * M)
    assert abs(printed_hH - h.h_H) > 1e-3
    assert abs(printed_hB - h.h_B) > 1e-4
    # and the model built from constants equals the derived model
    derived, from_h = AirModel.from_links(RODS), AirModel.from_constants(h)
    for _ in range(5):
        psi = RNG.uniform(-3, 3, 2)
        np.testing.assert_allclose(derived.momentum_row(psi), from_h.momentum_row(psi),
                                   rtol=1e-10, atol=1e-14)


def test_air_rhs_conserves_momentum_and_gradient():
    model = AirModel.table1()
    x, u, L = np.array([-0.2, 0.3, -1.0]), np.array([0.5, -2.0]), -0.4
    xd = model.rhs(x, L, u)
    assert model.momentum_row(x) @ xd == pytest.approx(L, rel=1e-12)
    np.testing.assert_allclose(xd, model.f(x, L) + model.g(x) @ u, rtol=1e-12)
    eps = 1e-6
    fd = [(1 / model.momentum_row(x[:2] + eps * e)[2] - 1 / model.momentum_row(x[:2] - eps * e)[2])
          / (2 * eps) for e in np.eye(2)]
    np.testing.assert_allclose(model.dinvHB_dpsi(x[:2]), fd, rtol=1e-6)


def test_table1_magnitudes_match_table2_robot():
    """Table 1 read in kg·m² is of the size the Table 2 robot gives (not 1000x off)."""
    derived = AirConstants.from_links(ThreeLinks.from_robot(posture=LegPosture(0, 0, 0, 0)))
    ratio = derived.h_B / AirConstants.table1().h_B
    assert 0.5 < ratio < 2.0


def test_locked_leg_straight_and_folded():
    ch = ChainParams()
    leg = locked_leg(ch, 0.0, 0.0)
    m = sum(ch.m[:3])
    c = (ch.m[0] * ch.a[0] + ch.m[1] * (ch.l[0] + ch.a[1])
         + ch.m[2] * (ch.l[0] + ch.l[1] + ch.a[2])) / m
    J = sum(ch.J[i] + ch.m[i] * (p - c) ** 2 for i, p in
            enumerate((ch.a[0], ch.l[0] + ch.a[1], ch.l[0] + ch.l[1] + ch.a[2])))
    assert leg.length == pytest.approx(sum(ch.l[:3]))
    assert leg.mass == pytest.approx(m)
    np.testing.assert_allclose(leg.com, (c, 0.0), atol=1e-15)
    assert leg.inertia == pytest.approx(J)
    bent = locked_leg(ch, 0.6, -0.6)
    # law of cosines for the toe-to-hip distance
    p = np.array([ch.l[0] + ch.l[1] * math.cos(0.6) + ch.l[2], ch.l[1] * math.sin(0.6)])
    assert bent.length == pytest.approx(np.linalg.norm(p))
    assert bent.reversed().reversed() == bent


def test_body_link_and_bad_links():
    b = body_link(RobotParams())
    assert b.length == pytest.approx(0.3) and b.mass == pytest.approx(0.64)
    assert b.com[0] == pytest.approx(0.15)
    assert b.inertia == pytest.approx(0.64 * 0.3**2 / 12)  # two equal rods = one rod
    with pytest.raises(ConfigError, match="link.mass"):
        RigidLink(0.0, 1.0, (0.5, 0.0), 1.0)
    with pytest.raises(ConfigError, match="com"):
        AirConstants.from_links(ThreeLinks.from_robot())
