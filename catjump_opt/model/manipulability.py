"""Stochastic dynamic manipulability of the centre of mass and the crouched initial posture.

Paper section 3: "the initial configuration ... is determined by stochastic dynamic
manipulability measure".  The paper gives no formula; this module implements the following.

Centre-of-mass acceleration map.  At rest (``dq = 0``) in a contact mode, the constrained
dynamics (``catjump_opt.model.dynamics``) give ``ddq`` affine in the motor torques, hence the
centre-of-mass acceleration ``a = J_c(q) ddq`` (no velocity term at rest) is affine too::

    a = A tau + b,   A (2x6) [m/s^2 per N·m],   b (2) [m/s^2]

``b`` is the acceleration with zero torque (gravity acting on the constrained robot).

Measure.  With random torques ``tau = T w``, ``T = diag(tau_max)`` and ``E[w] = 0``,
``E[w w^T] = I``, the acceleration along a unit jump direction ``d`` has::

    mean          d^T b
    variance      d^T A T T^T A^T d          <- the measure (``ManipulabilityResult.value``)
    2nd moment    d^T A T T^T A^T d + (d^T b)^2

The measure that is maximised is the *variance* (torque-induced part), i.e. the directional
dynamic manipulability ellipse ``A T T^T A^T`` of Yoshikawa read along ``d``.  The second
moment is reported (and can be optimised with ``include_drift=True``) but is not the default,
because ``(d^T b)^2`` grows when gravity pulls the robot *against* the jump direction just as
much as when it helps, and rewards postures that collapse fastest.

Initial posture.  :func:`select_initial_posture` maximises the measure, evaluated in the
hind-toe stance ``ContactMode(R='floor')`` (the robot is about to push off with its hind leg),
over postures with both toes on the floor and at rest, subject to joint limits, static balance,
floor clearance and a crouched body height.  See its docstring.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from catjump_opt.errors import CatjumpError, ConfigError
from catjump_opt.model.contact import ContactMode
from catjump_opt.model.coordinates import minimal_to_redundant, pinned_to_redundant
from catjump_opt.model.robot import POINT_NAMES, RobotModel, build_robot_model
from catjump_opt.model.transform import LegTransform, build_leg_transform, slider_coordinates
from catjump_opt.params import Environment, RobotParams

#: The mode in which the initial posture is evaluated: hind toe on the floor, fore toe free.
HIND_STANCE = ContactMode(R="floor")
#: Both toes on the floor.
DOUBLE_STANCE = ContactMode(F="floor", R="floor")
#: Names of the six motorised joints, in the order of ``tau`` and of ``joint_limits``.
JOINT_NAMES = ("th_F2", "th_F3", "th_F4", "th_R2", "th_R3", "th_R4")
#: Points that must stay above the floor (the toes are on it): joints 1-3 and the junction.
CLEARANCE_POINTS = tuple(
    i for i, n in enumerate(POINT_NAMES) if "joint" in n or n == "junction"
)
#: Points that must stay right of the wall: the toes, joints 1-3 and the junction.
WALL_POINTS = tuple(
    i for i, n in enumerate(POINT_NAMES) if "joint" in n or n == "junction" or "toe" in n
)


# ------------------------------------------------------------------------- input checks
def _direction(direction: object) -> np.ndarray:
    d = np.asarray(direction, dtype=float).reshape(-1)
    if d.shape != (2,) or not np.all(np.isfinite(d)):
        raise ConfigError("direction", f"expected 2 finite numbers (dx, dy), got {direction!r}")
    n = float(np.hypot(*d))
    if n < 1e-12:
        raise ConfigError("direction", "the jump direction must not be the zero vector")
    return d / n


def _tau_max(tau_max: object) -> np.ndarray:
    t = np.asarray(tau_max, dtype=float).reshape(-1)
    if t.size == 1:
        t = np.full(6, float(t[0]))
    if t.shape != (6,):
        raise ConfigError("tau_max", f"expected 1 or 6 numbers [N·m], got {tau_max!r}")
    for i, v in enumerate(t):
        if not math.isfinite(v) or v <= 0:
            raise ConfigError(f"tau_max[{i}]", f"torque limit must be > 0 N·m, got {v}")
    return t


def _joint_limits(joint_limits: object) -> np.ndarray:
    lim = np.asarray(joint_limits, dtype=float)
    if lim.shape != (6, 2):
        raise ConfigError(
            "joint_limits", f"expected 6 pairs (lo, hi) for {JOINT_NAMES} [rad], got shape "
            f"{lim.shape}"
        )
    for i, (lo, hi) in enumerate(lim):
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ConfigError(
                f"joint_limits[{i}]", f"{JOINT_NAMES[i]}: need finite lo < hi, got ({lo}, {hi})"
            )
    return lim


def _pair(value: object, name: str) -> tuple[float, float]:
    v = np.asarray(value, dtype=float).reshape(-1)
    if v.shape != (2,) or not np.all(np.isfinite(v)) or not v[0] < v[1]:
        raise ConfigError(name, f"expected a range (lo, hi) with lo < hi, got {value!r}")
    return float(v[0]), float(v[1])


def _q12(q: object) -> np.ndarray:
    arr = np.asarray(q, dtype=float).reshape(-1)
    if arr.shape != (12,) or not np.all(np.isfinite(arr)):
        raise ConfigError("q", f"expected 12 finite redundant coordinates, got shape {arr.shape}")
    return arr


# ------------------------------------------------------------------------- the measure
def com_acceleration_map(model: RobotModel, mode: ContactMode = HIND_STANCE) -> ca.Function:
    """``q (12) -> (A (2x6), b (2))`` with ``a_com = A tau + b`` at rest in ``mode``.

    Built from ``model.forward_dynamics(mode)`` with ``dq = 0``: ``A = J_c d(ddq)/d(tau)``,
    ``b = J_c ddq(tau = 0)``, ``J_c = d com / dq``.  MX, differentiable in ``q``.
    """
    q = ca.MX.sym("q", 12)
    tau = ca.MX.sym("tau", 6)
    fd = model.forward_dynamics(mode)
    jc = ca.jacobian(model.com(q), q)
    acc = jc @ fd(q, ca.DM.zeros(12), tau)[0]
    # a is affine in tau: A is its Jacobian (at any tau, here 0) and b its value at tau = 0
    ab = ca.Function("acc_affine", [q, tau], [ca.jacobian(acc, tau), acc])
    A, b = ab(q, ca.DM.zeros(6))
    return ca.Function(f"com_acc_map_{mode.ident}", [q], [A, b], ["q"], ["A", "b"])


@dataclass(frozen=True)
class ManipulabilityResult:
    """The measure at one posture.

    Attributes
    ----------
    value : float
        ``d^T A T T^T A^T d`` [m^2/s^4]: variance of the COM acceleration along ``d``.
    second_moment : float
        ``value + (d^T b)^2`` [m^2/s^4]: ``E[(d^T a)^2]``.
    drift : float
        ``d^T b`` [m/s^2]: mean acceleration along ``d`` (zero torque).
    A : (2, 6) ndarray
        COM acceleration per unit torque [m/s^2/(N·m)].
    b : (2,) ndarray
        COM acceleration with zero torque [m/s^2].
    direction : (2,) ndarray
        The unit jump direction ``d``.
    tau_max : (6,) ndarray
        The torque scales (diagonal of ``T``) [N·m].
    mode : ContactMode
    """

    value: float
    second_moment: float
    drift: float
    A: np.ndarray
    b: np.ndarray
    direction: np.ndarray
    tau_max: np.ndarray
    mode: ContactMode

    @property
    def ellipse(self) -> np.ndarray:
        """``A T T^T A^T`` (2, 2) [m^2/s^4]: the dynamic manipulability (covariance) matrix."""
        at = self.A * self.tau_max
        return at @ at.T


def manipulability(
    model: RobotModel,
    q: object,
    direction: object,
    tau_max: object,
    mode: ContactMode = HIND_STANCE,
    acc_map: ca.Function | None = None,
) -> ManipulabilityResult:
    """Stochastic dynamic manipulability of the COM along ``direction`` at rest posture ``q``.

    Parameters
    ----------
    model : RobotModel
    q : (12,) array_like
        Redundant coordinates (must satisfy the body constraint and the toe contacts of
        ``mode``; nothing is checked here).
    direction : (2,) array_like
        Jump direction (normalised here).
    tau_max : float or (6,) array_like
        Torque scales ``T = diag(tau_max)`` [N·m] (joints 2-4 of F then R).
    mode : ContactMode
        Contact mode of the evaluation; default hind-toe stance.
    acc_map : casadi.Function, optional
        A prebuilt :func:`com_acceleration_map` for ``mode`` (saves rebuilding it).
    """
    d = _direction(direction)
    t = _tau_max(tau_max)
    f = acc_map if acc_map is not None else com_acceleration_map(model, mode)
    A_dm, b_dm = f(_q12(q))
    A, b = np.array(A_dm, dtype=float), np.array(b_dm, dtype=float).reshape(2)
    v = float(np.sum((d @ A * t) ** 2))
    drift = float(d @ b)
    return ManipulabilityResult(v, v + drift**2, drift, A, b, d, t, mode)


# ------------------------------------------------------------------------- double stance
def double_stance_normal_forces(model: RobotModel, q: object) -> tuple[float, float]:
    """Floor normal forces ``(N_F, N_R)`` [N] at rest with both toes on the floor (statics).

    With both toes on the floor line, moment balance about each toe gives
    ``N_F = m g (x_com - x_R) / (x_F - x_R)``, ``N_R = m g (x_F - x_com) / (x_F - x_R)``,
    independent of the torques (the horizontal forces are statically indeterminate: the
    torques can squeeze the toes together).  Both are >= 0 iff the COM is between the toes.
    """
    q = _q12(q)
    xf, xr = q[0], q[6]
    if abs(xf - xr) < 1e-9:
        raise CatjumpError("double stance with both toes at the same x: normal forces undefined")
    xc = float(np.array(model.com(q)).ravel()[0])
    w = model.mass * model.params.g
    return float(w * (xc - xr) / (xf - xr)), float(w * (xf - xc) / (xf - xr))


def holding_torques(model: RobotModel, q: object) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Minimum-norm torques (6,) [N·m] that hold ``q`` at rest in double stance, and the
    resulting world forces on the toes ``{'F': (2,), 'R': (2,)}`` [N].

    ``ddq(q, 0, tau)`` is affine in ``tau``; the least-squares solution of ``ddq = 0`` is
    exact when the posture can be held (5 degrees of freedom, 6 motors).
    """
    q = _q12(q)
    fd = model.forward_dynamics(DOUBLE_STANCE)
    z = np.zeros(12)
    ddq0, _, _ = fd(q, z, np.zeros(6))
    ddq0 = np.array(ddq0).ravel()
    cols = [np.array(fd(q, z, e)[0]).ravel() - ddq0 for e in np.eye(6)]
    tau = np.linalg.lstsq(np.array(cols).T, -ddq0, rcond=None)[0]
    _, _, lam_v = fd(q, z, tau)
    lam_v = np.array(lam_v).ravel()
    return tau, {"F": -lam_v[0:2], "R": -lam_v[2:4]}


