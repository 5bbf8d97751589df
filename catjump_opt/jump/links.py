"""Transitions between jump phases: lift-off (continuity) and touchdown (inelastic impact).

Phases use different coordinate views, so every link maps through the redundant
coordinates: ``Psi_c(q_p, X) = redundant_to_minimal(pinned_to_redundant(c, q_p, X))``.

* **Release** (double stance -> hind-toe stance, the same view): the state and the anchor
  are continuous; the double stance itself ends with zero force on the fore toe.
* **Lift-off** (stance on toe ``c`` -> flight): ``q_m = Psi_c(q_p, X)``,
  ``dq_m = dPsi_c/dq_p dq_p``.  The stance phase itself ends with zero normal force.
* **Touchdown** (flight -> stance on toe ``c``), perfectly inelastic and without slip
  (paper eq. 17-19), with the world impulse ``Lambda`` on the toe as link variables:
  ``q_m = Psi_c(q_p, X)`` (which also puts the toe at its anchor), and
  ``M_m(q_m) (dPsi_c/dq_p dq_p+ - dq_m-) = J_c(q_m)^T Lambda``, where ``J_c`` is the toe
  Jacobian in minimal coordinates; the toe approaches (``n . v_toe- <= 0``); the normal
  impulse is >= 0 and inside the friction cone (``|Lambda_t| <= mu Lambda_n``).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from catjump_opt.jump.phases import PhaseModel, phase_params
from catjump_opt.model.coordinates import CoordinateView, redundant_to_minimal
from catjump_opt.model.robot import CHAIN_OFFSET
from catjump_opt.ocp.spec import LinkSpec


def pinned_to_minimal(view: CoordinateView) -> ca.Function:
    """``(q_p, dq_p, X) -> (q_m, dq_m)`` for a pinned view."""
    qp = ca.SX.sym("qp", view.n)
    dqp = ca.SX.sym("dqp", view.n)
    X = ca.SX.sym("X", 2)
    qm = redundant_to_minimal(view.to_redundant(qp, X), view.params)
    dqm = ca.jtimes(qm, qp, dqp)
    return ca.Function("pinned_to_minimal", [qp, dqp, X], [qm, dqm])


def toe_jacobian_minimal(minimal: CoordinateView, chain: str) -> ca.Function:
    """``q_m -> (toe (2), J (2x9))`` of toe ``chain`` in minimal coordinates."""
    qm = ca.SX.sym("qm", minimal.n)
    q = minimal.to_redundant(qm, ca.SX(0, 1))
    o = CHAIN_OFFSET[chain]
    toe = q[o : o + 2]
    return ca.Function("toe", [qm], [toe, ca.jacobian(toe, qm)])


def lift_off_link(before: PhaseModel, after: PhaseModel, nt: int = 0) -> LinkSpec:
    """Continuity from a stance phase (pinned view) into a flight phase (minimal view).

    ``nt`` extra states (torques, when they are states) are left free across the link.
    """
    n, m = before.n, after.n
    xf = ca.SX.sym("xf", 2 * n + nt)
    pb = phase_params(before.view)[0]
    x0 = ca.SX.sym("x0", 2 * m + nt)
    pa = phase_params(after.view)[0]
    w = ca.SX.sym("w", 0)
    qm, dqm = pinned_to_minimal(before.view)(xf[:n], xf[n : 2 * n], pb[:2])
    g = x0[: 2 * m] - ca.vertcat(qm, dqm)
    return LinkSpec(
        name=f"lift_off_{before.name}",
        before=before.name,
        after=after.name,
        fn=ca.Function(f"liftoff_{before.name}", [xf, pb, x0, pa, w], [g]),
        lb=np.zeros(2 * m),
        ub=np.zeros(2 * m),
    )


#: Scale of the start accelerations among an impact link's variables [rad/s², m/s²]
#: (``w = ddq0 / START_ACCEL_SCALE``), the collocation's acceleration scale.
START_ACCEL_SCALE = 200.0


def start_accel_names(after: PhaseModel) -> tuple[str, ...]:
    """Names of an impact link's start-acceleration variables (``impact_start_forces``)."""
    return tuple(f"dd_{s}_start" for s in after.view.names)


