"""The full robot in the paper's redundant coordinates (eq. 1-16).

Coordinates ``q = [q_F, q_R]`` (12,), each chain ``[x, y, th1, th2, th3, th4]`` (see
:mod:`catjump_opt.model.chain`).  The two chains are tied by the *body constraint*
``C_b(q) = 0`` (eq. 4, three rows): their junctions coincide and the half-bodies are opposite,
``th_F1+..+th_F4 - (th_R1+..+th_R4) + pi = 0``.  The fore chain faces -x (toward the wall).

Equations of motion (eq. 12-16, paper signs)::

    M ddq + C dq + G = B tau + Q_fric - J_b^T lambda_b - J_v^T lambda_v
    J_b ddq = -dJ_b dq,   J_v ddq = -dJ_v dq

``tau`` (6,) are the motor torques at joints 2-4 of F then R [N·m]; ``Q_fric`` is viscous
friction ``-V_i dth_i`` on joints 2-4 always and on joint 1 (the toe pivot) only while that
toe is pinned.  ``M, C, G`` are block diagonal per chain (eq. 11).  A note on the printed
eq. 4: its ``l_F1 (C_F1 + C_F12)`` is a typo for ``l_F1 C_F1 + l_F2 C_F12`` (likewise for S
and for the rear chain); the body junction is at ``a_4 + r_4 = l_4`` from the hip.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from catjump_opt.model.chain import CHAIN_COORDS, ChainKinematics, chain_kinematics
from catjump_opt.model.contact import ContactMode
from catjump_opt.model.lagrange import lagrangian_terms
from catjump_opt.params import Environment, RobotParams

#: Names of the 12 redundant coordinates, in order (CSV column names).
Q_NAMES = tuple(f"{n[0]}_{c}" if n in ("x", "y") else f"th_{c}{n[2]}"
                for c in ("F", "R") for n in CHAIN_COORDS)
#: Names of the six motor torques.
TAU_NAMES = ("tau_F2", "tau_F3", "tau_F4", "tau_R2", "tau_R3", "tau_R4")
#: Index of each chain's block in q.
CHAIN_OFFSET = {"F": 0, "R": 6}
#: Indices in q of the motorised joints (th_F2..th_F4, th_R2..th_R4).
TAU_INDEX = (3, 4, 5, 9, 10, 11)


def actuation_matrix() -> np.ndarray:
    """``B`` (12, 6): generalised force of the motor torques (relative joint angles)."""
    B = np.zeros((12, 6))
    for j, i in enumerate(TAU_INDEX):
        B[i, j] = 1.0
    return B


def split(q):
    """``(q_F, q_R)`` halves of a 12-vector."""
    return q[0:6], q[6:12]


def robot_kinematics(q, params: RobotParams) -> dict[str, ChainKinematics]:
    """Kinematics of both chains for a 12-vector ``q``."""
    qF, qR = split(q)
    return {"F": chain_kinematics(qF, params.fore), "R": chain_kinematics(qR, params.rear)}


#: Names of the robot's points used for obstacle avoidance and plotting, in the order of
#: :attr:`RobotModel.points`: toes, joints, link midpoints and the body ends.
POINT_NAMES = tuple(
    [f"{c}_toe" for c in ("F", "R")]
    + [f"{c}_joint{j}" for c in ("F", "R") for j in (1, 2, 3)]
    + ["junction"]
    + [f"{c}_mid{i}" for c in ("F", "R") for i in (1, 2, 3, 4)]
)

#: The two points each link midpoint of :data:`POINT_NAMES` lies halfway between:
#: ``<c>_mid<i>`` joins points ``i - 1`` and ``i`` of the chain's toe, joints 1-3 and its end
#: (the fore chain's end is the junction under the body constraint, as in every view).
MIDPOINT_ENDS = {
    f"{c}_mid{i}": tuple(([f"{c}_toe"] + [f"{c}_joint{j}" for j in (1, 2, 3)]
                          + ["junction"])[i - 1 : i + 1])
    for c in ("F", "R") for i in (1, 2, 3, 4)
}


def robot_points(q, params: RobotParams):
    """All named points (:data:`POINT_NAMES`) as a (2, n) expression [m].

    The body ends are the shoulder (``F_joint3``) and the hip (``R_joint3``).
    """
    k = robot_kinematics(q, params)
    pts = [k["F"].joints[0], k["R"].joints[0]]
    pts += [k[c].joints[j] for c in ("F", "R") for j in (1, 2, 3)]
    pts.append(k["R"].joints[4])
    pts += [k[c].mids[i] for c in ("F", "R") for i in range(4)]
    return ca.horzcat(*pts)


def body_constraint(q, params: RobotParams):
    """``C_b(q)`` (3,): junction x, junction y, half-body angle (eq. 4, corrected)."""
    k = robot_kinematics(q, params)
    dj = k["F"].joints[4] - k["R"].joints[4]
    return ca.vertcat(dj[0], dj[1], k["F"].phis[3] - k["R"].phis[3] + math.pi)


def contact_jacobian(mode: ContactMode) -> np.ndarray:
    """``J_v`` (2k, 12) for the pinned toes of ``mode`` (fore first); constant, so dJ_v = 0.

    A pinned toe's constraint is ``C_v = [x_c - X_c, y_c - Y_c]`` (eq. 8); the toe position
    *is* the chain's base, so ``J_v`` selects ``x_c, y_c``.
    """
    rows = []
    for chain, _ in mode.contacts:
        o = CHAIN_OFFSET[chain]
        for k in range(2):
            r = np.zeros(12)
            r[o + k] = 1.0
            rows.append(r)
    return np.array(rows).reshape(-1, 12)


def friction_vector(params: RobotParams, mode: ContactMode) -> np.ndarray:
    """Viscous friction coefficients (12,) such that ``Q_fric = -diag(v) dq`` [N·m·s/rad]."""
    v = np.zeros(12)
    for chain in ("F", "R"):
        c = params.chain(chain)
        o = CHAIN_OFFSET[chain]
        v[o + 3 : o + 6] = c.V[1:4]
        if mode.surface(chain) is not None:
            v[o + 2] = c.V[0]
    return v


@dataclass(frozen=True)
class RobotModel:
    """CasADi functions of the full robot in redundant coordinates.

    Build it with :func:`build_robot_model`.  Every function takes numeric or symbolic (MX)
    arguments; the per-chain terms are SX inside.

    Attributes
    ----------
    params, env : RobotParams, Environment
    M : Function ``q (12) -> M (12x12)`` block-diagonal mass matrix.
    Cdq : Function ``(q, dq) -> C(q, dq) dq (12)``.
    G : Function ``q -> G (12)``.
    Cb, Jb : Functions ``q -> C_b (3)``, ``q -> J_b (3x12)``.
    dJb_dq : Function ``(q, dq) -> dJ_b/dt dq (3)``.
    points : Function ``q -> (2, n)`` named points (:data:`POINT_NAMES`).
    com : Function ``q -> (2)`` centre of mass of the robot [m].
    com_velocity : Function ``(q, dq) -> (2)`` [m/s].
    angular_momentum : Function ``(q, dq) -> L`` about the centre of mass [kg·m²/s].
    linear_momentum : Function ``(q, dq) -> (2)`` [kg·m/s].
    energy : Function ``(q, dq) -> (kinetic, potential)`` [J].
    """

    params: RobotParams
    env: Environment
    M: ca.Function
    Cdq: ca.Function
    G: ca.Function
    Cb: ca.Function
    Jb: ca.Function
    dJb_dq: ca.Function
    points: ca.Function
    com: ca.Function
    com_velocity: ca.Function
    angular_momentum: ca.Function
    linear_momentum: ca.Function
    energy: ca.Function
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    nq: int = 12
    q_names: tuple[str, ...] = Q_NAMES
    tau_names: tuple[str, ...] = TAU_NAMES

    def _cached(self, key, build):
        if key not in self._cache:
            self._cache[key] = build()
        return self._cache[key]

    def forward_dynamics(self, mode: ContactMode) -> ca.Function:
        """Constrained forward dynamics (eq. 12-16, 20-21) in ``mode``.

        Returns a Function ``(q, dq, tau) -> (ddq (12), lam_b (3), lam_v (2k))`` solving the
        KKT system numerically (no symbolic inverse).  ``lam_v`` lists the pinned toes fore
        first, ``[lam_x, lam_y]`` each; the world force on the toe is ``-lam_v``.
        """
        from catjump_opt.model.dynamics import build_forward_dynamics

        return self._cached(("fd", mode), lambda: build_forward_dynamics(self, mode))

    def impact(self, mode_after: ContactMode) -> ca.Function:
        """Perfectly inelastic impact map (eq. 17-19) into ``mode_after``.

        Returns a Function ``(q, dq_minus) -> (dq_plus (12), Lambda_b (3), Lambda_v (2k))``.
        The world impulse on each pinned toe is ``-Lambda_v`` [N·s].
        """
        from catjump_opt.model.dynamics import build_impact_map

        return self._cached(("impact", mode_after), lambda: build_impact_map(self, mode_after))

    def contact_jacobian(self, mode: ContactMode) -> np.ndarray:
        return contact_jacobian(mode)

    def friction_vector(self, mode: ContactMode) -> np.ndarray:
        return friction_vector(self.params, mode)

    @property
    def B(self) -> np.ndarray:
        return actuation_matrix()

    @property
    def mass(self) -> float:
        return self.params.mass

    def toe(self, q, chain: str):
        """Position (2,) of toe ``chain`` — simply ``(x_c, y_c)``."""
        o = CHAIN_OFFSET[chain]
        return q[o : o + 2]


def _chain_terms(chain: str, params: RobotParams):
    c = params.chain(chain)
    q = ca.SX.sym(f"q_{chain}", 6)
    dq = ca.SX.sym(f"dq_{chain}", 6)
    k = chain_kinematics(q, c)
    t = lagrangian_terms(q, dq, k.coms, k.phis, c.m, c.J, params.g)
    return q, dq, t


def build_robot_model(
    params: RobotParams | None = None, env: Environment | None = None
) -> RobotModel:
    """Build the symbolic model of the robot (cheap: a few milliseconds)."""
    params = params or RobotParams()
    env = env or Environment()
    q = ca.SX.sym("q", 12)
    dq = ca.SX.sym("dq", 12)
    blocks = {}
    for chain in ("F", "R"):
        qc, dqc, t = _chain_terms(chain, params)
        o = CHAIN_OFFSET[chain]
        sub = {"M": t.M, "Cdq": t.Cdq, "G": t.G, "T": t.kinetic, "V": t.potential}
        f = ca.Function(f"terms_{chain}", [qc, dqc], list(sub.values()))
        blocks[chain] = dict(zip(sub, f(q[o : o + 6], dq[o : o + 6]), strict=True))
    M = ca.diagcat(blocks["F"]["M"], blocks["R"]["M"])
    Cdq = ca.vertcat(blocks["F"]["Cdq"], blocks["R"]["Cdq"])
    G = ca.vertcat(blocks["F"]["G"], blocks["R"]["G"])
    T = blocks["F"]["T"] + blocks["R"]["T"]
    V = blocks["F"]["V"] + blocks["R"]["V"]

    Cb = body_constraint(q, params)
    Jb = ca.jacobian(Cb, q)
    dJb_dq = ca.jtimes(Jb @ dq, q, dq)

    kin = robot_kinematics(q, params)
    mtot = params.mass
    com = 0
    mom_L = 0
    for chain in ("F", "R"):
        c = params.chain(chain)
        for i in range(4):
            com += c.m[i] * kin[chain].coms[i]
    com = com / mtot
    vcom = ca.jtimes(com, q, dq)
    for chain in ("F", "R"):
        c = params.chain(chain)
        for i in range(4):
            p = kin[chain].coms[i]
            v = ca.jtimes(p, q, dq)
            w = ca.jtimes(kin[chain].phis[i], q, dq)
            r = p - com
            vr = v - vcom
            mom_L += c.m[i] * (r[0] * vr[1] - r[1] * vr[0]) + c.J[i] * w

    return RobotModel(
        params=params,
        env=env,
        M=ca.Function("M", [q], [M], ["q"], ["M"]),
        Cdq=ca.Function("Cdq", [q, dq], [Cdq], ["q", "dq"], ["Cdq"]),
        G=ca.Function("G", [q], [G], ["q"], ["G"]),
        Cb=ca.Function("Cb", [q], [Cb], ["q"], ["Cb"]),
        Jb=ca.Function("Jb", [q], [Jb], ["q"], ["Jb"]),
        dJb_dq=ca.Function("dJb_dq", [q, dq], [dJb_dq], ["q", "dq"], ["dJb_dq"]),
        points=ca.Function("points", [q], [robot_points(q, params)], ["q"], ["points"]),
        com=ca.Function("com", [q], [com], ["q"], ["com"]),
        com_velocity=ca.Function("com_velocity", [q, dq], [vcom], ["q", "dq"], ["vcom"]),
        angular_momentum=ca.Function("angular_momentum", [q, dq], [mom_L], ["q", "dq"], ["L"]),
        linear_momentum=ca.Function("linear_momentum", [q, dq], [mtot * vcom], ["q", "dq"], ["p"]),
        energy=ca.Function("energy", [q, dq], [T, V], ["q", "dq"], ["kinetic", "potential"]),
    )
