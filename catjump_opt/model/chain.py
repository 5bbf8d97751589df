"""Kinematics of one 4-link chain of the robot (paper Fig. 3, eq. 2-5).

A chain's coordinates are ``q_c = [x, y, th1, th2, th3, th4]``: the toe position [m], the
absolute angle of link 1 from the +x axis (counter-clockwise) and the relative joint angles
of joints 2-4 [rad].  Link ``i`` runs from joint ``i-1`` (joint 0 is the toe) to joint ``i``;
joint 4 is the body junction at the middle of the body.  The absolute angle of link ``i`` is
``phi_i = th1 + ... + thi``.

All functions accept CasADi symbols (SX/MX) or plain numbers and use CasADi operators.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from catjump_opt.params import ChainParams

#: Names of the six coordinates of a chain, without the chain prefix.
CHAIN_COORDS = ("x", "y", "th1", "th2", "th3", "th4")


@dataclass(frozen=True)
class ChainKinematics:
    """Positions and angles of one chain, as CasADi expressions.

    Attributes
    ----------
    joints : tuple of 5 (2,) expressions
        Toe (joint 0), ankle/wrist-like joints 1-2, hip or shoulder (joint 3) and the body
        junction (joint 4) [m].
    coms : tuple of 4 (2,) expressions
        Centre of mass of links 1..4 [m].
    phis : tuple of 4 expressions
        Absolute link angles [rad].
    mids : tuple of 4 (2,) expressions
        Geometric midpoints of links 1..4 [m] (used for obstacle avoidance).
    """

    joints: tuple
    coms: tuple
    phis: tuple
    mids: tuple


def chain_kinematics(q: ca.SX | ca.MX, c: ChainParams) -> ChainKinematics:
    """Forward kinematics of one chain.

    Parameters
    ----------
    q : (6,) CasADi expression
        ``[x, y, th1, th2, th3, th4]`` [m, m, rad, rad, rad, rad].
    c : ChainParams
        Link lengths and centre-of-mass offsets of the chain.
    """
    x, y = q[0], q[1]
    phis = []
    phi = 0
    for i in range(4):
        phi = phi + q[2 + i]
        phis.append(phi)
    joints = [ca.vertcat(x, y)]
    coms, mids = [], []
    for i in range(4):
        e = ca.vertcat(ca.cos(phis[i]), ca.sin(phis[i]))
        base = joints[-1]
        coms.append(base + c.a[i] * e)
        mids.append(base + 0.5 * c.l[i] * e)
        joints.append(base + c.l[i] * e)
    return ChainKinematics(tuple(joints), tuple(coms), tuple(phis), tuple(mids))
