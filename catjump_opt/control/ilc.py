"""Iterative learning control with an adjoint-based steepest-descent update (eq. 45-52).

The plant seen by the learning loop is the LQ-closed linearised flight (eq. 43, 45)
``ξdot = (A - B K) ξ + B v``, discretised exactly with the learning input ``v`` held constant
on each interval of a uniform grid (zero-order hold).  The lifted operator
``T_p : v -> ξ`` maps the ``N`` interval inputs to the states at the nodes ``1..N``;
its adjoint ``T_p*`` is the backward co-state recursion of the *same* discrete operator, so
``<T_p v, y> = <v, T_p* y>`` holds to round-off.  Inner products are
``<a, b> = h Σ_k a_kᵀ b_k`` (rectangle rule on the grid, step ``h``) on both sides.

The weight filter ``T_f`` (eq. 48) multiplies the error at node ``t_k`` by
``W_β exp(-(t_f - t_k) W_α)`` (diagonal, so ``T_f* = T_f``); the criterion (eq. 49) is
``J = ||T_f e||²`` with ``e = ξ_d - ξ = -ξ``.  The update (eq. 50-52) is
``z = T_p* T_f* T_f e``, ``v ← v + γ z``, ``γ = <z, z> / ||T_f T_p z||²``: steepest descent
with exact line search on the linear model, so there ``J`` never increases.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from catjump_opt.errors import ConfigError


@dataclass(frozen=True)
class LiftedLTI:
    """Exact zero-order-hold discretisation of ``xdot = A x + B v`` on ``N`` steps of ``h``.

    Attributes
    ----------
    Phi : (n, n) ndarray, ``expm(A h)``
    Gamma : (n, m) ndarray, ``∫_0^h expm(A s) ds B``
    h : float, step [s]
    N : int, number of intervals
    """

    Phi: np.ndarray
    Gamma: np.ndarray
    h: float
    N: int

    @classmethod
    def from_continuous(cls, A: np.ndarray, B: np.ndarray, t_f: float, N: int) -> LiftedLTI:
        A = np.atleast_2d(np.asarray(A, float))
        B = np.asarray(B, float).reshape(A.shape[0], -1)
        if N < 1 or not (t_f > 0):
            raise ConfigError("ilc.n_intervals", f"need N >= 1 and t_f > 0, got {N}, {t_f}")
        n, m = B.shape
        h = t_f / N
        M = np.zeros((n + m, n + m))
        M[:n, :n] = A
        M[:n, n:] = B
        E = sla.expm(M * h)
        return cls(Phi=E[:n, :n], Gamma=E[:n, n:], h=float(h), N=int(N))

    def apply(self, v: np.ndarray, x0: np.ndarray | None = None) -> np.ndarray:
        """States at nodes ``1..N``, (N, n), for inputs ``v (N, m)`` and ``x0`` (default 0)."""
        v = np.asarray(v, float).reshape(self.N, -1)
        x = np.zeros(self.Phi.shape[0]) if x0 is None else np.asarray(x0, float)
        out = np.empty((self.N, x.size))
        for k in range(self.N):
            x = self.Phi @ x + self.Gamma @ v[k]
            out[k] = x
        return out

    def adjoint(self, y: np.ndarray) -> np.ndarray:
        """``T_p* y`` for ``y (N, n)`` at nodes ``1..N``; shape (N, m).

        Backward recursion ``λ_{N-1} = y_N``, ``λ_k = y_{k+1} + Φᵀ λ_{k+1}``,
        ``(T_p* y)_k = Γᵀ λ_k``.
        """
        y = np.asarray(y, float).reshape(self.N, -1)
        lam = np.zeros(self.Phi.shape[0])
        out = np.empty((self.N, self.Gamma.shape[1]))
        for k in range(self.N - 1, -1, -1):
            lam = y[k] + self.Phi.T @ lam
            out[k] = self.Gamma.T @ lam
        return out

    def inner(self, a: np.ndarray, b: np.ndarray) -> float:
        """``h Σ_k a_kᵀ b_k``."""
        return float(self.h * np.sum(np.asarray(a) * np.asarray(b)))


def error_weights(t: np.ndarray, t_f: float, alpha: np.ndarray, beta: np.ndarray) -> np.ndarray:
    """Diagonal of ``W_β exp(-(t_f - t) W_α)`` at times ``t (N,)`` [s]; shape (N, n).

    ``alpha`` [1/s] and ``beta`` [-] are (n,) or scalars (paper: α = 5, β = 1).
    """
    t = np.asarray(t, float)[:, None]
    alpha = np.atleast_1d(np.asarray(alpha, float))[None, :]
    beta = np.atleast_1d(np.asarray(beta, float))[None, :]
    if np.any(alpha < 0) or np.any(beta < 0):
        raise ConfigError("ilc.alpha", "alpha and beta must be >= 0")
    return beta * np.exp(-(t_f - t) * alpha)


def criterion(sys: LiftedLTI, W: np.ndarray, e: np.ndarray) -> float:
    """``J = ||T_f e||² = h Σ_k |W_k e_k|²`` (eq. 49)."""
    return sys.inner(W * e, W * e)


@dataclass(frozen=True)
class ILCStep:
    """One update: the new input, the direction ``z`` and the step ``γ``."""

    v: np.ndarray
    z: np.ndarray
    gamma: float


def ilc_update(sys: LiftedLTI, W: np.ndarray, e: np.ndarray, v: np.ndarray) -> ILCStep:
    """Eq. 50-52: ``z = T_p* T_f* T_f e``, ``γ = <z, z>/||T_f T_p z||²``, ``v + γ z``."""
    z = sys.adjoint(W * W * e)
    Tz = W * sys.apply(z)
    den = sys.inner(Tz, Tz)
    gamma = sys.inner(z, z) / den if den > 0 else 0.0
    return ILCStep(v=np.asarray(v, float) + gamma * z, z=z, gamma=float(gamma))


@dataclass(frozen=True)
class ILCResult:
    """History of a learning run.

    Attributes
    ----------
    criterion : (iterations + 1,) ndarray, ``J^i`` for ``i = 0..iterations``
    gammas : (iterations,) ndarray, step sizes
    v : (N, m) ndarray, the last learning input
    errors : list of (N, n) ndarray, ``e^i`` at the nodes for every iteration
    """

    criterion: np.ndarray
    gammas: np.ndarray
    v: np.ndarray
    errors: list[np.ndarray]


def run_ilc(plant: Callable[[np.ndarray], np.ndarray], sys: LiftedLTI, W: np.ndarray,
            iterations: int, v0: np.ndarray | None = None) -> ILCResult:
    """Repeat trial -> update.

    Parameters
    ----------
    plant : callable ``v (N, m) -> e (N, n)``, one trial returning the error at nodes 1..N
    sys : LiftedLTI, the model used for ``T_p``/``T_p*``
    W : (N, n) weight-filter diagonal (:func:`error_weights`)
    iterations : int, number of updates (``iterations + 1`` trials)
    """
    if iterations < 0:
        raise ConfigError("ilc.iterations", f"must be >= 0, got {iterations}")
    v = np.zeros((sys.N, sys.Gamma.shape[1])) if v0 is None else np.asarray(v0, float)
    J, gam, errs = [], [], []
    for i in range(iterations + 1):
        e = plant(v)
        errs.append(e)
        J.append(criterion(sys, W, e))
        if i == iterations:
            break
        step = ilc_update(sys, W, e, v)
        v = step.v
        gam.append(step.gamma)
    return ILCResult(criterion=np.array(J), gammas=np.array(gam), v=v, errors=errs)
