"""Coordinate views of the robot: minimal coordinates and toe-pinned coordinates.

The paper's redundant coordinates (12, with the 3-row body constraint) are convenient for
switching contacts; solvers prefer fewer unknowns.  A *view* is a smaller set of coordinates
``q_v`` with a map ``q = Phi(q_v, p)`` into the redundant ones that satisfies the body
constraint identically (``p`` are fixed parameters such as a pinned toe's anchor):

* ``minimal`` (9): ``[x_b, y_b, th_b, th_F2, th_F3, th_F4, th_R2, th_R3, th_R4]`` —
  body junction position [m] (the middle of the body), body angle ``th_b`` [rad] (absolute
  angle of the body axis from the hip toward the shoulder, i.e. ``th_R1+..+th_R4``; a level
  body facing the wall has ``th_b = pi``), and the six motorised joint angles.
* ``pinned_R`` / ``pinned_F`` (7): the pinned chain's four angles ``th_c1..th_c4`` and the other
  chain's three joint angles; parameter ``p`` = the pinned toe's anchor ``(X, Y)`` [m].  A single
  toe stance has *no* constraint left in these coordinates.

The dynamics of a view are derived afresh with :func:`catjump_opt.model.lagrange.lagrangian_terms`
from the link kinematics expressed in the view's coordinates (not by projecting the redundant
model), so comparing views is a genuine cross-check.  Generalised forces map by
``Q_v = T^T Q`` with ``T = dPhi/dq_v``; velocities by ``dq = T dq_v`` and accelerations by
``ddq = T ddq_v + dT dq_v``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from catjump_opt.model.chain import chain_kinematics
from catjump_opt.model.contact import ContactMode
from catjump_opt.model.lagrange import lagrangian_terms, virtual_work_residual
from catjump_opt.model.robot import (
    CHAIN_OFFSET,
    actuation_matrix,
    friction_vector,
    robot_kinematics,
    robot_points,
)
from catjump_opt.params import RobotParams

MINIMAL_NAMES = ("x_b", "y_b", "th_b", "th_F2", "th_F3", "th_F4", "th_R2", "th_R3", "th_R4")


def pinned_names(chain: str) -> tuple[str, ...]:
    other = "R" if chain == "F" else "F"
    return tuple(f"th_{chain}{i}" for i in (1, 2, 3, 4)) + tuple(
        f"th_{other}{i}" for i in (2, 3, 4)
    )


def _half_body_angle(chain: str, th_b):
    """Absolute angle of link 4 of ``chain`` given the body angle: R along it, F opposite."""
    return th_b if chain == "R" else th_b - math.pi


def _chain_from_junction(chain: str, junction, th_b, joints, params: RobotParams):
    """Chain coordinates (6,) from the junction, the body angle and joint angles 2-4."""
    c = params.chain(chain)
    phi4 = _half_body_angle(chain, th_b)
    th1 = phi4 - joints[0] - joints[1] - joints[2]
    phis = [th1, th1 + joints[0], th1 + joints[0] + joints[1], phi4]
    toe = junction
    for i in range(4):
        toe = toe - c.l[i] * ca.vertcat(ca.cos(phis[i]), ca.sin(phis[i]))
    return ca.vertcat(toe, th1, joints[0], joints[1], joints[2])


def minimal_to_redundant(qm, params: RobotParams):
    """Redundant ``q`` (12,) from minimal ``q_m`` (9,); satisfies ``C_b(q) = 0`` exactly."""
    junction = qm[0:2]
    th_b = qm[2]
    qF = _chain_from_junction("F", junction, th_b, qm[3:6], params)
    qR = _chain_from_junction("R", junction, th_b, qm[6:9], params)
    return ca.vertcat(qF, qR)


def redundant_to_minimal(q, params: RobotParams):
    """Minimal ``q_m`` (9,) from redundant ``q`` (12,) (junction and body angle of chain R)."""
    k = chain_kinematics(q[6:12], params.rear)
    return ca.vertcat(k.joints[4], k.phis[3], q[3:6], q[9:12])


def pinned_to_redundant(chain: str, qp, anchor, params: RobotParams):
    """Redundant ``q`` from toe-pinned coordinates ``q_p`` (7,) and the anchor (2,) [m]."""
    other = "R" if chain == "F" else "F"
    qc = ca.vertcat(anchor, qp[0:4])
    k = chain_kinematics(qc, params.chain(chain))
    th_b = k.phis[3] if chain == "R" else k.phis[3] + math.pi
    qo = _chain_from_junction(other, k.joints[4], th_b, qp[4:7], params)
    return ca.vertcat(qc, qo) if chain == "F" else ca.vertcat(qo, qc)


def redundant_to_pinned(chain: str, q):
    """Toe-pinned coordinates (7,) and anchor (2,) from redundant ``q``."""
    other = "R" if chain == "F" else "F"
    oc, oo = CHAIN_OFFSET[chain], CHAIN_OFFSET[other]
    return ca.vertcat(q[oc + 2 : oc + 6], q[oo + 3 : oo + 6]), q[oc : oc + 2]


@dataclass(frozen=True)
class CoordinateView:
    """A coordinate view with its own Lagrangian dynamics.

    Attributes
    ----------
    name : str
        ``'minimal'``, ``'pinned_F'`` or ``'pinned_R'``.
    names : tuple of str
        Coordinate names (length ``n``).
    n_params : int
        Number of fixed parameters ``p`` (2 for a pinned anchor, else 0).
    pinned : str or None
        The chain whose toe the view pins.
    to_redundant : Function ``(q_v, p) -> q (12)``.
    T : Function ``(q_v, p) -> dq/dq_v (12 x n)``.
    dT_dq : Function ``(q_v, dq_v, p) -> dT/dt dq_v (12)``.
    M : Function ``(q_v, p) -> (n x n)``.
    Cdq : Function ``(q_v, dq_v, p) -> (n)``.
    G : Function ``(q_v, p) -> (n)``.
    B : Function ``(q_v, p) -> (n x 6)`` generalised force of the motor torques.
    points : Function ``(q_v, p) -> (2 x n_points)`` (see ``robot.POINT_NAMES``).
    com : Function ``(q_v, p) -> (2)``; ``com_acc`` : ``(q_v, dq_v, ddq_v, p) -> (2)``.
    inertial : Function ``(q_v, dq_v, ddq_v, p) -> M ddq + C dq + G (n)``, computed in
        d'Alembert form without forming ``M`` (several times cheaper; equal to the Lagrangian
        terms to rounding, see the tests).
    """

    name: str
    names: tuple[str, ...]
    n_params: int
    pinned: str | None
    params: RobotParams
    to_redundant: ca.Function
    T: ca.Function
    dT_dq: ca.Function
    M: ca.Function
    Cdq: ca.Function
    G: ca.Function
    B: ca.Function
    points: ca.Function
    com: ca.Function
    com_acc: ca.Function
    inertial: ca.Function

    @property
    def n(self) -> int:
        return len(self.names)

    def mass_bias(self, qv, dqv, p) -> tuple:
        """``(M (n x n), C dq + G (n))`` at ``(q_v, dq_v, p)`` (symbolic), from the d'Alembert
        form :attr:`inertial` (``M`` its Jacobian in ``ddq_v``, the bias its value at
        ``ddq_v = 0``): the same terms as :attr:`M`, :attr:`Cdq` and :attr:`G` to rounding, but
        about 3x fewer SX instructions (pinned view: 1,873 instead of 5,571), for compiled
        controllers that need ``M`` explicitly."""
        a = ca.SX.sym("ddqv", self.n)
        M = ca.jacobian(self.inertial(qv, dqv, a, p), a)  # affine in a: free of a
        return M, self.inertial(qv, dqv, ca.SX.zeros(self.n), p)

    def friction(self, mode: ContactMode) -> ca.Function:
        """``(q_v, dq_v, p) -> Q_fric_v (n)``: viscous friction of ``mode`` in this view."""
        qv, dqv, p = self._syms()
        T = self.T(qv, p)
        v = ca.DM(friction_vector(self.params, mode))
        Q = -T.T @ (v * (T @ dqv))
        return ca.Function(f"friction_{self.name}_{mode.ident}", [qv, dqv, p], [Q])

    def contact(self, mode: ContactMode):
        """Constraint Jacobian of the toes of ``mode`` that the view does not eliminate.

        Returns ``(J_v (2k x n) Function of (q_v, p), dJ_v dq_v Function of (q_v, dq_v, p),
        chains)``.  The world contact force on those toes is ``-lam_v`` as in the redundant
        model.
        """
        qv, dqv, p = self._syms()
        q = self.to_redundant(qv, p)
        toes, chains = [], []
        for chain, _ in mode.contacts:
            if chain == self.pinned:
                continue
            o = CHAIN_OFFSET[chain]
            toes.append(q[o : o + 2])
            chains.append(chain)
        toe = ca.vertcat(*toes) if toes else ca.SX(0, 1)
        J = ca.jacobian(toe, qv)
        dJ = ca.jtimes(J @ dqv, qv, dqv)
        return (
            ca.Function(f"Jv_{self.name}", [qv, p], [J]),
            ca.Function(f"dJv_{self.name}", [qv, dqv, p], [dJ]),
            tuple(chains),
        )

    def _syms(self):
        return (
            ca.SX.sym("qv", self.n),
            ca.SX.sym("dqv", self.n),
            ca.SX.sym("p", self.n_params),
        )

    def forward_dynamics(self, mode: ContactMode) -> ca.Function:
        """``(q_v, dq_v, tau, p) -> (ddq_v, lam_v)`` in ``mode`` (KKT for remaining toes)."""
        if self.pinned is not None and mode.surface(self.pinned) is None:
            raise ValueError(f"view {self.name} pins toe {self.pinned}; mode {mode.label} frees it")
        qv = ca.MX.sym("qv", self.n)
        dqv = ca.MX.sym("dqv", self.n)
        tau = ca.MX.sym("tau", 6)
        p = ca.MX.sym("p", self.n_params)
        Jf, dJf, _ = self.contact(mode)
        J = Jf(qv, p)
        k = J.shape[0]
        rhs = self.applied_force(mode, qv, dqv, tau, p)
        K = ca.vertcat(ca.horzcat(self.M(qv, p), J.T), ca.horzcat(J, ca.MX.zeros(k, k)))
        sol = ca.solve(K, ca.vertcat(rhs, -dJf(qv, dqv, p)), "qr")
        return ca.Function(
            f"fd_{self.name}_{mode.ident}", [qv, dqv, tau, p], [sol[: self.n], sol[self.n :]],
            ["qv", "dqv", "tau", "p"], ["ddqv", "lam_v"],
        )

    def applied_force(self, mode: ContactMode, qv, dqv, tau, p):
        """``f = B tau + Q_fric - C dq - G`` (n) on CasADi symbols or values: the right-hand
        side of ``M ddq_v + J_v^T lam_v = f`` [N, N·m]."""
        return (self.B(qv, p) @ tau + self.friction(mode)(qv, dqv, p)
                - self.Cdq(qv, dqv, p) - self.G(qv, p))

    def implicit_dynamics(self, mode: ContactMode) -> ca.Function:
        """Residual ``(q_v, dq_v, ddq_v, tau, lam_v, p) -> r (n)`` of the equations of motion.

        ``r = M ddq + Cdq + G - B tau - Q_fric + J_v^T lam_v``.

        SX, cheap to differentiate twice: this is what the collocation enforces.
        """
        qv, dqv, p = self._syms()
        ddqv = ca.SX.sym("ddqv", self.n)
        tau = ca.SX.sym("tau", 6)
        Jf, _, _ = self.contact(mode)
        J = Jf(qv, p)
        lam = ca.SX.sym("lam_v", J.shape[0])
        r = (self.inertial(qv, dqv, ddqv, p)
             - self.B(qv, p) @ tau - self.friction(mode)(qv, dqv, p) + J.T @ lam)
        return ca.Function(
            f"residual_{self.name}_{mode.ident}", [qv, dqv, ddqv, tau, lam, p], [r],
            ["qv", "dqv", "ddqv", "tau", "lam_v", "p"], ["residual"], {"cse": True},
        )

    def state_to_redundant(self, qv, dqv, ddqv=None, p=None):
        """Numeric map of a view state to redundant ``(q, dq[, ddq])`` (numpy arrays)."""
        p = np.zeros(self.n_params) if p is None else p
        q = np.array(self.to_redundant(qv, p)).ravel()
        T = np.array(self.T(qv, p))
        dq = T @ np.asarray(dqv).ravel()
        if ddqv is None:
            return q, dq
        ddq = T @ np.asarray(ddqv).ravel() + np.array(self.dT_dq(qv, dqv, p)).ravel()
        return q, dq, ddq


def build_view(name: str, params: RobotParams | None = None) -> CoordinateView:
    """Build the view ``'minimal'``, ``'pinned_F'`` or ``'pinned_R'``."""
    params = params or RobotParams()
    if name == "minimal":
        n, n_p, pinned, names = 9, 0, None, MINIMAL_NAMES
    elif name in ("pinned_F", "pinned_R"):
        pinned = name[-1]
        n, n_p, names = 7, 2, pinned_names(pinned)
    else:
        raise ValueError(f"unknown view {name!r}; expected 'minimal', 'pinned_F' or 'pinned_R'")
    qv = ca.SX.sym("qv", n)
    dqv = ca.SX.sym("dqv", n)
    ddqv = ca.SX.sym("ddqv", n)
    p = ca.SX.sym("p", n_p)
    q = minimal_to_redundant(qv, params) if pinned is None else pinned_to_redundant(
        pinned, qv, p, params
    )
    T = ca.jacobian(q, qv)
    dT_dq = ca.jtimes(T @ dqv, qv, dqv)
    kin = robot_kinematics(q, params)
    coms, phis, ms, Js = [], [], [], []
    for chain in ("F", "R"):
        c = params.chain(chain)
        coms += list(kin[chain].coms)
        phis += list(kin[chain].phis)
        ms += list(c.m)
        Js += list(c.J)
    terms = lagrangian_terms(qv, dqv, coms, phis, ms, Js, params.g)
    inertial = virtual_work_residual(qv, dqv, ddqv, coms, phis, ms, Js, params.g)
    com = sum(m * r for m, r in zip(ms, coms, strict=True)) / params.mass
    Jc = ca.jacobian(com, qv)
    com_acc = Jc @ ddqv + ca.jtimes(Jc @ dqv, qv, dqv)
    B = T.T @ ca.DM(actuation_matrix())
    a = [qv, p]
    return CoordinateView(
        name=name,
        names=names,
        n_params=n_p,
        pinned=pinned,
        params=params,
        to_redundant=ca.Function(f"to_redundant_{name}", a, [q], ["qv", "p"], ["q"]),
        T=ca.Function(f"T_{name}", a, [T]),
        dT_dq=ca.Function(f"dT_{name}", [qv, dqv, p], [dT_dq]),
        M=ca.Function(f"M_{name}", a, [terms.M]),
        Cdq=ca.Function(f"Cdq_{name}", [qv, dqv, p], [terms.Cdq]),
        G=ca.Function(f"G_{name}", a, [terms.G]),
        B=ca.Function(f"B_{name}", a, [B]),
        points=ca.Function(f"points_{name}", a, [robot_points(q, params)]),
        com=ca.Function(f"com_{name}", a, [com]),
        com_acc=ca.Function(f"com_acc_{name}", [qv, dqv, ddqv, p], [com_acc]),
        inertial=ca.Function(f"inertial_{name}", [qv, dqv, ddqv, p], [inertial],
                             {"cse": True}),
    )


def pinned_contact_force(view: CoordinateView, mode: ContactMode) -> ca.Function:
    """World force on the pinned toe [N] from Newton's law for the whole robot.

    ``f = m (a_com + g e_y) + sum of the other pinned toes' forces`` is not needed in a
    single stance: ``(q_v, dq_v, ddq_v, p) -> f (2)`` with ``f = m (a_com - g_vec)``.  Valid
    only when the pinned toe is the only contact of ``mode``.
    """
    if view.pinned is None or len(mode.contacts) != 1:
        raise ValueError("pinned_contact_force needs a pinned view and a single-contact mode")
    qv = ca.SX.sym("qv", view.n)
    dqv = ca.SX.sym("dqv", view.n)
    ddqv = ca.SX.sym("ddqv", view.n)
    p = ca.SX.sym("p", view.n_params)
    m = view.params.mass
    f = m * (view.com_acc(qv, dqv, ddqv, p) + ca.vertcat(0, view.params.g))
    return ca.Function(f"toe_force_{view.name}", [qv, dqv, ddqv, p], [f])
