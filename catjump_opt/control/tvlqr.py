"""Time-varying LQ tracking of a multi-phase jump, through lift-offs and impacts.

Per phase, in the phase's own view coordinates ``x = [q_v, dq_v]`` (a single-toe stance in
``pinned_c``, a flight in ``minimal``: no constraint is left), the view dynamics
``ddq_v = f(q_v, dq_v, tau)`` are linearised along the reference with CasADi Jacobians,
``A = df/dx`` (2n x 2n), ``B = df/dtau`` (2n x 6), and discretised exactly for the controller's
zero-order hold (``expm`` of ``[[A, B], [0, 0]] h``).  The discrete Riccati recursion with the
stage cost ``h (dxᵀ Q dx + duᵀ R du)``::

    K_k = (R h + Bdᵀ P_{k+1} Bd)⁻¹ Bdᵀ P_{k+1} Ad
    P_k = Q h + Adᵀ P_{k+1} (Ad - Bd K_k)

runs backward from ``P = Q_f`` at the end of the last phase through the whole sequence.  At a
phase boundary the cost-to-go is carried by the linearised transition map ``Phi``:
``P⁻ = Phiᵀ P⁺ Phi``, with ``Phi = d x⁺ / d x⁻``:

* lift-off (stance -> flight): the coordinate map ``pinned_c -> minimal`` at the reference
  anchor (positions and velocities continuous);
* touchdown (flight -> stance on toe ``c``): the perfectly inelastic, no-slip impact in minimal
  coordinates, ``dq⁺ = (I - M⁻¹Jᵀ(J M⁻¹ Jᵀ)⁻¹ J) dq⁻`` (``J`` the toe Jacobian), then the
  coordinate map into ``pinned_c`` (the new anchor is where the toe lands, so it is not a
  state of the post-impact phase).  Optionally the landing impact adds ``w Jᵀ J`` on the
  pre-impact toe position (``landing_weight``, [1/m²]).

The time shift of an impact (the saltation term) is not included: the controller switches
phase on the event the simulator detects and restarts the phase clock there.

As ``h -> 0`` the recursion is the Riccati differential equation
``-dP/dt = AᵀP + PA - PBR⁻¹BᵀP + Q`` with ``K = R⁻¹BᵀP`` (tested against closed forms).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from catjump_opt.errors import ConfigError
from catjump_opt.model.coordinates import CoordinateView, redundant_to_minimal
from catjump_opt.model.robot import CHAIN_OFFSET

# -- generic pieces ------------------------------------------------------------------------


def zoh_discretise(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation ``(Ad, Bd)`` of ``xdot = A x + B u`` over ``h`` [s].

    Parameters
    ----------
    A : (n, n), B : (n, m)
    h : float
    """
    n, m = B.shape
    E = np.zeros((n + m, n + m))
    E[:n, :n] = A
    E[:n, n:] = B
    F = expm_taylor(E * h)
    return F[:n, :n], F[:n, n:]


def expm_taylor(X: np.ndarray, order: int = 12) -> np.ndarray:
    """Matrix exponential by scaling and squaring with a Taylor polynomial.

    ``X / 2^s`` with ``||X / 2^s||_1 <= 0.5``, then ``order`` Taylor terms (truncation below
    ``0.5^13 / 13! ~ 2e-14`` relative) and ``s`` squarings.  Many times faster than
    ``scipy.linalg.expm`` on the small matrices here (tested against it).
    """
    norm = float(np.abs(X).sum(axis=0).max())
    s = max(0, int(np.ceil(np.log2(norm / 0.5)))) if norm > 0.5 else 0
    Y = X / (2.0 ** s)
    F = np.eye(X.shape[0])
    term = np.eye(X.shape[0])
    for k in range(1, order + 1):
        term = term @ Y / k
        F = F + term
    for _ in range(s):
        F = F @ F
    return F