# ------------------------------------------------------------------------- the posture
@dataclass(frozen=True)
class InitialPosture:
    """The selected crouched posture.

    Attributes
    ----------
    q : (12,) ndarray
        Redundant coordinates (both toes on the floor, rest).
    q_minimal : (9,) ndarray
        ``[x_b, y_b, th_b, th_F2..th_F4, th_R2..th_R4]`` (see ``model.coordinates``).
    measure : ManipulabilityResult
        The measure at ``q`` in the evaluation mode.
    normal_forces : (float, float)
        Double-stance floor normal forces ``(N_F, N_R)`` [N].
    com : (2,) ndarray
        Centre of mass [m].
    body_height : float
        Height of the body junction above the floor [m].
    hind_leg_slider : (4,) ndarray
        ``[psi1, l, psi2, eps]`` of the hind leg (``model.transform``).
    n_starts, n_converged : int
        Number of multi-start runs and how many ended feasible.
    start_values : tuple of float
        The objective (``value`` or ``second_moment``) reached by each feasible run.
    """

    q: np.ndarray
    q_minimal: np.ndarray
    measure: ManipulabilityResult
    normal_forces: tuple[float, float]
    com: np.ndarray
    body_height: float
    hind_leg_slider: np.ndarray
    n_starts: int
    n_converged: int
    start_values: tuple[float, ...] = ()