def impact_link(before: PhaseModel, after: PhaseModel, mu: float, nt: int = 0,
                start_forces: bool = False, weight: float = 1.0,
                start_cone: float = 1.0) -> LinkSpec:
    """Inelastic touchdown from a flight phase into a stance phase on toe ``c``.

    ``start_forces`` (needs ``nt = 6`` torque states): the link also carries the stance's
    accelerations at its first instant, ``ddq0 = START_ACCEL_SCALE * w[2:]``, tied to the
    post-impact state and torques by the equations of motion, and bounds the toe force there
    (``m (a_com + g)``, in units of ``weight`` = m g [N]): normal part >= 0, inside the
    friction cone of ``start_cone * mu``.  A Radau stance has no collocation point at its start;
    without these rows nothing constrains the force in its first instants
    (``problem.impact_start_forces``, ``problem.impact_start_cone``).
    """
    if start_forces and nt != 6:
        raise ValueError("impact_link: start_forces needs the torques as states (nt = 6)")
    minimal = before.view
    chain = after.view.pinned
    n, m = after.n, minimal.n
    xf = ca.SX.sym("xf", 2 * m + nt)
    pb = phase_params(minimal)[0]
    x0 = ca.SX.sym("x0", 2 * n + nt)
    X = phase_params(after.view)[0]  # [anchor (X, Y); env]
    Lam = ca.SX.sym("Lambda", 2)
    qm_minus, dqm_minus = xf[:m], xf[m : 2 * m]
    qm_after, dqm_plus = pinned_to_minimal(after.view)(x0[:n], x0[n : 2 * n], X[:2])
    _, J = toe_jacobian_minimal(minimal, chain)(qm_minus)
    M = minimal.M(qm_minus, ca.SX(0, 1))
    nrm, tan = ca.DM(after.normal), ca.DM(after.tangent)
    v_toe = J @ dqm_minus
    lam_n, lam_t = ca.dot(nrm, Lam), ca.dot(tan, Lam)
    g = ca.vertcat(
        qm_after - qm_minus,                              # position continuity (9)
        M @ (dqm_plus - dqm_minus) - J.T @ Lam,           # impulse balance (9)
        ca.dot(nrm, v_toe),                               # approaching: <= 0
        mu * lam_n - lam_t, mu * lam_n + lam_t,           # impulse in the friction cone >= 0
    )
    lb = np.concatenate([np.zeros(18), [-np.inf], [0.0, 0.0]])
    ub = np.concatenate([np.zeros(18), [0.0], [np.inf, np.inf]])
    lam_lb = np.where(np.asarray(after.normal) > 0.5, 0.0, -np.inf)
    w_names, w_lb, w_ub = ("Lambda_x", "Lambda_y"), lam_lb, np.full(2, np.inf)
    w = Lam
    if start_forces:
        acc = ca.SX.sym("ddq0_scaled", n)
        w = ca.vertcat(Lam, acc)
        ddq0 = START_ACCEL_SCALE * acc
        q0, dq0, tau0, anchor = x0[:n], x0[n: 2 * n], x0[2 * n:], X[:2]
        eom = after.view.implicit_dynamics(after.mode)(q0, dq0, ddq0, tau0, ca.SX(0, 1),
                                                       anchor)
        f = after.toe_force()(q0, dq0, ddq0, anchor)
        fn, ft = ca.dot(nrm, f) / weight, ca.dot(tan, f) / weight
        mu_s = start_cone * mu
        g = ca.vertcat(g, eom, fn, mu_s * fn - ft, mu_s * fn + ft)
        lb = np.concatenate([lb, np.zeros(n), np.zeros(3)])
        ub = np.concatenate([ub, np.zeros(n), np.full(3, np.inf)])
        w_names += start_accel_names(after)
        w_lb = np.concatenate([w_lb, np.full(n, -np.inf)])
        w_ub = np.concatenate([w_ub, np.full(n, np.inf)])
    return LinkSpec(
        name=f"impact_{after.name}",
        before=before.name,
        after=after.name,
        fn=ca.Function(f"impact_{after.name}", [xf, pb, x0, X, w], [g]),
        lb=lb,
        ub=ub,
        w_names=w_names,
        w_bounds=(w_lb, w_ub),
    )


def release_link(before: PhaseModel, after: PhaseModel, nt: int = 0) -> LinkSpec:
    """The fore toe's release: double stance -> hind-toe stance in the same pinned view.

    State (including the ``nt`` torque states) and anchor are continuous.
    """
    if before.view.name != after.view.name:
        raise ValueError("release_link: both phases must use the same pinned view")
    n = before.n
    xf = ca.SX.sym("xf", 2 * n + nt)
    pb = phase_params(before.view)[0]
    x0 = ca.SX.sym("x0", 2 * n + nt)
    pa = phase_params(after.view)[0]
    w = ca.SX.sym("w", 0)
    g = ca.vertcat(x0 - xf, pa[:2] - pb[:2])  # the anchor (the environment is fixed anyway)
    return LinkSpec(
        name=f"release_{before.name}",
        before=before.name,
        after=after.name,
        fn=ca.Function(f"release_{before.name}", [xf, pb, x0, pa, w], [g]),
        lb=np.zeros(2 * n + nt + 2),
        ub=np.zeros(2 * n + nt + 2),
    )
