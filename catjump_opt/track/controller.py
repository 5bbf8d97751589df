"""Run-time tracking controllers ``(t, x, mode) -> tau`` for the hybrid simulator.

* :class:`OpenLoopController`: replays the reference torques by the clock, ``tau(t)``.
* :class:`PhaseTracker`: feed-forward plus TVLQR feedback, per phase in the phase's view
  coordinates.  The phase advances when the simulator reports the next phase's contact mode
  (the event actually detected), and the phase clock restarts there.  A stance whose reference
  has ended while the toe is still pinned runs the next flight's law (the lift-off is a
  consequence of the torques).  In a mode that is neither the current nor the next phase's the
  current phase's law continues (counted in ``off_nominal_calls``).  Optional contact safeguard
  in a stance: the torque is changed by the least amount that keeps the predicted normal force
  (nominal model) at least ``min_normal_force`` until ``release_time`` before the reference
  lift-off (throughout the last phase, the landing).  Torques saturate at ``±tau_max``;
  saturated calls are counted.

A controller object holds the state of one run (phase index, logs): build a new one per run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from catjump_opt.control.tvlqr import TVLQRPolicy
from catjump_opt.errors import ConfigError
from catjump_opt.model.contact import surface_normal, surface_tangent
from catjump_opt.sim.integrators import FastCall
from catjump_opt.track.reference import PhaseReference, Reference

#: Feasibility tolerance of the cone candidates, relative to ``1 + f_min`` [N].
CONE_TOL = 1e-9


@dataclass(frozen=True)
class SensorNoise:
    """Gaussian measurement noise on the state the controller sees.

    Attributes
    ----------
    std : float
        Standard deviation on positions [m, rad].
    velocity_ratio : float
        Velocities get ``std * velocity_ratio`` [m/s, rad/s].
    seed : int
    """

    std: float = 0.0
    velocity_ratio: float = 10.0
    seed: int = 0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.std) and self.std >= 0):
            raise ConfigError("noise", f"must be a finite number >= 0, got {self.std!r}")

    def generator(self):
        return np.random.default_rng([int(self.seed), 7])

    def sample(self, rng, nx: int = 24) -> np.ndarray:
        if self.std == 0.0:
            return np.zeros(nx)
        scale = np.r_[np.full(nx // 2, self.std), np.full(nx // 2, self.std * self.velocity_ratio)]
        return rng.standard_normal(nx) * scale


class OpenLoopController:
    """The reference torques replayed against the clock (phase by reference time)."""

    def __init__(self, reference: Reference):
        ts, us = [], []
        for p in reference.phases:
            ts.append(p.t_start + p.s)
            us.append(p.u)
        self.t = np.concatenate(ts)
        self.u = np.vstack(us)
        self.tau_max = reference.tau_max
        self.n_calls = 0
        self.n_saturated = 0
        self.t_last = 0.0  # time of the last call [s]

    def __call__(self, t: float, x: np.ndarray, mode: str) -> np.ndarray:
        self.n_calls += 1
        self.t_last = t
        u = np.array([np.interp(t, self.t, self.u[:, j]) for j in range(6)])
        if np.any(np.abs(u) > self.tau_max):
            self.n_saturated += 1
        return np.clip(u, -self.tau_max, self.tau_max)

    @property
    def saturation_fraction(self) -> float:
        return self.n_saturated / max(self.n_calls, 1)


class ContactForce:
    """Predicted contact force on the pinned toe of a single stance, affine in the torque.

    ``[f_n; f_t](x, tau) = f0(x) + Bf(x) tau`` in the surface frame (outward normal ``n``,
    tangent ``surface_tangent``), from Newton's law for the whole robot (nominal model),
    ``f = m (a_com + g e_y)``, with ``ddq_v = M⁻¹ (B tau + Q_fric - C dq - G)``: one SX call
    for ``M``, the bias, ``B``, the COM Jacobian and its bias, then two small numeric solves.
    """

    def __init__(self, ph: PhaseReference):
        view = ph.view
        n = view.n
        q, dq, p = ca.SX.sym("q", n), ca.SX.sym("dq", n), ca.SX.sym("p", 2)
        zero = ca.SX.zeros(n)
        bias_com = view.com_acc(q, dq, zero, p)
        a = ca.SX.sym("a", n)
        Jc = ca.jacobian(view.com_acc(q, dq, a, p), a)
        h = view.friction(ph.mode)(q, dq, p) - view.Cdq(q, dq, p) - view.G(q, p)
        fn = ca.Function(f"force_terms_{ph.name}", [q, dq, p],
                         [ca.densify(v) for v in (view.M(q, p), h, view.B(q, p), Jc, bias_com)])
        self.fast = FastCall(fn)
        self.n = n
        self.mass = view.params.mass
        self.g = np.array([0.0, view.params.g])
        surface = ph.mode.contacts[0][1]
        self.surface = surface
        #: rows: outward normal, tangent (world components)
        self.frame = np.array([surface_normal(surface), surface_tangent(surface)])

    def __call__(self, xv: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(f0 (2,) [N], Bf (2, 6) [N/(N·m)])``: normal and tangential rows."""
        n = self.n
        M, h, B, Jc, bias = self.fast(xv[:n], xv[n:], p)
        M, B, Jc = M.reshape(n, n, order="F"), B.reshape(n, 6, order="F"), \
            Jc.reshape(2, n, order="F")
        sol = np.linalg.solve(M, np.column_stack([h, B]))
        nJ = self.mass * (self.frame @ Jc)
        f0 = nJ @ sol[:, 0] + self.mass * self.frame @ (bias + self.g)
        return f0, nJ @ sol[:, 1:]