@dataclass(frozen=True)
class PostureConstraints:
    """The feasible set of :func:`select_initial_posture` (all lengths in m, angles in rad)."""

    joint_limits: np.ndarray
    body_height: tuple[float, float]
    com_margin: float
    clearance: float
    x_rear: float
    floor_y: float
    wall_x: float
    max_hind_length: float = math.inf
    hind_eps_zero: bool = False
    hind_leg: LegTransform | None = None

    def violations(self, model: RobotModel, q: object, tol: float = 1e-7) -> list[str]:
        """Human-readable list of the constraints that ``q`` violates by more than ``tol``."""
        q = _q12(q)
        out = []
        cb = np.array(model.Cb(q)).ravel()
        if np.max(np.abs(cb)) > tol:
            out.append(f"body constraint residual {np.max(np.abs(cb)):.2e}")
        for c, o in (("F", 0), ("R", 6)):
            if abs(q[o + 1] - self.floor_y) > tol:
                out.append(f"toe {c} not on the floor (y={q[o + 1]:.6f})")
        if abs(q[6] - self.x_rear) > tol:
            out.append(f"hind toe x={q[6]:.6f} != x_rear={self.x_rear}")
        for j, (i, (lo, hi)) in enumerate(zip((3, 4, 5, 9, 10, 11), self.joint_limits,
                                              strict=True)):
            if not lo - tol <= q[i] <= hi + tol:
                out.append(f"{JOINT_NAMES[j]}={q[i]:.4f} outside [{lo:.4f}, {hi:.4f}]")
        pts = np.array(model.points(q))
        for i in CLEARANCE_POINTS:
            if pts[1, i] < self.floor_y + self.clearance - tol:
                out.append(f"{POINT_NAMES[i]} at y={pts[1, i]:.4f} below the clearance")
        for i in WALL_POINTS:
            if pts[0, i] < self.wall_x + self.clearance - tol:
                out.append(f"{POINT_NAMES[i]} at x={pts[0, i]:.4f} closer to the wall than the "
                           f"clearance")
        xc = float(np.array(model.com(q)).ravel()[0])
        if not (q[0] + self.com_margin - tol <= xc <= q[6] - self.com_margin + tol):
            out.append(
                f"COM x={xc:.4f} not within the toes [{q[0]:.4f}, {q[6]:.4f}] with margin "
                f"{self.com_margin}"
            )
        nf, nr = double_stance_normal_forces(model, q)
        if min(nf, nr) < -tol:
            out.append(f"negative normal force (N_F={nf:.4f}, N_R={nr:.4f}) N")
        hind = float(np.hypot(*(pts[:, POINT_NAMES.index("R_joint3")] - q[6:8])))
        if hind > self.max_hind_length + tol:
            out.append(f"hind leg toe-hip length {hind:.4f} > {self.max_hind_length:.4f} m")
        if self.hind_eps_zero:
            leg = self.hind_leg or build_leg_transform(model.params.rear)
            eps = float(leg.forward(q[8:12])[3])
            if abs(eps) > tol:
                out.append(f"hind leg eps={eps:.3e} m^2 != 0")
        lo, hi = self.body_height
        for name in ("R_joint3", "F_joint3"):
            yb = float(pts[1, POINT_NAMES.index(name)]) - self.floor_y
            if not lo - tol <= yb <= hi + tol:
                out.append(f"{name} (body end) height {yb:.4f} outside [{lo}, {hi}]")
        return out


