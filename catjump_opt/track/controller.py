"""Run-time tracking controllers ``(t, x, mode) -> tau`` for the hybrid simulator.

* :class:`OpenLoopController`: replays the reference torques by the clock, ``tau(t)``.
* :class:`PhaseTracker`: feed-forward plus TVLQR feedback, per phase in the phase's view
  coordinates.  The phase advances when the simulator reports the next phase's contact mode
  (the event actually detected), and the phase clock restarts there.  A stance whose reference
  has ended while the toe is still pinned runs the next flight's law (the lift-off is a
  consequence of the torques).  In a mode that is neither the current nor the next phase's the
  current phase's law continues (counted in ``off_nominal_calls``), and so it does after a
  lift-off more than 30 ms before a stance's reference lift-off (``early_liftoff``: a
  perturbed toe's hop is not the planned lift-off).  Contact safeguard in a
  stance: the torque is changed by the least amount that keeps the predicted contact force
  (nominal model, :class:`ContactForce`) pushing with at least ``min_normal_force`` until
  ``release_time`` before the reference lift-off (throughout the last phase, the landing) and,
  with ``cone_fraction``, inside the cone ``|f_t| <= cone_fraction mu f_n``
  (:func:`cone_correction`).  Toe guards (:class:`ToeGuard`, :func:`phase_guards`): a toe that
  has just left its stance surface accelerates away from it (``release_accel``), and the
  landing's free toe keeps ``clearance_margin`` from the floor and the wall, and its ankle
  from the floor (a barrier on the predicted acceleration); the guard rows and the
  contact-force rows are one small QP (:func:`halfspace_correction`).  Torques saturate at
  ``±tau_max`` after the correction; saturated calls are counted.

A controller object holds the state of one run (phase index, logs): build a new one per run.
"""

from __future__ import annotations

import itertools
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
#: Feasibility tolerance of the unit-norm guard rows [N·m].
GUARD_TOL = 1e-9
#: Smallest row norm of a guard row (zero rows are scaled by this).
ROW_EPS = 1e-12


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
        M, b = view.mass_bias(q, dq, p)
        h = view.friction(ph.mode)(q, dq, p) - b
        fn = ca.Function(f"force_terms_{ph.name}", [q, dq, p],
                         [ca.densify(v) for v in (M, h, view.B(q, p), Jc, bias_com)])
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


def cone_rows(f0: np.ndarray, Bf: np.ndarray, f_min: float, mu: float | None
              ) -> tuple[np.ndarray, np.ndarray]:
    """Rows ``A`` (m, 6) and bounds ``b`` (m,) of ``A tau >= b`` for the predicted force
    ``f0 + Bf tau`` in ``{f_n >= f_min, |f_t| <= mu f_n}`` (m = 1 with ``mu=None``, else 3)."""
    C = np.array(cone_normals(mu))
    e = np.array([f_min] + ([0.0, 0.0] if mu is not None else []))
    return C @ Bf, e - C @ f0


def cone_normals(mu: float | None) -> list[list[float]]:
    """Force-space rows ``c`` of the cone set ``c . f >= e`` (floor, then both cone edges)."""
    return [[1.0, 0.0]] + ([[mu, -1.0], [mu, 1.0]] if mu is not None else [])


def halfspace_correction(A: np.ndarray, b: np.ndarray, u: np.ndarray) -> np.ndarray | None:
    """Least-norm ``du`` (6,) with ``A (u + du) >= b`` (``A`` (m, 6), ``b`` (m,)); ``None`` when
    ``u`` is feasible or no candidate is.

    Exact for a few rows: the rows are scaled to unit norm, and for every subset ``S`` of them
    the least-norm point of ``A_S (u + du) = b_S`` (Cholesky solve of the Gram matrix; rank
    deficient subsets skipped) is a candidate; the QP's solution is the cheapest feasible one
    (it is the candidate of its own active set).  Mirrored in SX by
    :func:`catjump_opt.track.compiled.halfspace_correction_sx`.
    """
    nrm = np.maximum(np.linalg.norm(A, axis=1), ROW_EPS)
    An, r = A / nrm[:, None], (A @ u - b) / nrm
    if np.all(r >= -GUARD_TOL):
        return None
    best, d_best = math.inf, None
    m = A.shape[0]
    for k in range(1, min(m, 6) + 1):
        for S in itertools.combinations(range(m), k):
            AS = An[list(S)]
            try:
                L = np.linalg.cholesky(AS @ AS.T)
            except np.linalg.LinAlgError:
                continue
            lam = np.linalg.solve(L.T, np.linalg.solve(L, -r[list(S)]))
            d = AS.T @ lam
            cost = float(d @ d)
            if np.all(An @ d + r >= -GUARD_TOL) and cost < best:
                best, d_best = cost, d
    return d_best


