"""Lagrangian dynamics of planar rigid links from their kinematics.

Given generalised coordinates ``q`` and, for every link, its centre-of-mass position and
absolute angle as expressions of ``q``, this builds (exactly, by automatic differentiation)

* the mass matrix ``M(q) = sum_i m_i Jp_i^T Jp_i + J_i Jw_i^T Jw_i``,
* the Coriolis/centrifugal vector ``C(q, dq) dq = (dM/dt) dq - dT/dq``,
* the gravity vector ``G(q) = dV/dq`` with ``V = sum_i m_i g y_i``,

so that the unconstrained equations of motion read ``M ddq + C dq + G = Q`` (paper eq. 11).
The same routine serves every coordinate view of the robot (redundant chains, minimal
coordinates, toe-pinned coordinates), which is what makes the views comparable.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca


@dataclass(frozen=True)
class LagrangianTerms:
    """Symbolic terms of ``M ddq + Cdq + G = Q``.

    Attributes
    ----------
    M : (n, n) SX
        Mass matrix [kg, kg·m, kg·m² blocks].
    Cdq : (n,) SX
        Coriolis and centrifugal generalised forces ``C(q, dq) dq``.
    G : (n,) SX
        Gravity generalised forces.
    kinetic, potential : SX scalars
        Energies [J].
    """

    M: ca.SX
    Cdq: ca.SX
    G: ca.SX
    kinetic: ca.SX
    potential: ca.SX


def lagrangian_terms(
    q: ca.SX,
    dq: ca.SX,
    coms: Sequence[ca.SX],
    phis: Sequence[ca.SX],
    masses: Sequence[float],
    inertias: Sequence[float],
    g: float,
) -> LagrangianTerms:
    """Build the Lagrangian terms for planar links.

    Parameters
    ----------
    q, dq : (n,) SX symbols
        Generalised coordinates and velocities.
    coms : sequence of (2,) SX
        Centre of mass of each link as an expression of ``q`` [m].
    phis : sequence of SX
        Absolute angle of each link as an expression of ``q`` [rad].
    masses, inertias : sequences of float
        Link masses [kg] and inertias about the centre of mass [kg·m²].
    g : float
        Gravity [m/s²], acting along -y.
    """
    n = q.shape[0]
    M = ca.SX.zeros(n, n)
    V = 0
    for p, phi, m, J in zip(coms, phis, masses, inertias, strict=True):
        Jp = ca.jacobian(p, q)
        Jw = ca.jacobian(phi, q)
        M += m * (Jp.T @ Jp) + J * (Jw.T @ Jw)
        V += m * g * p[1]
    T = 0.5 * ca.dot(dq, M @ dq)
    Mdq = M @ dq
    Cdq = ca.jtimes(Mdq, q, dq) - ca.gradient(T, q)
    G = ca.gradient(V, q)
    return LagrangianTerms(M=M, Cdq=Cdq, G=G, kinetic=T, potential=V)


def virtual_work_residual(
    q: ca.SX,
    dq: ca.SX,
    ddq: ca.SX,
    coms: Sequence[ca.SX],
    phis: Sequence[ca.SX],
    masses: Sequence[float],
    inertias: Sequence[float],
    g: float,
) -> ca.SX:
    """``M(q) ddq + C(q, dq) dq + G(q)`` without forming ``M`` (Kane's / d'Alembert's form).

    ``sum_i Jp_i^T m_i (a_i + g e_y) + Jw_i^T J_i alpha_i``, with each link's centre-of-mass
    acceleration ``a_i = Jp_i ddq + dJp_i dq`` and angular acceleration ``alpha_i``.  It equals
    the Lagrangian form exactly (tested) and is several times cheaper to evaluate and to
    differentiate, which is what the collocation needs.
    """
    r = 0
    for p, phi, m, J in zip(coms, phis, masses, inertias, strict=True):
        Jp = ca.jacobian(p, q)
        Jw = ca.jacobian(phi, q)
        v = Jp @ dq
        w = Jw @ dq
        a = Jp @ ddq + ca.jtimes(v, q, dq)
        alpha = Jw @ ddq + ca.jtimes(w, q, dq)
        r += Jp.T @ (m * (a + ca.vertcat(0, g))) + Jw.T @ (J * alpha)
    return r
