"""Helpers shared by the simulator tests (imported as ``sim_helpers``)."""

from __future__ import annotations

import casadi as ca
import numpy as np


def oscillator(c: float, w: float = 10.0):
    """``y'' = -w^2 y - c y' + u`` as ``x = [y, v]``, and its Rosenbrock-W stiff solve.

    Returns ``(dyn, stiff)``: ``dyn(x, u) -> x'`` and ``stiff(x0, hg, r, s) -> (I - hg T)^-1
    (r + T s)`` with the damping block ``T = [[0, 0], [0, -c]]``.
    """
    x = ca.SX.sym("x", 2)
    u = ca.SX.sym("u", 1)
    dyn = ca.Function("osc", [x, u], [ca.vertcat(x[1], -w**2 * x[0] - c * x[1] + u[0])])
    x0, r, s = ca.SX.sym("x0", 2), ca.SX.sym("r", 2), ca.SX.sym("s", 2)
    hg = ca.SX.sym("hg")
    T = ca.SX(2, 2)
    T[1, 1] = -c
    stiff = ca.Function("solve", [x0, hg, r, s], [ca.solve(ca.SX.eye(2) - hg * T, r + T @ s)])
    return dyn, stiff


def redundant_state(view, qm, dqm) -> np.ndarray:
    """``x = [q; dq]`` (24,) of a minimal-coordinate state ``(qm, dqm)`` of ``view``."""
    q, dq = view.state_to_redundant(qm, dqm)
    return np.concatenate([np.array(q).ravel(), np.array(dq).ravel()])


#: A symmetric crouch in minimal coordinates ``[x, y, th_b, th_F2..F4, th_R2..R4]`` [m, rad].
CROUCH = np.array([0.3, 0.0, np.pi + 0.05, -1.2, 1.6, -1.0, 1.2, -1.6, 1.0])


def standing(hy, view):
    """``(x, mode)``: :data:`CROUCH` levelled (body angle pi) with both toes on the floor, at
    rest, projected onto the double-stance constraints of ``hy``."""
    qm = CROUCH.copy()
    qm[2] = np.pi
    x = redundant_state(view, qm, np.zeros(9))
    qm[1] -= x[7]
    x = redundant_state(view, qm, np.zeros(9))
    x[1] = 0.0  # (round-off)
    mode = "F:floor+R:floor"
    return hy.consistent_state(x, mode), mode