def _two_link_ik(base: np.ndarray, top: np.ndarray, l2: float, l3: float, sign: float):
    """Absolute angles (phi2, phi3) of links 2, 3 joining ``base`` to ``top``, or None."""
    v = top - base
    d2 = float(v @ v)
    cg = (d2 - l2**2 - l3**2) / (2 * l2 * l3)
    if abs(cg) > 1.0:
        return None
    t3 = sign * math.acos(cg)
    phi2 = math.atan2(v[1], v[0]) - math.atan2(l3 * math.sin(t3), l2 + l3 * math.cos(t3))
    return phi2, phi2 + t3


def _candidate_postures(
    params: RobotParams, cons: PostureConstraints, n: int, rng: np.random.Generator
) -> list[np.ndarray]:
    """Random double-stance postures (7,) in ``pinned_R`` coordinates (not yet screened).

    The hip and shoulder heights are drawn in ``body_height`` (this fixes the body pitch), the
    hip abscissa and the fore toe around the body.  Each leg is closed either by the slider
    inverse map (``eps = 0``, random branch; see :mod:`catjump_opt.model.transform`) or by a
    random link-1 angle and two-link inverse kinematics (random elbow sign).
    """
    legs = {c: build_leg_transform(params.chain(c)) for c in ("F", "R")}
    body = params.rear.l[3] + params.fore.l[3]
    reach = {c: float(sum(params.chain(c).l[:3])) for c in ("F", "R")}
    out: list[np.ndarray] = []
    for _ in range(n):
        h_hip, h_sh = (cons.floor_y + rng.uniform(*cons.body_height) for _ in range(2))
        th_b = math.pi - math.asin(max(-1.0, min(1.0, (h_sh - h_hip) / body)))
        e = np.array([math.cos(th_b), math.sin(th_b)])
        hip = np.array([cons.x_rear + rng.uniform(-reach["R"], reach["R"]), h_hip])
        shoulder = hip + body * e
        xf = shoulder[0] + rng.uniform(-reach["F"], reach["F"])
        toes = {"R": np.array([cons.x_rear, cons.floor_y]), "F": np.array([xf, cons.floor_y])}
        tops = {"R": hip, "F": shoulder}
        phi4 = {"R": th_b, "F": th_b - math.pi}
        angles = {}
        for c in ("R", "F"):
            ch = params.chain(c)
            if rng.random() < 0.5 or (c == "R" and cons.hind_eps_zero):
                p = tops[c] - toes[c]
                psi1 = math.atan2(p[1], p[0])
                try:
                    angles[c] = legs[c].inverse(
                        [psi1, float(np.hypot(*p)), math.pi + psi1 - phi4[c], 0.0],
                        branch=int(rng.choice([-1, 1])),
                    )
                except CatjumpError:
                    break
            else:
                phi1 = rng.uniform(0.0, math.pi)
                ankle = toes[c] + ch.l[0] * np.array([math.cos(phi1), math.sin(phi1)])
                ik = _two_link_ik(ankle, tops[c], ch.l[1], ch.l[2], float(rng.choice([-1, 1])))
                if ik is None:
                    break
                t2 = math.remainder(ik[0] - phi1, 2 * math.pi)
                t3 = math.remainder(ik[1] - ik[0], 2 * math.pi)
                t4 = math.remainder(phi4[c] - ik[1], 2 * math.pi)
                angles[c] = np.array([phi4[c] - t2 - t3 - t4, t2, t3, t4])
        else:
            out.append(np.concatenate([angles["R"], angles["F"][1:4]]))
    return out