@dataclass(frozen=True)
class ToeGuard:
    """A one-sided condition on a toe's predicted acceleration, affine in the torque.

    With ``p, v, a = a0 + A tau`` the toe's position, velocity and acceleration [m, m/s,
    m/s²] and ``n`` a unit normal: ``rate = None`` asks ``n.a >= accel`` (a released toe
    accelerates away from the surface it left); otherwise the exponential barrier
    ``n.a + 2 rate n.v + rate² (n.p - offset - margin) >= 0`` keeps ``n.p >= offset + margin``
    (clearance of a swing toe from a surface plane ``n.p = offset``).  ``point``: ``"toe"``
    or ``"ankle"`` (the chain's first joint above the toe, see :func:`toe_motion_sx`).
    """

    chain: str
    normal: tuple[float, float]
    offset: float = 0.0
    margin: float = 0.0
    rate: float | None = None
    accel: float = 0.0
    point: str = "toe"

    def row(self, pos, vel, a0, A):
        """``(a (6,), b)`` of ``a . tau >= b`` (numpy arrays; the SX twin is
        ``track.compiled._guard_row_sx``)."""
        n = np.asarray(self.normal, dtype=float)
        if self.rate is None:
            return n @ A, self.accel - float(n @ a0)
        h = float(n @ pos) - self.offset - self.margin
        return n @ A, -(float(n @ a0) + 2.0 * self.rate * float(n @ vel) + self.rate ** 2 * h)


def toe_motion_sx(view, mode, chain: str, qv, dqv, p, point: str = "toe"):
    """SX ``(pos (2), vel (2), a0 (2), A (2, 6))`` of a point of chain ``chain`` in a view
    (``point``: ``"toe"``, or ``"ankle"``, the chain's joint 1, robot point ``{chain}_joint1``):
    its acceleration is ``a0 + A tau`` with ``ddq_v = M⁻¹ (B tau + Q_fric - C dq - G)``
    (nominal model, symbolic Cholesky)."""
    from catjump_opt.model.robot import CHAIN_OFFSET, robot_kinematics
    from catjump_opt.sim.fast_dynamics import chol, chol_solve

    q = view.to_redundant(qv, p)
    if point == "toe":
        o = CHAIN_OFFSET[chain]
        pos = q[o: o + 2]
    elif point == "ankle":
        pos = robot_kinematics(q, view.params)[chain].joints[1]
    else:
        raise ConfigError("point", f"expected 'toe' or 'ankle', got {point!r}")
    J = ca.jacobian(pos, qv)
    vel = ca.mtimes(J, dqv)
    M, b = view.mass_bias(qv, dqv, p)
    h = view.friction(mode)(qv, dqv, p) - b
    sol = chol_solve(chol(M), ca.horzcat(h, view.B(qv, p)))
    a0 = ca.mtimes(J, sol[:, 0]) + ca.jtimes(vel, qv, dqv)
    return pos, vel, a0, ca.mtimes(J, sol[:, 1:])


class ToeMotion:
    """Numeric :func:`toe_motion_sx` of one phase's view: ``(x_v, p) -> (pos, vel, a0, A)``."""

    def __init__(self, ph: PhaseReference, chain: str, point: str = "toe"):
        view = ph.view
        q, dq = ca.SX.sym("q", view.n), ca.SX.sym("dq", view.n)
        p = ca.SX.sym("p", view.n_params)
        out = toe_motion_sx(view, ph.mode, chain, q, dq, p, point)
        self.fn = ca.Function(f"{point}_{chain}_{ph.name}", [q, dq, p], list(out))
        self.n = view.n

    def __call__(self, xv: np.ndarray, p: np.ndarray):
        pos, vel, a0, A = self.fn(xv[: self.n], xv[self.n:], p)
        return (np.array(pos).ravel(), np.array(vel).ravel(), np.array(a0).ravel(),
                np.array(A))


def phase_guards(reference: Reference, i: int, options: TrackerOptions
                 ) -> tuple[ToeGuard, ...]:
    """The toe guards of phase ``i`` (see ``TrackerOptions``): in a flight that follows a
    stance, the released toe accelerates away from its surface (``release_accel``, during
    ``release_guard_time``); in the landing (the last phase, a stance), the free toe keeps
    ``clearance_margin`` from the floor and the wall planes (barrier rate
    ``clearance_rate``; and its ankle from the floor)."""
    phases = reference.phases
    ph = phases[i]
    if ph.is_flight:
        if options.release_accel is None or i == 0 or phases[i - 1].is_flight:
            return ()
        chain, surface = phases[i - 1].mode.contacts[0]
        return (ToeGuard(chain, surface_normal(surface), accel=options.release_accel),)
    if options.clearance_margin is None or i != len(phases) - 1:
        return ()
    free = "R" if ph.view.pinned == "F" else "F"
    env = reference.env
    return tuple(ToeGuard(free, surface_normal(sf), off, options.clearance_margin,
                          options.clearance_rate, point=pt)
                 for pt, sf, off in (("toe", "floor", env.floor_y), ("toe", "wall", env.wall_x),
                                     ("ankle", "floor", env.floor_y)))


