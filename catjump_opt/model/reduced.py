"""Reduced 3-link models of the paper's section 3.2: standing on the hind toe, and flight.

Both models lock each 3-link leg into one rigid link and keep the body (both link-4s) as a
third rigid link.  Links, in the order used everywhere here:

* ``hind`` -- from the hind toe (proximal end) to the hip (distal end),
* ``body`` -- from the hip (proximal) to the shoulder (distal),
* ``fore`` -- from the shoulder (proximal) to the fore toe (distal).

Angle conventions (counter-clockwise positive, absolute angles from the +x axis):

* body direction hip -> shoulder: ``theta_b``;
* fore leg direction shoulder -> fore toe: ``theta_b + psi_F2``;
* hind leg direction hind toe -> hip: ``psi_H1 = theta_b - psi_H2``.

So ``psi_F2 = psi_H2 = 0`` is the fully stretched posture (both legs in line with the body),
and the stance state ``x = [psi_H1, psi_H2, psi_F2]`` (eq. 27) and the air state
``x = [psi_F2, psi_H2, theta_b]`` (eq. 33) use the same relative angles.

The momentum maps are *derived* here by a generic planar rigid-body angular-momentum
computation in CasADi (positions -> Jacobians -> ``sum J_i w_i + m_i r_i x v_i``), not typed
from the paper; ``docs/paper_controllers.md`` lists where the printed closed forms differ.

Units: kg, m, s, rad; inertias kg·m²; angular momenta kg·m²/s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from catjump_opt.errors import ConfigError
from catjump_opt.params import ChainParams, RobotParams

# --------------------------------------------------------------------------------------------
# rigid links
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RigidLink:
    """One rigid planar link.

    Attributes
    ----------
    mass : float
        Mass [kg], > 0.
    length : float
        Distance from the proximal to the distal joint [m], > 0.
    com : tuple of 2 float
        Centre of mass in the link frame [m]: along the proximal->distal axis and
        perpendicular to it (counter-clockwise side), measured from the proximal joint.
    inertia : float
        Moment of inertia about the centre of mass [kg·m²], > 0.
    """

    mass: float
    length: float
    com: tuple[float, float]
    inertia: float

    def __post_init__(self) -> None:
        for name in ("mass", "length", "inertia"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise ConfigError(f"link.{name}", f"must be a finite number > 0, got {v!r}")
        com = tuple(float(c) for c in self.com)
        if len(com) != 2 or not all(math.isfinite(c) for c in com):
            raise ConfigError("link.com", f"expected two finite numbers, got {self.com!r}")
        object.__setattr__(self, "com", com)

    @classmethod
    def rod(cls, mass: float, length: float, inertia: float | None = None) -> RigidLink:
        """A link with its centre of mass at mid-length (the paper's assumption).

        ``inertia`` defaults to the slender-rod value ``m l² / 12``.
        """
        J = mass * length**2 / 12.0 if inertia is None else inertia
        return cls(mass=mass, length=length, com=(length / 2.0, 0.0), inertia=J)

    def reversed(self) -> RigidLink:
        """The same body described from its distal joint (proximal and distal swapped)."""
        return RigidLink(self.mass, self.length, (self.length - self.com[0], -self.com[1]),
                         self.inertia)


def _rot(phi: float) -> np.ndarray:
    c, s = math.cos(phi), math.sin(phi)
    return np.array([[c, -s], [s, c]])


def locked_leg(chain: ChainParams, theta2: float, theta3: float) -> RigidLink:
    """Lock links 1..3 of a chain into one rigid link from the toe to the hip/shoulder.

    Parameters
    ----------
    chain : ChainParams
        The chain (paper Table 2 layout: links 1..4 from the toe).
    theta2, theta3 : float
        Locked relative joint angles [rad] of joints 2 and 3 (paper Fig. 3 convention:
        link ``i`` points at ``theta_1 + ... + theta_i``; link ``i``'s centre lies at
        ``a[i]`` along it).

    Returns
    -------
    RigidLink
        Proximal end at the toe, distal end at the end of link 3 (the hip or shoulder joint);
        mass ``m1+m2+m3``, inertia about the combined centre of mass (parallel axis).
    """
    rel = (0.0, float(theta2), float(theta3))
    phi = 0.0
    joint = np.zeros(2)
    masses, coms, inertias = [], [], []
    for i in range(3):
        phi += rel[i]
        e = np.array([math.cos(phi), math.sin(phi)])
        masses.append(chain.m[i])
        coms.append(joint + chain.a[i] * e)
        inertias.append(chain.J[i])  # type: ignore[index]
        joint = joint + chain.l[i] * e
    m = float(sum(masses))
    c = sum(mi * ci for mi, ci in zip(masses, coms, strict=True)) / m
    J = float(sum(Ji + mi * float(np.dot(ci - c, ci - c))
                  for mi, ci, Ji in zip(masses, coms, inertias, strict=True)))
    length = float(np.linalg.norm(joint))
    if length < 1e-9:
        raise ConfigError("posture", "locked leg has zero toe-to-joint length")
    # express the centre of mass in the frame whose x axis points toe -> joint
    axis = math.atan2(joint[1], joint[0])
    c_local = _rot(-axis) @ c
    return RigidLink(m, length, (float(c_local[0]), float(c_local[1])), J)


def body_link(robot: RobotParams) -> RigidLink:
    """The body as one rigid link from the hip to the shoulder: rear link 4 then fore link 4.

    Rear link 4 runs from the hip to the body junction (centre at ``a_R4`` from the hip), fore
    link 4 from the junction back to the shoulder (centre at ``a_F4`` from the shoulder).
    """
    r, f = robot.rear, robot.fore
    length = r.l[3] + f.l[3]
    m = r.m[3] + f.m[3]
    x_r, x_f = r.a[3], length - f.a[3]
    c = (r.m[3] * x_r + f.m[3] * x_f) / m
    J = r.J[3] + f.J[3] + r.m[3] * (x_r - c) ** 2 + f.m[3] * (x_f - c) ** 2  # type: ignore[index]
    return RigidLink(m, length, (c, 0.0), float(J))


@dataclass(frozen=True)
class LegPosture:
    """Locked joint angles (joints 2 and 3) of both legs [rad] for the reduced models.

    The defaults fold each leg into a shallow zig-zag (``theta2 = 0.6``, ``theta3 = -0.6``),
    a crouched-but-long leg; any posture with a non-zero toe-to-hip length is accepted.
    """

    fore_theta2: float = 0.6
    fore_theta3: float = -0.6
    rear_theta2: float = 0.6
    rear_theta3: float = -0.6


@dataclass(frozen=True)
class ThreeLinks:
    """The three rigid links of the reduced models (hind, body, fore), see module doc."""

    hind: RigidLink
    body: RigidLink
    fore: RigidLink

    @classmethod
    def from_robot(cls, robot: RobotParams | None = None,
                   posture: LegPosture | None = None) -> ThreeLinks:
        """Lock the legs of ``robot`` (default Table 2) in ``posture`` (default LegPosture())."""
        robot = robot or RobotParams()
        posture = posture or LegPosture()
        hind = locked_leg(robot.rear, posture.rear_theta2, posture.rear_theta3)
        fore = locked_leg(robot.fore, posture.fore_theta2, posture.fore_theta3).reversed()
        return cls(hind=hind, body=body_link(robot), fore=fore)

    @property
    def mass(self) -> float:
        """Total mass [kg]."""
        return self.hind.mass + self.body.mass + self.fore.mass


# --------------------------------------------------------------------------------------------
# generic planar momentum derivation
# --------------------------------------------------------------------------------------------


def _e(phi: ca.SX) -> ca.SX:
    return ca.vertcat(ca.cos(phi), ca.sin(phi))


def _R(phi: ca.SX, v: tuple[float, float]) -> ca.SX:
    c, s = ca.cos(phi), ca.sin(phi)
    return ca.vertcat(c * v[0] - s * v[1], s * v[0] + c * v[1])


def _cross(a: ca.SX, b: ca.SX) -> ca.SX:
    return a[0] * b[1] - a[1] * b[0]


def _link_geometry(links: ThreeLinks, toe: ca.SX, phi_h: ca.SX, phi_b: ca.SX, phi_f: ca.SX):
    """COM positions of hind, body, fore for a hind toe at ``toe`` and absolute angles."""
    hip = toe + links.hind.length * _e(phi_h)
    shoulder = hip + links.body.length * _e(phi_b)
    return [
        toe + _R(phi_h, links.hind.com),
        hip + _R(phi_b, links.body.com),
        shoulder + _R(phi_f, links.fore.com),
    ], [phi_h, phi_b, phi_f]


def _momentum(links: ThreeLinks, q: ca.SX, qd: ca.SX, coms, phis, about: ca.SX) -> ca.SX:
    masses = [links.hind.mass, links.body.mass, links.fore.mass]
    inertias = [links.hind.inertia, links.body.inertia, links.fore.inertia]
    L = 0
    for m, J, r, phi in zip(masses, inertias, coms, phis, strict=True):
        v = ca.jtimes(r, q, qd)
        w = ca.jtimes(phi, q, qd)
        L += J * w + m * _cross(r - about, v)
    return L


# --------------------------------------------------------------------------------------------
# stance model (eq. 27-30)
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class StanceModel:
    """3-link model pinned at the hind toe, state ``x = [x_p, x_a1, x_a2] = [psi_H1, psi_H2,
    psi_F2]`` [rad] (eq. 27).

    The angular momentum about the toe is ``L = H(x) · xdot`` with ``H = [H_p, H_a1, H_a2]``
    [kg·m²] and it changes only through gravity: ``dL/dt = -G(x)`` with
    ``G(x) = g · sum_i m_i x_i`` [N·m], the moment of the weights about the toe (``x_i`` the
    horizontal centre-of-mass offsets from the toe).  This is eq. 28 ``L = L0 - ∫G dt``; the
    printed eq. 30 ``dL/dt = G`` has the opposite sign.

    Build with :meth:`from_links` or :meth:`from_robot`.

    Attributes
    ----------
    links : ThreeLinks
    g : float
        Gravity [m/s²].
    H : casadi.Function
        ``x (3,) -> H (1x3)`` momentum row [kg·m²].
    G : casadi.Function
        ``x (3,) -> G`` gravity moment [N·m].
    """

    links: ThreeLinks
    g: float
    H: ca.Function
    G: ca.Function

    @classmethod
    def from_links(cls, links: ThreeLinks, g: float = 9.81) -> StanceModel:
        x = ca.SX.sym("x", 3)
        xd = ca.SX.sym("xd", 3)
        phi_h = x[0]
        phi_b = x[0] + x[1]
        phi_f = x[0] + x[1] + x[2]
        coms, phis = _link_geometry(links, ca.SX.zeros(2), phi_h, phi_b, phi_f)
        L = _momentum(links, x, xd, coms, phis, ca.SX.zeros(2))
        H = ca.simplify(ca.jacobian(L, xd))
        masses = [links.hind.mass, links.body.mass, links.fore.mass]
        G = g * sum(m * r[0] for m, r in zip(masses, coms, strict=True))
        return cls(links=links, g=float(g), H=ca.Function("H_stance", [x], [H]),
                   G=ca.Function("G_stance", [x], [G]))

    @classmethod
    def from_robot(cls, robot: RobotParams | None = None,
                   posture: LegPosture | None = None) -> StanceModel:
        robot = robot or RobotParams()
        return cls.from_links(ThreeLinks.from_robot(robot, posture), robot.g)

    def momentum_row(self, x: np.ndarray) -> np.ndarray:
        """``[H_p, H_a1, H_a2](x)`` [kg·m²], shape (3,)."""
        return np.asarray(self.H(np.asarray(x, float))).ravel()

    def gravity_moment(self, x: np.ndarray) -> float:
        """``G(x)`` [N·m]; ``dL/dt = -G``."""
        return float(self.G(np.asarray(x, float)))

    def J_a(self, x: np.ndarray) -> np.ndarray:
        """Row ``J_a = [-H_a1/H_p, -H_a2/H_p]`` of eq. 32, shape (2,)."""
        H = self.momentum_row(x)
        return -H[1:] / H[0]

    def rhs(self, x: np.ndarray, L: float, u: np.ndarray) -> tuple[np.ndarray, float]:
        """Velocity-input dynamics eq. 29-30.

        Parameters
        ----------
        x : (3,) state [rad]; L : angular momentum about the toe [kg·m²/s];
        u : (2,) actuated-joint velocities ``[xdot_a1, xdot_a2]`` [rad/s].

        Returns
        -------
        xdot : (3,) [rad/s]; Ldot : float [N·m]
        """
        H = self.momentum_row(x)
        u = np.asarray(u, float)
        xp_dot = (L - H[1] * u[0] - H[2] * u[1]) / H[0]
        return np.array([xp_dot, u[0], u[1]]), -self.gravity_moment(x)

    def com(self, x: np.ndarray) -> np.ndarray:
        """Whole-body centre of mass relative to the toe [m], shape (2,)."""
        pts = self.points(x)
        lk = self.links
        out = np.zeros(2)
        for link, p0, phi in ((lk.hind, pts[0], x[0]), (lk.body, pts[1], x[0] + x[1]),
                              (lk.fore, pts[2], x[0] + x[1] + x[2])):
            out += link.mass * (p0 + _rot(phi) @ np.asarray(link.com))
        return out / lk.mass

    def points(self, x: np.ndarray) -> np.ndarray:
        """Toe, hip, shoulder and fore-toe positions relative to the hind toe [m], (4, 2)."""
        x = np.asarray(x, float)
        phis = (x[0], x[0] + x[1], x[0] + x[1] + x[2])
        lens = (self.links.hind.length, self.links.body.length, self.links.fore.length)
        pts = [np.zeros(2)]
        for phi, ln in zip(phis, lens, strict=True):
            pts.append(pts[-1] + ln * np.array([math.cos(phi), math.sin(phi)]))
        return np.array(pts)


# --------------------------------------------------------------------------------------------
# air model (eq. 33-38)
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class AirConstants:
    """The six constants of eq. 36-38 [kg·m²].

    ``H_aF = h_F + h_1 cos psi_F2 + h_3 cos(psi_F2 + psi_H2)``,
    ``H_aH = h_H - h_2 cos psi_H2 - h_3 cos(psi_F2 + psi_H2)``,
    ``H_aB = h_B + 2 h_1 cos psi_F2 + 2 h_2 cos psi_H2 + 2 h_3 cos(psi_F2 + psi_H2)``.
    """

    h_F: float
    h_B: float
    h_H: float
    h_1: float
    h_2: float
    h_3: float

    @classmethod
    def table1(cls) -> AirConstants:
        """Paper Table 1, read in kg·m² (printed unit "[m²g]")."""
        return cls(h_F=0.011, h_B=0.037, h_H=-0.004, h_1=0.011, h_2=0.011, h_3=0.004)

    @classmethod
    def from_links(cls, links: ThreeLinks) -> AirConstants:
        """Constants of the derived model; only valid for centres of mass on the link axes.

        Raises
        ------
        ConfigError
            If a link's centre of mass is off its axis (the H's then also contain sines).
        """
        for name in ("hind", "body", "fore"):
            if abs(getattr(links, name).com[1]) > 1e-12:
                raise ConfigError(f"links.{name}.com",
                                  "off-axis centre of mass: H has sine terms, no Table-1 form")
        H = AirModel.from_links(links).H

        def h(pf: float, ph: float) -> np.ndarray:
            return np.asarray(H(np.array([pf, ph]))).ravel()

        half = math.pi / 2
        b = h(0.0, half)  # C1 = 1, C2 = 0, C3 = 0
        c = h(half, 0.0)  # C1 = 0, C2 = 1, C3 = 0
        d = h(half, -half)  # C1 = 0, C2 = 0, C3 = 1
        h_F, h_H = c[0], b[1]
        h_1, h_2 = b[0] - h_F, h_H - c[1]
        h_3 = d[0] - h_F
        h_B = b[2] - 2 * h_1
        return cls(h_F=float(h_F), h_B=float(h_B), h_H=float(h_H), h_1=float(h_1),
                   h_2=float(h_2), h_3=float(h_3))


@dataclass(frozen=True)
class AirModel:
    """Flight model, state ``x = [psi_F2, psi_H2, theta_b]`` [rad], input
    ``u = [psidot_F2, psidot_H2]`` [rad/s] (eq. 33-35).

    The angular momentum about the centre of mass, conserved in flight, is
    ``L = H_aF psidot_F2 + H_aH psidot_H2 + H_aB thetadot_b`` [kg·m²/s]; eq. 34 as printed
    omits the ``H_aH`` term.  Hence ``xdot = f(x) + g(x) u`` with
    ``f = [0, 0, L/H_aB]`` and ``g = [[1, 0], [0, 1], [-H_aF/H_aB, -H_aH/H_aB]]`` (eq. 35).

    Attributes
    ----------
    H : casadi.Function
        ``psi (2,) -> [H_aF, H_aH, H_aB] (1x3)`` [kg·m²].
    constants : AirConstants or None
        The eq. 36-38 constants when the model has that form.
    """

    H: ca.Function
    constants: AirConstants | None = None

    @classmethod
    def from_constants(cls, h: AirConstants) -> AirModel:
        psi = ca.SX.sym("psi", 2)
        c1, c2, c3 = ca.cos(psi[0]), ca.cos(psi[1]), ca.cos(psi[0] + psi[1])
        H = ca.horzcat(h.h_F + h.h_1 * c1 + h.h_3 * c3,
                       h.h_H - h.h_2 * c2 - h.h_3 * c3,
                       h.h_B + 2 * h.h_1 * c1 + 2 * h.h_2 * c2 + 2 * h.h_3 * c3)
        return cls(H=ca.Function("H_air", [psi], [H]), constants=h)

    @classmethod
    def table1(cls) -> AirModel:
        """The model with the paper's Table 1 constants (kg·m²)."""
        return cls.from_constants(AirConstants.table1())

    @classmethod
    def from_links(cls, links: ThreeLinks) -> AirModel:
        """Derive ``H`` from the links (free base; momentum about the moving COM)."""
        q = ca.SX.sym("q", 5)  # hind-toe x, y, psi_F2, psi_H2, theta_b
        qd = ca.SX.sym("qd", 5)
        theta_b = q[4]
        coms, phis = _link_geometry(links, q[0:2], theta_b - q[3], theta_b, theta_b + q[2])
        masses = [links.hind.mass, links.body.mass, links.fore.mass]
        c = sum(m * r for m, r in zip(masses, coms, strict=True)) / links.mass
        L = _momentum(links, q, qd, coms, phis, c)
        # L about the COM does not depend on the base velocity (checked in the tests)
        H = ca.simplify(ca.jacobian(L, qd[2:5]))
        psi = ca.SX.sym("psi", 2)
        H_psi = ca.substitute(H, ca.vertcat(q[2], q[3], q[4]), ca.vertcat(psi, 0.0))
        H_psi = ca.substitute(H_psi, q[0:2], ca.DM.zeros(2))
        return cls(H=ca.Function("H_air", [psi], [H_psi]))

    @classmethod
    def from_robot(cls, robot: RobotParams | None = None,
                   posture: LegPosture | None = None) -> AirModel:
        return cls.from_links(ThreeLinks.from_robot(robot, posture))

    def momentum_row(self, psi: np.ndarray) -> np.ndarray:
        """``[H_aF, H_aH, H_aB](psi)`` [kg·m²], shape (3,)."""
        return np.asarray(self.H(np.asarray(psi, float)[:2])).ravel()

    def f(self, x: np.ndarray, L: float) -> np.ndarray:
        """Drift ``f(x) = [0, 0, L/H_aB]`` [rad/s], shape (3,)."""
        H = self.momentum_row(x)
        return np.array([0.0, 0.0, L / H[2]])

    def g(self, x: np.ndarray) -> np.ndarray:
        """Input matrix of eq. 35, shape (3, 2)."""
        H = self.momentum_row(x)
        return np.array([[1.0, 0.0], [0.0, 1.0], [-H[0] / H[2], -H[1] / H[2]]])

    def rhs(self, x: np.ndarray, L: float, u: np.ndarray) -> np.ndarray:
        """``xdot = f(x) + g(x) u`` [rad/s], shape (3,)."""
        H = self.momentum_row(x)
        u = np.asarray(u, float)
        return np.array([u[0], u[1], (L - H[0] * u[0] - H[1] * u[1]) / H[2]])

    def dinvHB_dpsi(self, psi: np.ndarray) -> np.ndarray:
        """Gradient of ``1/H_aB`` with respect to ``psi`` [1/(kg·m²·rad)], shape (2,)."""
        p = ca.SX.sym("p", 2)
        Hb = self.H(p)[2]
        fn = ca.Function("dinv", [p], [ca.gradient(1 / Hb, p)])
        return np.asarray(fn(np.asarray(psi, float)[:2])).ravel()