def _diverse_best(ranked: list[np.ndarray], n: int, min_dist: float = 0.5) -> list[np.ndarray]:
    """The first ``n`` of ``ranked`` (best first) that differ pairwise by >= ``min_dist`` rad
    in some angle (angles compared modulo 2 pi); topped up in rank order if too few differ."""
    chosen: list[np.ndarray] = []
    for z0 in ranked:
        if len(chosen) == n:
            break
        if all(np.max(np.abs(np.remainder(z0 - c + math.pi, 2 * math.pi) - math.pi)) >= min_dist
               for c in chosen):
            chosen.append(z0)
    for z0 in ranked:
        if len(chosen) == n:
            break
        if not any(z0 is c for c in chosen):
            chosen.append(z0)
    return chosen


def select_initial_posture(
    params: RobotParams,
    env: Environment,
    direction: object,
    tau_max: object,
    joint_limits: object,
    body_height: Sequence[float] = (0.08, 0.16),
    com_margin: float = 0.01,
    clearance: float = 0.005,
    x_rear: float = 0.0,
    mode: ContactMode = HIND_STANCE,
    include_drift: bool = False,
    hind_leg_eps_zero: bool = False,
    max_hind_extension: float = 0.75,
    n_starts: int = 12,
    n_samples: int = 2000,
    seed: int = 0,
    ipopt_options: dict | None = None,
) -> InitialPosture:
    """Crouched rest posture on the floor that maximises the manipulability measure.

    Decision variables: the ``pinned_R`` coordinates ``[th_R1..th_R4, th_F2..th_F4]`` with the
    hind toe at ``(x_rear, floor_y)``.  Constraints:

    * fore toe on the floor (``y_F = floor_y``), so the robot stands on both toes;
    * joint limits on ``th_F2..th_F4, th_R2..th_R4`` (``joint_limits`` (6, 2) [rad]);
    * static balance: ``x_F + com_margin <= x_com <= x_R - com_margin`` (the fore toe is the
      one toward -x); this makes both double-stance normal forces (computed by
      :func:`double_stance_normal_forces`) >= ``m g com_margin / (x_R - x_F)`` > 0;
    * every joint and the body junction at least ``clearance`` above the floor (links are
      straight segments between them, so no link goes below the floor);
    * every toe, joint and the junction at least ``clearance`` right of the wall
      (``x >= wall_x + clearance``; the posture is assumed below the roof);
    * crouched body: both body ends (hip ``R_joint3`` and shoulder ``F_joint3``) at heights
      within ``body_height`` [m] above the floor (this also bounds the body pitch);
    * crouched hind leg: toe-hip distance (the slider length ``l``) at most
      ``max_hind_extension`` times the stretched length ``l1 + l2 + l3`` (an instantaneous
      measure alone favours an almost stretched hind leg, which cannot push any further);
    * optionally (``hind_leg_eps_zero``) the hind leg on the slider manifold, ``eps_R = 0``
      (its centre of mass on the toe-hip line, as the model transformation assumes).

    The objective is ``-value`` (or ``-second_moment`` with ``include_drift``) of
    :func:`manipulability` in ``mode``.  ``n_samples`` random double-stance postures are drawn
    (:func:`_candidate_postures`), the feasible ones are ranked by the objective, and the best
    ``n_starts`` are polished by Ipopt (MUMPS, limited-memory Hessian); the best feasible
    result is returned (a multi-start local optimum, not a certified global one).

    Raises
    ------
    ConfigError
        On malformed arguments (the message names the argument).
    CatjumpError
        If no start converges to a feasible posture.
    """
    if not isinstance(mode, ContactMode):
        raise ConfigError("mode", f"expected a ContactMode, got {mode!r}")
    d = _direction(direction)
    t = _tau_max(tau_max)
    lim = _joint_limits(joint_limits)
    bh = _pair(body_height, "body_height")
    for name, v in (("com_margin", com_margin), ("clearance", clearance), ("x_rear", x_rear)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ConfigError(name, f"expected a finite number, got {v!r}")
    if com_margin < 0 or clearance < 0:
        raise ConfigError("com_margin" if com_margin < 0 else "clearance", "must be >= 0")
    for name, v in (("n_starts", n_starts), ("n_samples", n_samples)):
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ConfigError(name, f"expected an integer >= 1, got {v!r}")
    if not (isinstance(max_hind_extension, (int, float)) and 0 < max_hind_extension <= 1):
        raise ConfigError("max_hind_extension", f"expected a number in (0, 1], got "
                          f"{max_hind_extension!r}")
    cons = PostureConstraints(lim, bh, float(com_margin), float(clearance), float(x_rear),
                              env.floor_y, env.wall_x,
                              float(max_hind_extension) * float(sum(params.rear.l[:3])),
                              bool(hind_leg_eps_zero), build_leg_transform(params.rear))
    if x_rear <= env.wall_x + clearance:
        raise ConfigError("x_rear", f"hind toe x={x_rear} m must be right of the wall "
                          f"(wall_x={env.wall_x} m) by more than the clearance")
    model = build_robot_model(params, env)
    acc_map = com_acceleration_map(model, mode)

    z = ca.MX.sym("z", 7)
    anchor = ca.DM([x_rear, env.floor_y])
    q = pinned_to_redundant("R", z, anchor, params)
    A, b = acc_map(q)
    dA = ca.DM(d).T @ A
    value = ca.sumsqr(dA * ca.DM(t).T)
    if include_drift:
        value = value + (ca.DM(d).T @ b) ** 2
    pts = model.points(q)
    com = model.com(q)
    g_list = [
        q[1] - env.floor_y,  # fore toe on the floor
        com[0] - q[0] - com_margin,  # >= 0
        q[6] - com[0] - com_margin,  # >= 0
        pts[1, POINT_NAMES.index("R_joint3")] - env.floor_y,  # hip in body_height
        pts[1, POINT_NAMES.index("F_joint3")] - env.floor_y,  # shoulder in body_height
    ]
    g_list += [pts[1, i] - env.floor_y - clearance for i in CLEARANCE_POINTS]
    g_list += [pts[0, i] - env.wall_x - clearance for i in WALL_POINTS]
    hip_vec = pts[:, POINT_NAMES.index("R_joint3")] - pts[:, POINT_NAMES.index("R_toe")]
    g_list.append(cons.max_hind_length**2 - ca.sumsqr(hip_vec))  # >= 0
    if hind_leg_eps_zero:
        g_list.append(slider_coordinates(q[8:12], params.rear)[3])
    g = ca.vertcat(*g_list)
    n_cl = len(CLEARANCE_POINTS) + len(WALL_POINTS)
    lbg = [0.0, 0.0, 0.0, bh[0], bh[0]] + [0.0] * n_cl
    ubg = [0.0, ca.inf, ca.inf, bh[1], bh[1]] + [ca.inf] * n_cl
    lbg, ubg = lbg + [0.0], ubg + [ca.inf]
    if hind_leg_eps_zero:
        lbg, ubg = lbg + [0.0], ubg + [0.0]
    lbz = [-ca.inf, lim[3, 0], lim[4, 0], lim[5, 0], lim[0, 0], lim[1, 0], lim[2, 0]]
    ubz = [ca.inf, lim[3, 1], lim[4, 1], lim[5, 1], lim[0, 1], lim[1, 1], lim[2, 1]]
    opts = {
        "ipopt.print_level": 0,
        "print_time": False,
        "ipopt.linear_solver": "mumps",
        "ipopt.hessian_approximation": "limited-memory",
        "ipopt.max_iter": 300,
        "ipopt.tol": 1e-9,
        "ipopt.sb": "yes",
    }
    opts.update(ipopt_options or {})
    # sample many postures, screen them, and polish the best ones with Ipopt
    f_val = ca.Function("value", [z], [value])
    to_q = ca.Function("to_q", [z], [q])
    pool = []
    for z0 in _candidate_postures(params, cons, n_samples, np.random.default_rng(seed)):
        if not cons.violations(model, np.array(to_q(z0)).ravel(), tol=1e-9):
            pool.append((float(f_val(z0)), z0))
    if not pool:
        raise CatjumpError(
            f"none of {n_samples} sampled postures satisfies the constraints (joint_limits, "
            f"body_height={bh}, com_margin={com_margin}, clearance={clearance}); widen them or "
            f"raise n_samples"
        )
    pool.sort(key=lambda t: -t[0])
    starts = _diverse_best([z0 for _, z0 in pool], n_starts)
    scale = 1.0 / max(pool[0][0], 1e-6)  # objective O(1)
    solver = ca.nlpsol("initial_posture", "ipopt", {"x": z, "f": -scale * value, "g": g}, opts)
    best: tuple[float, np.ndarray] | None = None
    n_ok = 0
    values: list[float] = []
    for z0 in starts:
        sol = solver(x0=z0, lbx=lbz, ubx=ubz, lbg=lbg, ubg=ubg)
        zs = np.array(sol["x"]).ravel()
        qs = np.array(to_q(zs)).ravel()
        if cons.violations(model, qs, tol=1e-6):
            continue
        n_ok += 1
        val = float(f_val(zs))
        values.append(val)
        if best is None or val > best[0]:
            best = (val, qs)
    if best is None:
        raise CatjumpError(
            f"no feasible crouched posture found from {len(starts)} starts; the constraints "
            f"(joint_limits, body_height={bh}, com_margin={com_margin}) may be incompatible"
        )
    qb = best[1].copy()
    # th_R1 is unbounded in the NLP: remove whole turns so that the body angle
    # th_b = th_R1+..+th_R4 lies in [0, 2 pi) (level body facing the wall: pi), from both toes'
    # absolute angles, which keeps the body constraint exact
    turns = 2 * math.pi * math.floor(float(np.sum(qb[8:12])) / (2 * math.pi))
    qb[8] -= turns
    qb[2] -= turns
    res = manipulability(model, qb, d, t, mode, acc_map=acc_map)
    qmin = _minimal_of(qb, params)
    pts = np.array(model.points(qb))
    hind = build_leg_transform(params.rear).forward(qb[8:12])
    return InitialPosture(
        q=qb,
        q_minimal=qmin,
        measure=res,
        normal_forces=double_stance_normal_forces(model, qb),
        com=np.array(model.com(qb)).ravel(),
        body_height=float(pts[1, POINT_NAMES.index("junction")] - env.floor_y),
        hind_leg_slider=hind,
        n_starts=len(starts),
        n_converged=n_ok,
        start_values=tuple(values),
    )


def _minimal_of(q: np.ndarray, params: RobotParams) -> np.ndarray:
    """Minimal coordinates (9,) of ``q``, checked by mapping back."""
    from catjump_opt.model.coordinates import redundant_to_minimal

    qm = np.array(redundant_to_minimal(q, params)).ravel()
    back = np.array(minimal_to_redundant(qm, params)).ravel()
    if np.max(np.abs(back - q)) > 1e-8:
        raise CatjumpError("minimal coordinates do not reproduce the posture")
    return qm