def relaxed_bound(b: float, slack_ref: float) -> float:
    """A guard's bound ``b`` relaxed by the reference's own violation: ``slack_ref`` is
    ``a(x_ref) . u_ref - b(x_ref)`` (negative where the reference does not meet the guard)."""
    return b + min(slack_ref, 0.0)


def guard_motions(ph: PhaseReference, guards: tuple[ToeGuard, ...]) -> dict:
    """``{(chain, point): ToeMotion}`` of the points the guards of ``ph`` watch."""
    return {(g.chain, g.point): ToeMotion(ph, g.chain, g.point) for g in guards}


def guard_active(options: TrackerOptions, ph: PhaseReference, s: float) -> bool:
    """Whether the toe guards of ``ph`` act at phase time ``s`` [s]."""
    return not ph.is_flight or s < options.release_guard_time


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
    release_accel : float or None
        Release guard [m/s²]: during the first ``release_guard_time`` [s] of a flight that
        follows a stance, the torque is changed by the least amount that makes the released
        toe's predicted acceleration along its surface's normal at least this (it leaves the
        surface instead of coming back into a contact paradox); ``None``: off.
    clearance_margin : float or None
        Clearance guard [m] in the landing (the last phase): the free toe's distance to the
        floor and wall planes, and its ankle's (joint 1) to the floor, are kept >= this by
        the barrier
        ``ddh + 2 r dh + r² (h - margin) >= 0``, ``r = clearance_rate`` [1/s], solved together
        with the contact safeguard (one QP, :func:`halfspace_correction`); ``None``: off.
    early_liftoff : float or None
        A lift-off more than this before the stance's reference lift-off [s] is taken for a
        hop of a perturbed toe, not for the planned lift-off: until the toe is back on its
        surface (or the contact of a later phase is made) the stance's law continues
        (off-nominal calls; past the stance's reference end the next flight's law, on the
        stance's clock) instead of the next flight's law starting its clock there
        (:func:`next_phase`).  ``None``: every lift-off switches.  A window, not a fraction:
        a perturbed kick (30 ms) leaves the wall a few ms early for real.
    """

    feedback: bool = True
    min_normal_force: float | None = 1.0
    release_time: float = 0.01
    cone_fraction: float | None = None
    cone_release_time: float = 0.0
    release_accel: float | None = 5.0
    release_guard_time: float = 0.02
    clearance_margin: float | None = 0.01
    clearance_rate: float = 150.0
    early_liftoff: float | None = 0.03

    def __post_init__(self) -> None:
        f = self.min_normal_force
        if f is not None and not (_is_number(f) and math.isfinite(f) and f >= 0):
            raise ConfigError("tracker.min_normal_force",
                              f"must be a finite number >= 0 N or None, got {f!r}")
        for k in ("release_accel", "clearance_margin"):
            v = getattr(self, k)
            if v is not None and not (_is_number(v) and math.isfinite(v) and v >= 0):
                raise ConfigError(f"tracker.{k}", f"must be a finite number >= 0 or None, "
                                  f"got {v!r}")
        v = self.clearance_rate
        if not (_is_number(v) and math.isfinite(v) and v > 0):
            raise ConfigError("tracker.clearance_rate", f"must be a finite number > 0 1/s, "
                              f"got {v!r}")
        for k in ("release_time", "cone_release_time", "release_guard_time"):
            r = getattr(self, k)
            if not (_is_number(r) and math.isfinite(r) and r >= 0):
                raise ConfigError(f"tracker.{k}", f"must be a finite number >= 0 s, got {r!r}")
        e = self.early_liftoff
        if e is not None and not (_is_number(e) and math.isfinite(e) and e >= 0):
            raise ConfigError("tracker.early_liftoff", f"must be a finite number >= 0 s or "
                              f"None, got {e!r}")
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


def next_phase(options: TrackerOptions, phases, idx: int, mode: str, s: float,
               hopping: bool = False) -> tuple[int | None, bool]:
    """``(phase, hopping)``: the phase the tracker switches to when the simulator reports
    contact ``mode`` at phase time ``s`` [s] of phase ``idx`` (``None``: no switch, the current
    law continues), and whether the robot is in a hop.

    The next phase or the one after it (a skipped flight) whose contact mode is ``mode``,
    except that a stance's lift-off into the next flight more than ``options.early_liftoff``
    before the stance's reference duration is a hop (see :class:`TrackerOptions`): no switch
    until the toe is back on its surface or another phase's contact is made, however long
    the flight lasts (``hopping`` carries that from call to call).
    """
    if mode == phases[idx].label:
        return None, False
    for j in (idx + 1, idx + 2):
        if j < len(phases) and phases[j].label == mode:
            early = options.early_liftoff
            if (early is not None and j == idx + 1 and phases[j].is_flight
                    and not phases[idx].is_flight
                    and (hopping or s < phases[idx].duration - early)):
                return None, True
            return j, False
    return None, hopping


def advance_phase(tracker, t: float, mode: str) -> bool:
    """Advance a tracker's phase on the contact ``mode`` the simulator reports at ``t`` [s];
    returns whether the call is off-nominal (no switch, ``mode`` not the current phase's).

    ``tracker`` holds the phase state both trackers share: ``ref``, ``opts``, ``idx``,
    ``t_switch`` (``None`` before the first call), ``hopping`` and ``switch_times``; the
    switch is :func:`next_phase`'s, and the new phase's clock starts at ``t``.
    """
    phases = tracker.ref.phases
    if tracker.t_switch is None:
        tracker.t_switch = t
    j, tracker.hopping = next_phase(tracker.opts, phases, tracker.idx, mode,
                                    t - tracker.t_switch, tracker.hopping)
    if mode == phases[tracker.idx].label:
        return False
    if j is None:
        return True
    tracker.idx = j
    tracker.t_switch = t
    tracker.switch_times.append((phases[j].name, t))
    return False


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
        self.guards = [phase_guards(reference, i, self.opts) for i in range(len(reference.phases))]
        self.motion = [guard_motions(p, g) for p, g in zip(reference.phases, self.guards,
                                                            strict=True)]
        self.idx = 0
        self.t_switch = None
        self.hopping = False  # a lift-off taken for a hop (next_phase)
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
        if advance_phase(self, t, mode):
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
        last = i == len(phases) - 1  # the landing stance is never released
        du = self._correction(i, s, xv, p, u, last, xr, ur)
        u_base = ur  # what the logged feedback is measured from
        if du is not None:
            u = u + du
            self.safeguard_calls += 1
            if self.guards[i]:  # a guard correction is not learned by ILC (see u_fb)
                u_base = ur + du
        if np.any(np.abs(u) > self.tau_max):
            self.n_saturated += 1
            u = np.clip(u, -self.tau_max, self.tau_max)
        self.log_phase.append(i)
        self.log_k.append(k)
        self.log_dx.append(dx)
        self.log_ufb.append(u - u_base)
        return u

    def _correction(self, i: int, s: float, xv: np.ndarray, p: np.ndarray, u: np.ndarray,
                    last: bool, xr: np.ndarray, ur: np.ndarray) -> np.ndarray | None:
        """The safeguard's torque change (6,) [N·m] at phase ``i``, time ``s``, or None:
        the contact force (floor and cone, :func:`cone_correction`) alone, or together with
        the phase's toe guards in one QP (:func:`halfspace_correction`).  ``xr, ur``: the
        reference state and torque there; a guard the reference itself violates is relaxed
        by that amount (:func:`relaxed_bound`), so the nominal run is left alone."""
        ph = self.ref.phases[i]
        ff = self.force_fn[i]
        bounds = None if ff is None else self.opts.bounds(s, ph.duration, last, self.cone_mu[i])
        guards = self.guards[i] if guard_active(self.opts, ph, s) else ()
        if not guards:
            if bounds is None:
                return None
            f0, Bf = ff(xv, p)
            return cone_correction(f0 + Bf @ u, Bf, *bounds)
        motion = {key: m(xv, p) for key, m in self.motion[i].items()}
        at_ref = {key: m(xr, p) for key, m in self.motion[i].items()}
        rows = [(g.row(*motion[(g.chain, g.point)]), g.row(*at_ref[(g.chain, g.point)]))
                for g in guards]
        A = np.array([r[0][0] for r in rows])
        b = np.array([relaxed_bound(bx, float(ar @ ur) - br) for (_, bx), (ar, br) in rows])
        if bounds is not None:
            f0, Bf = ff(xv, p)
            Ac, bc = cone_rows(f0, Bf, *bounds)
            A, b = np.vstack([Ac, A]), np.r_[bc, b]
        return halfspace_correction(A, b, u)

    def phase_errors(self) -> dict[str, dict[str, np.ndarray]]:
        """Per phase: grid indices ``k``, state errors ``dx`` (M, 2n), feedback ``u_fb`` (M, 6).

        ``u_fb`` is the applied torque minus the feed-forward (feedback, safeguard and
        saturation included), except the correction of a phase with toe guards: it is
        measured from the feed-forward plus that correction, so ILC does not learn the guards
        (the guards are relaxed against the feed-forward, and learning their corrections
        ratchets them: the synthetic landing's ILC criterion rose 3x over 3 trials).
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
