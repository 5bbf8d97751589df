"""Model transformation of a 3-link leg into a virtual slider link (paper section 3.1, eq. 22-26).

One leg is links 1-3 of a chain (toe -> ankle -> knee -> hip/shoulder); link 4 (half of the
body) sits above the hip.  The leg angles are ``q = [th1, th2, th3, th4]`` [rad]: ``th1`` is
the absolute angle of link 1 from +x (counter-clockwise), ``th2..th4`` are relative joint
angles (same convention as :mod:`catjump_opt.model.chain`).  The transformation replaces them
by the *slider-link coordinates*

``x_s = [psi1, l, psi2, eps]``

* ``psi1`` [rad]: absolute angle of the virtual linear actuator (the toe -> hip vector) from +x,
* ``l`` [m]: its length,
* ``psi2`` [rad]: relative angle between the actuator and the body,
  ``psi2 = pi + psi1 - (th1 + th2 + th3 + th4)`` (the printed eq. 22 in closed form), i.e. the
  angle of the hip -> toe direction measured from the body direction (link 4),
* ``eps`` [m^2]: ``eps = g x p`` (2-D cross product ``g_x p_y - g_y p_x``) of the leg's centre
  of mass ``g`` (links 1-3, relative to the toe) and the toe -> hip vector ``p``, both in the
  leg frame (link 1 along +x).  ``eps = 0`` puts the leg's centre of mass on the actuator line.

In the leg frame ``p = (l1 + l2 c2 + l3 c23, l2 s2 + l3 s23)`` and
``eps = xi1 s2 + xi2 s3 + xi3 s23`` with the constants of :func:`leg_xi`.

The map is a local diffeomorphism away from the stretched leg (``th2 = th3 = 0``) and the
fully folded leg (``th2 = pi, th3 = -pi``); on the manifold ``eps = 0`` these are the only
singular postures of the branch used here.  The *singularity margin* is the smallest singular
value of the dimensionless Jacobian ``D J_xs`` with ``D = diag(1, 1/L, 1, 1/L^2)``,
``L = l1 + l2 + l3``; :meth:`LegTransform.inverse` and the velocity/acceleration inverses refuse
postures whose margin is below ``LegTransform.threshold`` (default
:data:`SINGULARITY_THRESHOLD`) by raising :class:`~catjump_opt.errors.SingularityError`.

Branches: for ``eps = 0`` the zig-zag leg has ``th2`` and ``th3`` of opposite signs.  Branch
``+1`` (the paper's ``th2 > 0``, knee not inverted) is ``th2 in (0, pi)``, ``th3 in (-pi, 0)``;
branch ``-1`` is its mirror image.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from catjump_opt.errors import ConfigError, SingularityError
from catjump_opt.params import ChainParams

#: Default singularity threshold on the dimensionless margin (smallest singular value of
#: ``diag(1, 1/L, 1, 1/L^2) J_xs``).  With Table 2 legs, on the ``eps = 0`` branch, it is
#: reached at ``th2 = 6.5e-3`` rad from the stretched leg and ``2.3e-3`` rad from the fully
#: folded one; the margin peaks at 0.091 (``th2 = 0.61`` rad).  See docs/transform.md.
SINGULARITY_THRESHOLD = 1e-3

#: Where each chain's leg angles ``[th1, th2, th3, th4]`` sit in the robot's 12 coordinates.
LEG_SLICES = {"F": slice(2, 6), "R": slice(8, 12)}

#: Names of the slider-link coordinates, in order.
SLIDER_COORDS = ("psi1", "l", "psi2", "eps")


def leg_xi(c: ChainParams) -> tuple[float, float, float]:
    """Constants of ``eps = xi1 sin th2 + xi2 sin th3 + xi3 sin(th2 + th3)`` (eq. 23).

    With ``M = m1 + m2 + m3`` (links 1-3 only):

    * ``xi1 = (m1 a1 l2 + m2 l1 (l2 - a2)) / M``
    * ``xi2 = (m2 a2 l3 + m3 l2 (l3 - a3)) / M``
    * ``xi3 = (m1 a1 l3 + m2 l1 l3 + m3 l1 (l3 - a3)) / M``

    Returns
    -------
    tuple of 3 float
        ``(xi1, xi2, xi3)`` [m^2].
    """
    m1, m2, m3 = c.m[:3]
    l1, l2, l3 = c.l[:3]
    a1, a2, a3 = c.a[:3]
    mass = m1 + m2 + m3
    xi1 = (m1 * a1 * l2 + m2 * l1 * (l2 - a2)) / mass
    xi2 = (m2 * a2 * l3 + m3 * l2 * (l3 - a3)) / mass
    xi3 = (m1 * a1 * l3 + m2 * l1 * l3 + m3 * l1 * (l3 - a3)) / mass
    return (xi1, xi2, xi3)


def slider_coordinates(q: ca.SX | ca.MX, c: ChainParams) -> ca.SX | ca.MX:
    """Forward map ``q -> x_s`` as a CasADi expression (usable inside an NLP).

    Derived from the definitions (toe -> hip vector and leg centre of mass), not from the
    printed closed forms.

    Parameters
    ----------
    q : (4,) CasADi SX/MX
        Leg angles ``[th1, th2, th3, th4]`` [rad].
    c : ChainParams
        The chain whose links 1-3 form the leg.

    Returns
    -------
    (4,) CasADi expression
        ``[psi1 (rad), l (m), psi2 (rad), eps (m^2)]``.
    """
    th1, th2, th3, th4 = q[0], q[1], q[2], q[3]
    l1, l2, l3 = c.l[:3]
    a1, a2, a3 = c.a[:3]
    m1, m2, m3 = c.m[:3]
    # leg frame: link 1 along +x, toe at the origin
    phi2 = th2
    phi3 = th2 + th3
    e1 = ca.vertcat(1, 0)
    e2 = ca.vertcat(ca.cos(phi2), ca.sin(phi2))
    e3 = ca.vertcat(ca.cos(phi3), ca.sin(phi3))
    p = l1 * e1 + l2 * e2 + l3 * e3
    g = (m1 * a1 * e1 + m2 * (l1 * e1 + a2 * e2) + m3 * (l1 * e1 + l2 * e2 + a3 * e3)) / (
        m1 + m2 + m3
    )
    alpha = ca.atan2(p[1], p[0])
    psi1 = th1 + alpha
    length = ca.sqrt(p[0] ** 2 + p[1] ** 2)
    psi2 = ca.pi + psi1 - (th1 + th2 + th3 + th4)
    eps = g[0] * p[1] - g[1] * p[0]
    return ca.vertcat(psi1, length, psi2, eps)


def _as_vec4(value: object, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.shape != (4,):
        raise ConfigError(name, f"expected 4 numbers, got shape {np.shape(value)}")
    for i, v in enumerate(arr):
        if not math.isfinite(v):
            raise ConfigError(f"{name}[{i}]", f"expected a finite number, got {v}")
    return arr


@dataclass(frozen=True)
class LegTransform:
    """Numeric and CasADi forms of the model transformation of one leg.

    Build it with :func:`build_leg_transform`.  All arrays are numpy, shapes in brackets.

    Attributes
    ----------
    chain : ChainParams
        The chain whose links 1-3 form the leg.
    xi : tuple of 3 float
        ``(xi1, xi2, xi3)`` of eq. 23 [m^2].
    length_scale : float
        ``L = l1 + l2 + l3`` [m], the stretched-leg length used to make the margin
        dimensionless.
    threshold : float
        Singularity threshold on :meth:`margin`.
    forward_function : casadi.Function
        ``q (4) -> x_s (4)``.
    jacobian_function : casadi.Function
        ``q (4) -> J_xs (4x4)`` (eq. 24-25, by automatic differentiation).
    jdot_qdot_function : casadi.Function
        ``(q (4), dq (4)) -> dJ_xs/dt dq (4)``.
    """

    chain: ChainParams
    xi: tuple[float, float, float]
    length_scale: float
    threshold: float
    forward_function: ca.Function = field(repr=False)
    jacobian_function: ca.Function = field(repr=False)
    jdot_qdot_function: ca.Function = field(repr=False)

    # ------------------------------------------------------------------ forward maps
    def forward(self, q: object) -> np.ndarray:
        """Slider-link coordinates ``x_s = [psi1, l, psi2, eps]`` (4,) of leg angles ``q`` (4,)."""
        return np.asarray(self.forward_function(_as_vec4(q, "q")), dtype=float).reshape(4)

    def jacobian(self, q: object) -> np.ndarray:
        """``J_xs(q)`` (4, 4) with ``dx_s/dt = J_xs dq/dt`` (eq. 24)."""
        return np.asarray(self.jacobian_function(_as_vec4(q, "q")), dtype=float)

    def margin(self, q: object) -> float:
        """Singularity margin: smallest singular value of ``diag(1, 1/L, 1, 1/L^2) J_xs(q)``."""
        L = self.length_scale
        d = np.array([1.0, 1.0 / L, 1.0, 1.0 / L**2])
        return float(np.linalg.svd(d[:, None] * self.jacobian(q), compute_uv=False)[-1])

    def slider_velocity(self, q: object, dq: object) -> np.ndarray:
        """``dx_s/dt = J_xs(q) dq/dt`` (4,) [rad/s, m/s, rad/s, m^2/s]."""
        return self.jacobian(q) @ _as_vec4(dq, "dq")

    def slider_acceleration(self, q: object, dq: object, ddq: object) -> np.ndarray:
        """``d2x_s/dt2 = J_xs ddq + dJ_xs/dt dq`` (4,)."""
        q, dq = _as_vec4(q, "q"), _as_vec4(dq, "dq")
        jd = np.asarray(self.jdot_qdot_function(q, dq), dtype=float).reshape(4)
        return self.jacobian(q) @ _as_vec4(ddq, "ddq") + jd

    # ------------------------------------------------------------------ inverse maps
    def _checked_jacobian(self, q: np.ndarray) -> np.ndarray:
        mg = self.margin(q)
        if mg < self.threshold:
            raise SingularityError(
                f"leg posture q={np.array2string(q, precision=4)} is too close to a singular "
                f"posture (stretched or fully folded leg): margin {mg:.3e} < threshold "
                f"{self.threshold:.1e}"
            )
        return self.jacobian(q)

    def joint_velocity(self, q: object, dx_s: object) -> np.ndarray:
        """``dq/dt = J_xs(q)^-1 dx_s/dt`` (4,); raises SingularityError near a singularity."""
        q = _as_vec4(q, "q")
        return np.linalg.solve(self._checked_jacobian(q), _as_vec4(dx_s, "dx_s"))

    def joint_acceleration(self, q: object, dq: object, ddx_s: object) -> np.ndarray:
        """Eq. 26 (corrected): ``ddq = J_xs^-1 (ddx_s - dJ_xs/dt dq)`` (4,).

        ``dq`` are the joint velocities; if only ``dx_s`` is known, pass
        ``joint_velocity(q, dx_s)`` (the printed ``J_xs^-1 x`` term).
        """
        q, dq = _as_vec4(q, "q"), _as_vec4(dq, "dq")
        jac = self._checked_jacobian(q)
        jd = np.asarray(self.jdot_qdot_function(q, dq), dtype=float).reshape(4)
        return np.linalg.solve(jac, _as_vec4(ddx_s, "ddx_s") - jd)

    def _eps_branch_th3(self, th2: np.ndarray, eps: float, branch: int) -> np.ndarray:
        """Closed-form ``th3(th2)`` with ``eps(th2, th3) = eps`` on the branch (NaN if none)."""
        xi1, xi2, xi3 = self.xi
        s2, c2 = np.sin(th2), np.cos(th2)
        # eps = xi1 s2 + xi3 s2 c3 + (xi2 + xi3 c2) s3  ->  A c3 + B s3 = C
        a_, b_, c_ = xi3 * s2, xi2 + xi3 * c2, eps - xi1 * s2
        r = np.hypot(a_, b_)
        with np.errstate(invalid="ignore", divide="ignore"):
            ratio = c_ / r
        ok = np.abs(ratio) <= 1.0
        ac = np.arccos(np.clip(ratio, -1.0, 1.0))
        ph = np.arctan2(b_, a_)
        out = np.full(th2.shape, np.nan)
        lbest = np.full(th2.shape, -np.inf)
        for sgn in (1.0, -1.0):
            t3 = np.mod(ph + sgn * ac + np.pi, 2 * np.pi) - np.pi
            inb = ok & (t3 * branch < 0) & (np.abs(t3) < np.pi)
            ln = self._length(th2, t3)
            take = inb & (ln > lbest)
            out = np.where(take, t3, out)
            lbest = np.where(take, ln, lbest)
        return out

    def _length(self, th2: np.ndarray, th3: np.ndarray) -> np.ndarray:
        l1, l2, l3 = self.chain.l[:3]
        px = l1 + l2 * np.cos(th2) + l3 * np.cos(th2 + th3)
        py = l2 * np.sin(th2) + l3 * np.sin(th2 + th3)
        return np.hypot(px, py)

    def _initial_guess(self, length: float, eps: float, branch: int) -> tuple[float, float]:
        """Scan ``th2`` along the closed-form ``eps`` branch and interpolate ``l(th2) = length``."""
        th2 = branch * np.linspace(1e-4, np.pi - 1e-4, 721)
        th3 = self._eps_branch_th3(th2, eps, branch)
        f = self._length(th2, th3) - length
        good = np.isfinite(f)
        idx = np.nonzero(good[:-1] & good[1:] & (np.sign(f[:-1]) != np.sign(f[1:])))[0]
        if idx.size == 0:
            lv = self._length(th2, th3)[good]
            lo, hi = (float(lv.min()), float(lv.max())) if lv.size else (math.nan, math.nan)
            raise SingularityError(
                f"slider length l={length:.6g} m with eps={eps:.3g} m^2 is not reachable on "
                f"branch {branch:+d} (reachable l in about [{lo:.4g}, {hi:.4g}] m; the ends are "
                f"the singular fully folded and stretched legs)"
            )
        i = int(idx[0])
        w = f[i] / (f[i] - f[i + 1])
        t2 = th2[i] + w * (th2[i + 1] - th2[i])
        t3 = th3[i] + w * (th3[i + 1] - th3[i])
        return float(t2), float(t3)

    def inverse(
        self,
        x_s: object,
        branch: int = 1,
        tol: float = 1e-13,
        max_iter: int = 50,
    ) -> np.ndarray:
        """Leg angles ``q`` (4,) with ``forward(q) = x_s`` by Newton's method.

        Parameters
        ----------
        x_s : (4,) array_like
            ``[psi1 (rad), l (m), psi2 (rad), eps (m^2)]``; the model transformation uses
            ``eps = 0``.
        branch : {1, -1}
            ``+1``: ``th2 in (0, pi)``, ``th3 in (-pi, 0)`` (paper: ``th2 > 0``, knee not
            inverted); ``-1``: the mirror image.
        tol : float
            Newton stops when the residual of ``(l, eps)``, scaled by ``(L, L^2)``, is below it.
        max_iter : int
            Maximum Newton iterations.

        Returns
        -------
        (4,) ndarray
            ``[th1, th2, th3, th4]`` [rad]; ``th1`` and ``th4`` are not wrapped.

        Raises
        ------
        SingularityError
            If the target is unreachable, Newton does not converge, or the solution's
            singularity margin is below ``threshold``.
        ConfigError
            If ``x_s`` is not 4 finite numbers or ``branch`` is not +1/-1.
        """
        xs = _as_vec4(x_s, "x_s")
        if branch not in (1, -1):
            raise ConfigError("branch", f"expected +1 or -1, got {branch!r}")
        psi1, length, psi2, eps = xs
        L = self.length_scale
        if length <= 0:
            raise SingularityError(f"slider length l={length} m must be > 0")
        t2, t3 = self._initial_guess(length, eps, branch)
        scale = np.array([1.0 / L, 1.0 / L**2])
        target = np.array([length, eps])
        converged = False
        for _ in range(max_iter):
            qk = np.array([0.0, t2, t3, 0.0])
            r = (self.forward(qk)[[1, 3]] - target) * scale
            if np.max(np.abs(r)) < tol:
                converged = True
                break
            jk = self.jacobian(qk)[np.ix_([1, 3], [1, 2])] * scale[:, None]
            try:
                step = np.linalg.solve(jk, r)
            except np.linalg.LinAlgError:
                break
            t2, t3 = t2 - step[0], t3 - step[1]
        if not converged:
            raise SingularityError(
                f"Newton's method did not converge for x_s={np.array2string(xs, precision=6)} "
                f"on branch {branch:+d} (last residual {np.max(np.abs(r)):.2e})"
            )
        if not (branch * t2 > 0 and branch * t3 < 0):
            raise SingularityError(
                f"Newton's method left branch {branch:+d} (th2={t2:.4g}, th3={t3:.4g}) for "
                f"x_s={np.array2string(xs, precision=6)}; the target is too close to a singularity"
            )
        l1, l2, l3 = self.chain.l[:3]
        px = l1 + l2 * math.cos(t2) + l3 * math.cos(t2 + t3)
        py = l2 * math.sin(t2) + l3 * math.sin(t2 + t3)
        th1 = psi1 - math.atan2(py, px)
        th4 = math.pi + psi1 - psi2 - th1 - t2 - t3
        q = np.array([th1, t2, t3, th4])
        self._checked_jacobian(q)
        return q


def build_leg_transform(c: ChainParams, threshold: float = SINGULARITY_THRESHOLD) -> LegTransform:
    """Build the model transformation of the leg formed by links 1-3 of chain ``c``.

    Parameters
    ----------
    c : ChainParams
        The chain (fore or rear).
    threshold : float
        Singularity threshold on the dimensionless margin, > 0.

    Returns
    -------
    LegTransform
    """
    if not isinstance(c, ChainParams):
        raise ConfigError("chain", f"expected ChainParams, got {type(c).__name__}")
    if not (isinstance(threshold, (int, float)) and math.isfinite(threshold) and threshold > 0):
        raise ConfigError("threshold", f"expected a number > 0, got {threshold!r}")
    q = ca.SX.sym("q", 4)
    dq = ca.SX.sym("dq", 4)
    xs = slider_coordinates(q, c)
    jac = ca.jacobian(xs, q)
    jd = ca.jtimes(jac @ dq, q, dq)
    return LegTransform(
        chain=c,
        xi=leg_xi(c),
        length_scale=float(sum(c.l[:3])),
        threshold=float(threshold),
        forward_function=ca.Function("leg_slider", [q], [xs], ["q"], ["x_s"]),
        jacobian_function=ca.Function("leg_slider_jac", [q], [jac], ["q"], ["J_xs"]),
        jdot_qdot_function=ca.Function(
            "leg_slider_jdot_qdot", [q, dq], [jd], ["q", "dq"], ["Jdot_dq"]
        ),
    )
