"""LQ landing control in the air (paper eq. 39-44).

Steps: (1) the landing time ``t_f`` from the ballistic flight of the centre of mass;
(2) the time-varying change of coordinates of eq. 40,
``ξ = [ψ - ψ_f, θ_b - θ_bf - (L / H_aB(ψ_f)) (t - t_f)]``, which removes the drift of
``θ_b`` and turns eq. 35 into the time-invariant system eq. 42
``ξdot = [0, 0, L/H_aB(ψ) - L/H_aB(ψ_f)] + g(ψ) μ``, ``μ = u``;
(3) its linearisation at ``ξ = 0`` (eq. 43) and an LQ gain with prescribed degree of
stability (:mod:`catjump_opt.control.lq`).  Because ``ξ(t_f) = x(t_f) - x_f``, driving ``ξ``
to zero lands the robot in the desired posture at the landing time.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np

from catjump_opt.control.lq import LQResult, lqr
from catjump_opt.errors import CatjumpError, ConfigError
from catjump_opt.model.reduced import AirModel

PAPER_Q = (1.0, 1.0, 100.0)
PAPER_R = (0.1, 0.1)
PAPER_D = 3.0


@dataclass(frozen=True)
class Ballistic:
    """Ballistic flight of the centre of mass.

    Attributes
    ----------
    speed : float
        Initial COM speed [m/s] (paper: 3).
    angle_deg : float
        Direction above the horizontal [deg] (paper: 60).
    y0 : float
        COM height at take-off [m] (assumption, see docs).
    y_land : float
        COM height at which the flight ends [m] (default: the roof, 0.5 m).
    g : float
        Gravity [m/s²].
    """

    speed: float = 3.0
    angle_deg: float = 60.0
    y0: float = 0.2
    y_land: float = 0.5
    g: float = 9.81

    def landing_time(self) -> float:
        """Time [s] at which the COM comes *down* through ``y_land`` (the later root).

        Raises
        ------
        ConfigError
            If the apex ``y0 + vy²/(2g)`` stays below ``y_land``.
        """
        vy = self.speed * math.sin(math.radians(self.angle_deg))
        if self.g <= 0:
            raise ConfigError("ballistic.g", f"gravity must be > 0, got {self.g}")
        disc = vy**2 - 2.0 * self.g * (self.y_land - self.y0)
        if disc < 0:
            apex = self.y0 + vy**2 / (2 * self.g)
            raise ConfigError("ballistic.y_land",
                              f"landing height {self.y_land} m is above the apex {apex:.3f} m")
        t = (vy + math.sqrt(disc)) / self.g
        if t <= 0:
            raise ConfigError("ballistic.y_land", "the flight ends before it starts")
        return t

    def com(self, t: np.ndarray) -> np.ndarray:
        """COM position relative to take-off [m], shape (len(t), 2); +x along the jump."""
        t = np.asarray(t, float)
        a = math.radians(self.angle_deg)
        return np.stack([self.speed * math.cos(a) * t,
                         self.y0 + self.speed * math.sin(a) * t - 0.5 * self.g * t**2], axis=-1)


@dataclass(frozen=True)
class AirLQ:
    """Landing controller ``μ = -K ξ`` designed on the linearisation eq. 43.

    Attributes
    ----------
    model : AirModel
    x_f : (3,) ndarray
        Desired landing state ``[ψ_F2, ψ_H2, θ_b]`` [rad].
    L : float
        Conserved angular momentum about the COM [kg·m²/s].
    t_f : float
        Landing time [s].
    A : (3, 3) ndarray, B : (3, 2) ndarray
        Linearisation of eq. 42 at ``ξ = 0``.
    lq : LQResult
    """

    model: AirModel
    x_f: np.ndarray
    L: float
    t_f: float
    A: np.ndarray
    B: np.ndarray
    lq: LQResult

    @property
    def K(self) -> np.ndarray:
        """Gain (2, 3) [1/s]."""
        return self.lq.K

    @property
    def drift_rate(self) -> float:
        """``L / H_aB(ψ_f)`` [rad/s], the body rotation rate removed by eq. 40."""
        return self.L / self.model.momentum_row(self.x_f)[2]

    def xi_from_x(self, t: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Eq. 40: ``x (..., 3)`` at times ``t (...)`` [s] -> ``ξ (..., 3)`` [rad]."""
        xi = np.asarray(x, float) - self.x_f
        xi[..., 2] = xi[..., 2] - self.drift_rate * (np.asarray(t, float) - self.t_f)
        return xi

    def x_from_xi(self, t: np.ndarray, xi: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`xi_from_x`."""
        x = np.asarray(xi, float) + self.x_f
        x[..., 2] = x[..., 2] + self.drift_rate * (np.asarray(t, float) - self.t_f)
        return x

    def xi_rhs(self, xi: np.ndarray, mu: np.ndarray) -> np.ndarray:
        """Nonlinear time-invariant eq. 42 ``ξdot = f(ξ) + g(ξ) μ`` [rad/s], shape (3,)."""
        x = np.asarray(xi, float) + self.x_f
        return self.model.rhs(x, self.L, mu) - np.array([0.0, 0.0, self.drift_rate])


def design_air_lq(model: AirModel, x_f: np.ndarray, L: float, t_f: float,
                  Q: tuple[float, ...] = PAPER_Q, R: tuple[float, ...] = PAPER_R,
                  d: float = PAPER_D) -> AirLQ:
    """Linearise eq. 42 at ``ξ = 0`` and compute the LQ gain (eq. 43-44).

    Parameters
    ----------
    model : AirModel
    x_f : (3,) desired landing state [rad]
    L : conserved angular momentum [kg·m²/s]
    t_f : landing time [s], > 0
    Q : diagonal (3,) or matrix (3, 3); R : diagonal (2,) or matrix (2, 2); d : [1/s]
    """
    x_f = np.asarray(x_f, float).ravel()
    if x_f.shape != (3,) or not np.all(np.isfinite(x_f)):
        raise ConfigError("air.x_des", f"expected 3 finite angles, got {x_f}")
    if not (np.isfinite(t_f) and t_f > 0):
        raise ConfigError("air.t_f", f"landing time must be > 0 s, got {t_f}")
    H = model.momentum_row(x_f)
    if H[2] <= 0:
        raise CatjumpError(f"H_aB(ψ_f) = {H[2]} <= 0: the body inertia term is not positive")
    A = np.zeros((3, 3))
    A[2, 0:2] = L * model.dinvHB_dpsi(x_f[0:2])
    B = model.g(x_f)
    Qm = np.diag(Q) if np.ndim(Q) == 1 else np.asarray(Q, float)
    Rm = np.diag(R) if np.ndim(R) == 1 else np.asarray(R, float)
    return AirLQ(model=model, x_f=x_f, L=float(L), t_f=float(t_f), A=A, B=B,
                 lq=lqr(A, B, Qm, Rm, d))


@dataclass(frozen=True)
class AirRun:
    """One closed-loop flight on the nonlinear model.

    Attributes
    ----------
    t : (N+1,) times [s]; xi : (N+1, 3) [rad]; x : (N+1, 3) [rad];
    u : (N, 2) commanded leg velocities ``-K ξ_k + v_k`` at the start of each interval [rad/s].
    """

    t: np.ndarray
    xi: np.ndarray
    x: np.ndarray
    u: np.ndarray


@dataclass(frozen=True)
class AirSimulator:
    """Nonlinear closed loop of eq. 42 on a fixed grid, built once, run many times.

    ``ξdot = f(ξ) + g(ξ) (-K ξ + v + d(t)) + w(t)`` on ``[0, t_f]`` with fixed-step RK4
    (``substeps`` per interval) as one CasADi ``mapaccum``.  ``v`` (a learning input) is held
    constant on each of the ``n_intervals`` intervals; ``d`` is a disturbance of the leg
    velocities (it moves ``θ_b`` through the momentum balance, like any leg motion) and ``w``
    an additive disturbance of ``ξdot`` (eq. 50 as printed); both are sampled at the RK4
    stages.

    Build with :meth:`build`.
    """

    ctrl: AirLQ
    n_intervals: int
    substeps: int
    step_map: ca.Function

    @classmethod
    def build(cls, ctrl: AirLQ, n_intervals: int = 200, substeps: int = 8) -> AirSimulator:
        N, S = int(n_intervals), int(substeps)
        if N < 1 or S < 1:
            raise ConfigError("air.n_intervals", "n_intervals and substeps must be >= 1")
        dt = ctrl.t_f / N / S
        xi = ca.SX.sym("xi", 3)
        v = ca.SX.sym("v", 2)
        d = ca.SX.sym("d", 2)
        w = ca.SX.sym("w", 3)
        H = ctrl.model.H(xi[0:2] + ca.DM(ctrl.x_f[0:2]))
        mu = -ca.DM(ctrl.K) @ xi + v + d
        th = (ctrl.L - H[0] * mu[0] - H[1] * mu[1]) / H[2] - ctrl.drift_rate
        f = ca.Function("air_cl", [xi, v, d, w], [ca.vertcat(mu[0], mu[1], th) + w])
        z0 = ca.MX.sym("xi", 3)
        vk = ca.MX.sym("v", 2)
        dk = ca.MX.sym("d", 2, 3 * S)
        wk = ca.MX.sym("w", 3, 3 * S)
        z = z0
        for s in range(S):
            a, m, b = s, S + s, 2 * S + s  # stage columns: start, middle, end of substep s
            k1 = f(z, vk, dk[:, a], wk[:, a])
            k2 = f(z + dt / 2 * k1, vk, dk[:, m], wk[:, m])
            k3 = f(z + dt / 2 * k2, vk, dk[:, m], wk[:, m])
            k4 = f(z + dt * k3, vk, dk[:, b], wk[:, b])
            z = z + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        step = ca.Function("step", [z0, vk, dk, wk], [z])
        return cls(ctrl=ctrl, n_intervals=N, substeps=S, step_map=step.mapaccum(N))

    @property
    def t(self) -> np.ndarray:
        """Grid nodes ``(N+1,)`` [s]."""
        return np.linspace(0.0, self.ctrl.t_f, self.n_intervals + 1)

    def stage_times(self) -> np.ndarray:
        """Times of the RK4 stages, shape ``(N, 3 S)`` [s] (start, middle, end columns)."""
        N, S = self.n_intervals, self.substeps
        dt = self.ctrl.t_f / N / S
        off = np.concatenate([np.arange(S) + c for c in (0.0, 0.5, 1.0)]) * dt
        return self.t[:-1, None] + off[None, :]

    def _sample(self, fn: Callable[[np.ndarray], np.ndarray] | None, k: int) -> np.ndarray:
        N, S = self.n_intervals, self.substeps
        if fn is None:
            return np.zeros((k, N * 3 * S))
        vals = np.asarray(fn(self.stage_times().reshape(-1)), float).reshape(N * 3 * S, k)
        return vals.T

    def run(self, x0: np.ndarray, v: np.ndarray | None = None,
            d: Callable[[np.ndarray], np.ndarray] | None = None,
            w: Callable[[np.ndarray], np.ndarray] | None = None) -> AirRun:
        """Simulate from ``x0 (3,)`` [rad].

        Parameters
        ----------
        v : (N, 2) learning input [rad/s] or None
        d : callable ``t (k,) -> (k, 2)`` leg-velocity disturbance [rad/s] or None
        w : callable ``t (k,) -> (k, 3)`` additive disturbance of ``ξdot`` [rad/s] or None

        Raises
        ------
        CatjumpError
            If the state becomes non-finite.
        """
        N = self.n_intervals
        t = self.t
        v = np.zeros((N, 2)) if v is None else np.asarray(v, float).reshape(N, 2)
        xi0 = self.ctrl.xi_from_x(np.array(0.0), np.asarray(x0, float).copy())
        out = np.asarray(self.step_map(xi0, v.T, self._sample(d, 2), self._sample(w, 3))).T
        xis = np.vstack([xi0, out])
        if not np.all(np.isfinite(xis)):
            raise CatjumpError("air simulation diverged (non-finite state)")
        u = (-self.ctrl.K @ xis[:-1].T).T + v
        return AirRun(t=t, xi=xis, x=self.ctrl.x_from_xi(t, xis.copy()), u=u)


def simulate_air(ctrl: AirLQ, x0: np.ndarray, n_intervals: int = 200, substeps: int = 8,
                 v: np.ndarray | None = None,
                 d: Callable[[np.ndarray], np.ndarray] | None = None,
                 w: Callable[[np.ndarray], np.ndarray] | None = None) -> AirRun:
    """One-shot :meth:`AirSimulator.run` (builds the integrator each call)."""
    return AirSimulator.build(ctrl, n_intervals, substeps).run(x0, v=v, d=d, w=w)


def feasible_momentum(model: AirModel, x0: np.ndarray, x_f: np.ndarray, t_f: float) -> float:
    """The angular momentum ``L*`` [kg·m²/s] that makes the landing reachable in the linear model.

    In eq. 43 write ``b = -[H_aF, H_aH]/H_aB`` at ``ψ_f`` and ``η = ξ_θ - b·ξ_ψ``; then
    ``ηdot = A[2, 0:2] ξ_ψ`` does not depend on the input, so ``η`` can only be moved by
    holding the legs away from ``ψ_f`` (a weak effect near the stretched posture).  ``L*`` is
    the momentum for which ``η(0) = 0``, i.e. for which the free body rotation over ``t_f``
    plus the rotation caused by moving the legs from ``ψ_0`` to ``ψ_f`` equals
    ``θ_bf - θ_b0``.
    """
    x0 = np.asarray(x0, float)
    x_f = np.asarray(x_f, float)
    H = model.momentum_row(x_f)
    b = -H[:2] / H[2]
    drift = -((x0[2] - x_f[2]) - b @ (x0[:2] - x_f[:2])) / t_f
    return float(drift * H[2])


def eta(ctrl: AirLQ, xi: np.ndarray) -> np.ndarray:
    """The input-free combination ``η = ξ_θ - b·ξ_ψ`` [rad] of :func:`feasible_momentum`."""
    B = ctrl.B
    xi = np.asarray(xi, float)
    return xi[..., 2] - xi[..., 0] * B[2, 0] - xi[..., 1] * B[2, 1]