def riccati_step(P: np.ndarray, Ad: np.ndarray, Bd: np.ndarray, Qh: np.ndarray,
                 Rh: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One backward step of the discrete Riccati recursion: ``(P_k, K_k)`` from ``P_{k+1}``.

    ``Qh, Rh`` are the stage weights already multiplied by the step.
    """
    BtP = Bd.T @ P
    K = np.linalg.solve(Rh + BtP @ Bd, BtP @ Ad)
    Pk = Qh + Ad.T @ P @ (Ad - Bd @ K)
    return 0.5 * (Pk + Pk.T), K


def tv_riccati(A: np.ndarray, B: np.ndarray, h: np.ndarray, Q: np.ndarray, R: np.ndarray,
               P_end: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Backward recursion over a grid.

    Parameters
    ----------
    A : (N, n, n), B : (N, n, m)
        Continuous-time linearisation at the grid points ``0..N-1``.
    h : (N-1,)
        Grid steps [s].
    Q : (n, n) or (N, n, n), R : (m, m)
        Stage weights (per second); a stack gives one ``Q`` per grid point.
    P_end : (n, n)
        Cost-to-go at the last grid point.

    Returns
    -------
    P : (N, n, n)
        Cost-to-go at every grid point.
    K : (N, m, n)
        Gains (``u = u_ref - K dx``); the last row repeats the one before.
    """
    N, n, _ = A.shape
    m = B.shape[2]
    P = np.zeros((N, n, n))
    K = np.zeros((N, m, n))
    P[-1] = P_end
    for k in range(N - 2, -1, -1):
        Ad, Bd = zoh_discretise(A[k], B[k], float(h[k]))
        Qk = Q[k] if Q.ndim == 3 else Q
        P[k], K[k] = riccati_step(P[k + 1], Ad, Bd, Qk * h[k], R * h[k])
    if N >= 2:
        K[-1] = K[-2]
    return P, K


# -- the robot's phases ----------------------------------------------------------------------


@dataclass(frozen=True)
class TVLQRWeights:
    """Weights of the tracking cost (per second; ``Q_f`` at the end of the last phase).

    Attributes
    ----------
    q_pos : float
        On view positions (rad or m) [1/(s·unit²)].
    q_vel : float
        On view velocities.
    r : float
        On torques [1/(s·(N·m)²)].
    qf_pos, qf_vel : float
        Terminal weights.
    landing_weight : float
        Weight [1/m²] on the pre-impact position of the landing toe (last impact).
    swing_toe_weight : float
        Stage weight [1/(s·m²)] on the position of the free (swing) toe in the landing (the
        last phase, a stance): ``Q_k = Q + w J_kᵀ J_k`` on the positions, ``J_k`` the toe's
        Jacobian at the reference (keeps the swing toe on its path near the wall and floor).
    """

    q_pos: float = 100.0
    q_vel: float = 1.0
    r: float = 1.0
    qf_pos: float = 100.0
    qf_vel: float = 1.0
    landing_weight: float = 0.0
    swing_toe_weight: float = 0.0

    def __post_init__(self) -> None:
        for k in ("q_pos", "q_vel", "qf_pos", "qf_vel", "landing_weight", "swing_toe_weight"):
            v = getattr(self, k)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v >= 0):
                raise ConfigError(f"tvlqr.{k}", f"must be a finite number >= 0, got {v!r}")
        if not (isinstance(self.r, (int, float)) and np.isfinite(self.r) and self.r > 0):
            raise ConfigError("tvlqr.r", f"must be a finite number > 0, got {self.r!r}")

    def Q(self, n: int) -> np.ndarray:
        return np.diag(np.r_[np.full(n, self.q_pos), np.full(n, self.q_vel)])

    def Qf(self, n: int) -> np.ndarray:
        return np.diag(np.r_[np.full(n, self.qf_pos), np.full(n, self.qf_vel)])

    def R(self) -> np.ndarray:
        return self.r * np.eye(6)