class NormalForce:
    """The normal row of :class:`ContactForce`: ``n·f(x, tau) = f0(x) + b(x)·tau``."""

    def __init__(self, ph: PhaseReference):
        self.force = ContactForce(ph)

    def __call__(self, xv: np.ndarray, p: np.ndarray) -> tuple[float, np.ndarray]:
        """``(f0 [N], b (6,) [N/(N·m)])``."""
        f0, Bf = self.force(xv, p)
        return float(f0[0]), Bf[0]


def cone_candidates(f: np.ndarray, G: np.ndarray, f_min: float, mu: float | None):
    """Candidate corrections of the predicted force ``f = (f_n, f_t)`` [N] onto the set
    ``S = {f_n >= f_min, |f_t| <= mu f_n}`` (``mu=None``: the floor only) in the metric
    ``G⁻¹``, ``G = Bf Bfᵀ``.

    Returns a list of ``(feasible, cost, w)``: moving the force by ``G w`` costs the torque
    change ``Bfᵀ w`` of squared norm ``cost``.  The candidates are ``f`` itself, its
    projections on the three boundary lines and the two vertices ``(f_min, ±mu f_min)``; the
    projection onto the convex ``S`` is the cheapest feasible one.
    """
    zero = np.zeros(2)
    fn, ft = float(f[0]), float(f[1])
    tol = CONE_TOL * (1.0 + abs(f_min))
    out = [(_inside(fn, ft, f_min, mu, tol), 0.0, zero)]
    lines = [(np.array([1.0, 0.0]), f_min)]
    if mu is not None:
        lines += [(np.array([mu, -1.0]), 0.0), (np.array([mu, 1.0]), 0.0)]
    for c, e in lines:
        cGc = float(c @ G @ c)
        if cGc <= 0.0:
            continue
        lam = (e - float(c @ f)) / cGc
        y = f + lam * (G @ c)
        out.append((_inside(float(y[0]), float(y[1]), f_min, mu, tol), lam * lam * cGc,
                    lam * c))
    if mu is not None:
        det = float(G[0, 0] * G[1, 1] - G[0, 1] * G[1, 0])
        if det > 0.0:
            Gi = np.array([[G[1, 1], -G[0, 1]], [-G[1, 0], G[0, 0]]]) / det
            for sgn in (1.0, -1.0):
                d = np.array([f_min, sgn * mu * f_min]) - f
                w = Gi @ d
                out.append((True, float(d @ w), w))
    return out


def _inside(fn: float, ft: float, f_min: float, mu: float | None, tol: float) -> bool:
    if fn < f_min - tol:
        return False
    return mu is None or abs(ft) <= mu * fn + tol


