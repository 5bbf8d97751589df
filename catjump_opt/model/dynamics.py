"""Constrained forward dynamics and the inelastic impact map (paper eq. 12-21).

Both solve the KKT system of the constraints numerically at evaluation time (an MX ``solve``
node), which is exact and cheap for 12 + 3 + 2k unknowns; nothing is inverted symbolically.

Forward dynamics in a contact mode, with ``J = [J_b; J_v]`` and ``lambda = [lambda_b; lambda_v]``::

    [ M  J^T ] [ ddq    ]   [ B tau + Q_fric - C dq - G ]
    [ J  0   ] [ lambda ] = [ -dJ dq                    ]

Impact into mode ``m+`` (perfectly inelastic, no slip; eq. 17-19)::

    [ M  J+^T ] [ dq+    ]   [ M dq- ]
    [ J+ 0    ] [ Lambda ] = [ 0     ]

so every constraint of ``m+`` (body and pinned toes) has zero velocity after the impact, the
generalised momentum changes by exactly ``-J+^T Lambda``, and kinetic energy cannot increase.
For a toe that approaches along the surface normal the normal impulse is >= 0 (the contact's
inverse inertia is positive definite).  With a large tangential approach velocity the no-slip
impulse can have a negative normal part: the toe would then slide or bounce rather than
stick; callers that need unilateral impulses must check the sign (the simulator and the
collocation do).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from catjump_opt.model.contact import ContactMode

if TYPE_CHECKING:
    from catjump_opt.model.robot import RobotModel

_LINSOL = "qr"


def _kkt(M, J):
    k = J.shape[0]
    return ca.vertcat(ca.horzcat(M, J.T), ca.horzcat(J, ca.MX.zeros(k, k)))


def build_forward_dynamics(model: RobotModel, mode: ContactMode) -> ca.Function:
    """``(q, dq, tau) -> (ddq, lam_b, lam_v)`` for ``mode``; see module docstring."""
    q = ca.MX.sym("q", 12)
    dq = ca.MX.sym("dq", 12)
    tau = ca.MX.sym("tau", 6)
    Jv = ca.DM(model.contact_jacobian(mode))
    J = ca.vertcat(model.Jb(q), Jv)
    M = model.M(q)
    fric = -ca.DM(model.friction_vector(mode)) * dq
    rhs_dyn = ca.DM(model.B) @ tau + fric - model.Cdq(q, dq) - model.G(q)
    rhs_con = ca.vertcat(-model.dJb_dq(q, dq), ca.DM.zeros(Jv.shape[0], 1))
    sol = ca.solve(_kkt(M, J), ca.vertcat(rhs_dyn, rhs_con), _LINSOL)
    ddq = sol[:12]
    lam_b = sol[12:15]
    lam_v = sol[15:]
    return ca.Function(
        f"forward_dynamics_{mode.ident}",
        [q, dq, tau],
        [ddq, lam_b, lam_v],
        ["q", "dq", "tau"],
        ["ddq", "lam_b", "lam_v"],
    )


def build_impact_map(model: RobotModel, mode_after: ContactMode) -> ca.Function:
    """``(q, dq_minus) -> (dq_plus, Lambda_b, Lambda_v)``; see module docstring."""
    q = ca.MX.sym("q", 12)
    dqm = ca.MX.sym("dq_minus", 12)
    Jv = ca.DM(model.contact_jacobian(mode_after))
    J = ca.vertcat(model.Jb(q), Jv)
    M = model.M(q)
    rhs = ca.vertcat(M @ dqm, ca.DM.zeros(J.shape[0], 1))
    sol = ca.solve(_kkt(M, J), rhs, _LINSOL)
    return ca.Function(
        f"impact_{mode_after.ident}",
        [q, dqm],
        [sol[:12], sol[12:15], sol[15:]],
        ["q", "dq_minus"],
        ["dq_plus", "Lambda_b", "Lambda_v"],
    )


def contact_forces(mode: ContactMode, lam_v) -> dict[str, np.ndarray]:
    """World-frame force on each toe [N] (``-lam_v``), zero for a free toe.

    Parameters
    ----------
    mode : ContactMode
    lam_v : (2k,) array
        Contact multipliers as returned by the forward dynamics (fore first).
    """
    lam_v = np.asarray(lam_v, dtype=float).ravel()
    out = {"F": np.zeros(2), "R": np.zeros(2)}
    for i, (chain, _) in enumerate(mode.contacts):
        out[chain] = -lam_v[2 * i : 2 * i + 2]
    return out