class Linearisation:
    """``(x (2n), tau (6), p) -> (A (2n x 2n), B (2n x 6))`` of ``xdot = [dq_v; f(x, tau)]``.

    The accelerations come from the view's forward dynamics; the Jacobians from the implicit
    residual ``r(q, dq, ddq, tau) = 0`` (SX) by the implicit-function theorem,
    ``d ddq / dy = -(dr/d ddq)⁻¹ dr/dy`` with ``dr/d ddq = M``: no symbolic inverse.
    """

    def __init__(self, view: CoordinateView, mode):
        n = view.n
        self.n = n
        self.fd = view.forward_dynamics(mode)
        res = view.implicit_dynamics(mode)
        q, dq, ddq = (ca.SX.sym(k, n) for k in ("q", "dq", "ddq"))
        tau = ca.SX.sym("tau", 6)
        p = ca.SX.sym("p", view.n_params)
        lam = ca.SX.sym("lam", res.size1_in(4))
        r = res(q, dq, ddq, tau, lam, p)
        self.jac = ca.Function(
            f"jac_{view.name}_{mode.ident}", [q, dq, ddq, tau, p],
            [ca.substitute(ca.jacobian(r, v), lam, ca.DM.zeros(lam.shape))
             for v in (q, dq, ddq, tau)], {"cse": True})
        if lam.numel():
            raise ConfigError("phases", f"view {view.name} keeps a contact constraint in mode "
                              f"{mode.label}; TVLQR needs single stances or flights")

    def __call__(self, x: np.ndarray, tau: np.ndarray, p: np.ndarray):
        n = self.n
        ddq = np.array(self.fd(x[:n], x[n:], tau, p)[0]).ravel()
        Rq, Rdq, M, Rtau = (np.array(v) for v in self.jac(x[:n], x[n:], ddq, tau, p))
        A = np.zeros((2 * n, 2 * n))
        A[:n, n:] = np.eye(n)
        A[n:] = -np.linalg.solve(M, np.hstack([Rq, Rdq]))
        B = np.zeros((2 * n, 6))
        B[n:] = -np.linalg.solve(M, Rtau)
        return A, B


def linearisation(view: CoordinateView, mode) -> Linearisation:
    """The :class:`Linearisation` of ``view`` in contact ``mode``."""
    return Linearisation(view, mode)


def liftoff_map(view: CoordinateView) -> ca.Function:
    """``(x_p (14), anchor (2)) -> x_m (18)``: pinned view state to minimal state."""
    n = view.n
    x = ca.SX.sym("x", 2 * n)
    p = ca.SX.sym("p", 2)
    qm = redundant_to_minimal(view.to_redundant(x[:n], p), view.params)
    dqm = ca.jtimes(qm, x[:n], x[n:])
    return ca.Function(f"liftoff_{view.name}", [x, p], [ca.vertcat(qm, dqm)])


def impact_map(minimal: CoordinateView, chain: str) -> ca.Function:
    """``x_m⁻ (18) -> (x_p⁺ (14), anchor (2))``: inelastic no-slip touchdown of toe ``chain``.

    The post-impact velocity is the M-orthogonal projection of ``dq_m⁻`` onto ``J dq_m = 0``
    (``J`` the toe Jacobian in minimal coordinates), i.e. ``M (dq⁺ - dq⁻) = Jᵀ Λ``; the pinned
    coordinates are read off the redundant ones (the chain's angles 1-4 and the other chain's
    joints 2-4).
    """
    n = minimal.n
    x = ca.SX.sym("x", 2 * n)
    qm, dqm = x[:n], x[n:]
    q = minimal.to_redundant(qm, ca.SX(0, 1))
    o = CHAIN_OFFSET[chain]
    other = "R" if chain == "F" else "F"
    oo = CHAIN_OFFSET[other]
    toe = q[o: o + 2]
    J = ca.jacobian(toe, qm)
    M = minimal.M(qm, ca.SX(0, 1))
    Minv_Jt = ca.solve(M, J.T)
    lam = ca.solve(J @ Minv_Jt, J @ dqm)
    dqm_plus = dqm - Minv_Jt @ lam
    dq = ca.jtimes(q, qm, dqm_plus)
    idx = list(range(o + 2, o + 6)) + list(range(oo + 3, oo + 6))
    qp = ca.vertcat(*[q[i] for i in idx])
    dqp = ca.vertcat(*[dq[i] for i in idx])
    return ca.Function(f"impact_{chain}", [x], [ca.vertcat(qp, dqp), toe])


def transition_jacobian(before, after) -> np.ndarray:
    """``Phi = d x⁺ / d x⁻`` at the end of phase ``before`` (PhaseReference objects)."""
    xm = before.x[-1]
    if before.is_flight and not after.is_flight:
        f = impact_map(before.view, after.view.pinned)
        x = ca.SX.sym("x", xm.size)
        Jf = ca.Function("dimpact", [x], [ca.jacobian(f(x)[0], x)])
        return np.array(Jf(xm))
    if not before.is_flight and after.is_flight:
        f = liftoff_map(before.view)
        x = ca.SX.sym("x", xm.size)
        Jf = ca.Function("dliftoff", [x], [ca.jacobian(f(x, before.anchor), x)])
        return np.array(Jf(xm))
    raise ConfigError("phases", f"unsupported transition {before.name!r} ({before.label}) -> "
                      f"{after.name!r} ({after.label}); phases must alternate stance and flight")