def cone_correction(f: np.ndarray, Bf: np.ndarray, f_min: float, mu: float | None
                    ) -> np.ndarray | None:
    """Least-norm torque change ``du`` (6,) [N·m] that puts the predicted contact force
    ``f + Bf du`` (``f`` (2,) normal and tangential [N], ``Bf`` (2, 6)) into
    ``{f_n >= f_min, |f_t| <= mu f_n}``; ``None`` when ``f`` is already inside (or nothing
    feasible is reachable).

    The QP ``min |du|² s.t. f + Bf du in S`` is the projection of ``f`` onto the polygon
    ``S`` in the metric ``(Bf Bfᵀ)⁻¹`` (``du = Bfᵀ w``, the force moves by ``Bf Bfᵀ w``),
    solved exactly by comparing the candidates of :func:`cone_candidates`.
    """
    G = Bf @ Bf.T
    best, w_best = math.inf, None
    for i, (ok, cost, w) in enumerate(cone_candidates(f, G, f_min, mu)):
        if ok and i == 0:
            return None
        if ok and cost < best:
            best, w_best = cost, w
    return None if w_best is None else Bf.T @ w_best


@dataclass(frozen=True)
class TrackerOptions:
    """Options of :class:`PhaseTracker` (and of the compiled tracker).

    Attributes
    ----------
    feedback : bool
        ``False`` gives event-indexed feed-forward only.
    min_normal_force : float or None
        Contact safeguard floor [N] on the predicted normal force in a stance (``None``
        disables the safeguard, the cone included).
    release_time : float
        The safeguard stops this long before the reference lift-off [s] (never in the last
        phase, the landing).
    cone_fraction : float or None
        Friction-cone safeguard: the predicted contact force is also kept inside the cone
        ``|f_t| <= cone_fraction * mu * f_n`` (``mu`` of the stance's surface), by the
        least-norm torque change (:func:`cone_correction`); ``None``: normal force only.
    cone_release_time : float
        The cone part stops this long before the reference lift-off [s] (0: it holds until
        the lift-off, with the floor at 0 N after ``release_time``, so the force can leave
        along the inside of the cone).
    """

    feedback: bool = True
    min_normal_force: float | None = 1.0
    release_time: float = 0.01
    cone_fraction: float | None = None
    cone_release_time: float = 0.0

    def __post_init__(self) -> None:
        f = self.min_normal_force
        if f is not None and not (_is_number(f) and math.isfinite(f) and f >= 0):
            raise ConfigError("tracker.min_normal_force",
                              f"must be a finite number >= 0 N or None, got {f!r}")
        for k in ("release_time", "cone_release_time"):
            r = getattr(self, k)
            if not (_is_number(r) and math.isfinite(r) and r >= 0):
                raise ConfigError(f"tracker.{k}", f"must be a finite number >= 0 s, got {r!r}")
        c = self.cone_fraction
        if c is not None and not (_is_number(c) and 0 < c <= 1):
            raise ConfigError("tracker.cone_fraction", f"must be a number in (0, 1] or None, "
                              f"got {c!r}")

    def bounds(self, s: float, duration: float, last: bool, mu: float | None
               ) -> tuple[float, float | None] | None:
        """``(f_min [N], mu or None)`` of the safeguard at phase time ``s`` [s] of a stance of
        ``duration`` (``mu``: :meth:`cone_mu` of its surface), ``None`` when it is off.

        The floor ``min_normal_force`` holds until ``release_time`` before the reference
        lift-off, the cone until ``cone_release_time`` before it (with the floor 0 N once the
        floor is released); in the last phase both hold throughout.
        """
        if self.min_normal_force is None:
            return None
        floor_on = last or s < duration - self.release_time
        cone_on = mu is not None and (last or s < duration - self.cone_release_time)
        if not (floor_on or cone_on):
            return None
        return (float(self.min_normal_force) if floor_on else 0.0), (mu if cone_on else None)

    def cone_mu(self, mu: float) -> float | None:
        """The safeguard's friction coefficient on a surface of friction ``mu`` (or None)."""
        return None if self.cone_fraction is None else self.cone_fraction * float(mu)


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