def landing_toe_jacobian(flight, chain: str) -> np.ndarray:
    """``d toe / d x_m`` (2 x 18) of toe ``chain`` at the end of a flight reference."""
    x = ca.SX.sym("x", flight.x.shape[1])
    toe = impact_map(flight.view, chain)(x)[1]
    return np.array(ca.Function("dtoe", [x], [ca.jacobian(toe, x)])(flight.x[-1]))


def swing_toe_jacobians(stance) -> np.ndarray:
    """``d toe / d q_v`` (N, 2, n) of the free toe of a single stance along its reference."""
    view = stance.view
    other = "R" if view.pinned == "F" else "F"
    o = CHAIN_OFFSET[other]
    qv = ca.SX.sym("q", view.n)
    toe = view.to_redundant(qv, ca.DM(stance.anchor))[o: o + 2]
    jac = ca.Function("dswing", [qv], [ca.jacobian(toe, qv)])
    return np.array([np.array(jac(x[: view.n])) for x in stance.x])


def stage_weights(ph, weights: TVLQRWeights, swing: bool = True) -> np.ndarray:
    """``Q`` (2n, 2n) of a phase, or (N, 2n, 2n) with the swing-toe term of a stance
    (``swing``: the phase is the landing)."""
    Q = weights.Q(ph.n)
    if ph.is_flight or not swing or weights.swing_toe_weight == 0.0:
        return Q
    n = ph.n
    J = swing_toe_jacobians(ph)
    Qs = np.repeat(Q[None], ph.n_grid, axis=0)
    Qs[:, :n, :n] += weights.swing_toe_weight * np.einsum("kij,kil->kjl", J, J)
    return Qs


@dataclass(frozen=True)
class PhaseGains:
    """TVLQR result of one phase on its reference grid.

    Attributes
    ----------
    name : str
    K : ndarray (N, 6, 2n)
        Gains, ``u = u_ref - K (x - x_ref)``.
    P : ndarray (N, 2n, 2n)
        Cost-to-go.
    Phi_in : ndarray (2n, 2n_prev) or None
        Jacobian of the transition into the phase (``None`` for the first phase).
    """

    name: str
    K: np.ndarray
    P: np.ndarray
    Phi_in: np.ndarray | None


@dataclass(frozen=True)
class TVLQRPolicy:
    """Gains of every phase, in reference order."""

    phases: tuple[PhaseGains, ...]
    weights: TVLQRWeights

    def gains(self, name: str) -> PhaseGains:
        for g in self.phases:
            if g.name == name:
                return g
        raise KeyError(name)


def design_tvlqr(reference, weights: TVLQRWeights | None = None) -> TVLQRPolicy:
    """TVLQR gains through the whole phase sequence of a ``track.reference.Reference``.

    Backward in time: the last phase from ``Q_f``; each earlier phase from
    ``Phiᵀ P⁺(0) Phi`` of the transition into the following one.
    """
    weights = weights or TVLQRWeights()
    phases = reference.phases
    out: list[PhaseGains] = [None] * len(phases)  # type: ignore[list-item]
    P_next = None
    last_impact = max((i for i in range(1, len(phases))
                       if phases[i - 1].is_flight and not phases[i].is_flight), default=None)
    for i in range(len(phases) - 1, -1, -1):
        ph = phases[i]
        n = ph.n
        lin = linearisation(ph.view, ph.mode)
        N = ph.n_grid
        A = np.zeros((N, 2 * n, 2 * n))
        B = np.zeros((N, 2 * n, 6))
        for k in range(N):
            A[k], B[k] = lin(ph.x[k], ph.u[k], ph.anchor)
        if P_next is None:
            P_end = weights.Qf(n)
        else:
            Phi = transition_jacobian(ph, phases[i + 1])
            P_end = Phi.T @ P_next @ Phi
            if i + 1 == last_impact and weights.landing_weight > 0:
                Jt = landing_toe_jacobian(ph, phases[i + 1].view.pinned)
                P_end = P_end + weights.landing_weight * Jt.T @ Jt
            out[i + 1] = PhaseGains(out[i + 1].name, out[i + 1].K, out[i + 1].P, Phi)
        P, K = tv_riccati(A, B, np.diff(ph.s), stage_weights(ph, weights, i == len(phases) - 1),
                          weights.R(), P_end)
        out[i] = PhaseGains(ph.name, K, P, None)
        P_next = P[0]
    return TVLQRPolicy(tuple(out), weights)