class PhaseTracker:
    """Feed-forward + TVLQR tracking with event-driven phase switching (one run).

    Parameters
    ----------
    reference : Reference
        Its phase torques are the feed-forward (use ``Reference.with_feedforward`` for ILC).
    policy : TVLQRPolicy or None
        Gains; ``None`` means no feedback.
    options : TrackerOptions
    noise : SensorNoise or None
    """

    def __init__(self, reference: Reference, policy: TVLQRPolicy | None,
                 options: TrackerOptions | None = None, noise: SensorNoise | None = None):
        self.ref = reference
        self.policy = policy
        self.opts = options or TrackerOptions()
        self.noise = noise or SensorNoise()
        self._rng = self.noise.generator()
        self.tau_max = reference.tau_max
        self.K = [None if policy is None or not self.opts.feedback else policy.gains(p.name).K
                  for p in reference.phases]
        self.force_fn = [None if p.is_flight or self.opts.min_normal_force is None
                         else ContactForce(p) for p in reference.phases]
        self.cone_mu = [None if p.is_flight else self.opts.cone_mu(reference.env.mu(
            p.mode.contacts[0][1])) for p in reference.phases]
        self.maps = [reference.maps[p.view.name] for p in reference.phases]
        self.idx = 0
        self.t_switch = None
        self.switch_times: list[tuple[str, float]] = []
        self.n_calls = 0
        self.n_saturated = 0
        self.off_nominal_calls = 0
        self.safeguard_calls = 0
        # per-call log: phase index, grid index, state error, feedback torque
        self.log_phase: list[int] = []
        self.log_k: list[int] = []
        self.log_dx: list[np.ndarray] = []
        self.log_ufb: list[np.ndarray] = []
        self.t_last = 0.0  # time of the last call [s]

    @property
    def saturation_fraction(self) -> float:
        return self.n_saturated / max(self.n_calls, 1)

    def _advance(self, t: float, mode: str) -> None:
        phases = self.ref.phases
        if self.t_switch is None:
            self.t_switch = t
        if mode == phases[self.idx].label:
            return
        for j in (self.idx + 1, self.idx + 2):
            if j < len(phases) and phases[j].label == mode:
                self.idx = j
                self.t_switch = t
                self.switch_times.append((phases[j].name, t))
                return
        self.off_nominal_calls += 1

    def __call__(self, t: float, x: np.ndarray, mode: str) -> np.ndarray:
        self.n_calls += 1
        self.t_last = t
        self._advance(t, mode)
        phases = self.ref.phases
        i = self.idx
        s = t - self.t_switch
        ph = phases[i]
        if s > ph.duration and not ph.is_flight and i + 1 < len(phases) \
                and phases[i + 1].is_flight:
            i, s = i + 1, s - ph.duration  # stance over: the next flight's law
            ph = phases[i]
        xm = x + self.noise.sample(self._rng, x.size) if self.noise.std > 0 else x
        xv, p = self.maps[i](xm[:12], xm[12:])
        k, xr, ur = ph.at(s)
        dx = xv - xr
        ufb = -self.K[i][k] @ dx if self.K[i] is not None else np.zeros(6)
        u = ur + ufb
        ff = self.force_fn[i]
        last = i == len(phases) - 1  # the landing stance is never released
        bounds = self.opts.bounds(s, ph.duration, last, self.cone_mu[i])
        if ff is not None and bounds is not None:
            f0, Bf = ff(xv, p)
            du = cone_correction(f0 + Bf @ u, Bf, *bounds)
            if du is not None:
                u = u + du
                self.safeguard_calls += 1
        if np.any(np.abs(u) > self.tau_max):
            self.n_saturated += 1
            u = np.clip(u, -self.tau_max, self.tau_max)
        self.log_phase.append(i)
        self.log_k.append(k)
        self.log_dx.append(dx)
        self.log_ufb.append(u - ur)
        return u

    def phase_errors(self) -> dict[str, dict[str, np.ndarray]]:
        """Per phase: grid indices ``k``, state errors ``dx`` (M, 2n), feedback ``u_fb`` (M, 6).

        ``u_fb`` is the applied torque minus the feed-forward (feedback, safeguard and
        saturation included).
        """
        out = {}
        ph_idx = np.array(self.log_phase, dtype=int)
        ks = np.array(self.log_k, dtype=int)
        for i, ph in enumerate(self.ref.phases):
            sel = np.nonzero(ph_idx == i)[0]
            out[ph.name] = {
                "k": ks[sel],
                "dx": (np.array([self.log_dx[j] for j in sel]) if sel.size
                       else np.zeros((0, 2 * ph.n))),
                "u_fb": (np.array([self.log_ufb[j] for j in sel]) if sel.size
                         else np.zeros((0, 6))),
            }
        return out
