"""Continuous-time LQ regulator with a prescribed degree of stability.

For ``xdot = A x + B u`` and the cost ``∫ e^{2 d t} (xᵀ Q x + uᵀ R u) dt`` the optimal gain is
the LQR gain of the shifted pair ``(A + d I, B)``; the closed loop ``A - B K`` then has every
eigenvalue with real part ``< -d`` (Anderson & Moore, "Optimal Control", sec. 3.5).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from catjump_opt.errors import CatjumpError, ConfigError


@dataclass(frozen=True)
class LQResult:
    """Result of :func:`lqr`.

    Attributes
    ----------
    K : (m, n) ndarray
        State-feedback gain, ``u = -K x``.
    P : (n, n) ndarray
        Stabilising solution of the Riccati equation of ``(A + d I, B, Q, R)``.
    eigenvalues : (n,) complex ndarray
        Closed-loop eigenvalues of ``A - B K`` [1/s], sorted by real part.
    d : float
        Prescribed degree of stability [1/s].
    """

    K: np.ndarray
    P: np.ndarray
    eigenvalues: np.ndarray
    d: float


def _matrix(name: str, M: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    M = np.atleast_2d(np.asarray(M, dtype=float))
    if M.shape != shape:
        raise ConfigError(name, f"expected shape {shape}, got {M.shape}")
    if not np.all(np.isfinite(M)):
        raise ConfigError(name, "contains non-finite entries")
    return M


def is_stabilisable(A: np.ndarray, B: np.ndarray, tol: float = 1e-9) -> bool:
    """PBH test: ``rank [λI - A, B] = n`` for every eigenvalue ``λ`` of ``A`` with Re ``λ >= 0``."""
    n = A.shape[0]
    for lam in np.linalg.eigvals(A):
        if lam.real >= -tol:
            M = np.hstack([lam * np.eye(n) - A, B.astype(complex)])
            s = np.linalg.svd(M, compute_uv=False)
            if s[-1] <= tol * max(1.0, s[0]):
                return False
    return True


def lqr(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, d: float = 0.0) -> LQResult:
    """LQ gain with prescribed degree of stability ``d``.

    Parameters
    ----------
    A : (n, n), B : (n, m)
        System matrices.
    Q : (n, n)
        State weight, symmetric positive semi-definite.
    R : (m, m)
        Input weight, symmetric positive definite.
    d : float
        Degree of stability [1/s], ``>= 0``; ``d = 0`` is the plain LQR.

    Returns
    -------
    LQResult

    Raises
    ------
    ConfigError
        On wrong shapes, non-symmetric/indefinite weights or ``d < 0``.
    CatjumpError
        If ``(A + d I, B)`` is not stabilisable, or the Riccati equation has no stabilising
        solution (e.g. ``(Q, A + d I)`` not detectable).
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    n = A.shape[0]
    A = _matrix("A", A, (n, n))
    B = np.asarray(B, dtype=float)
    if B.ndim == 1:
        B = B.reshape(n, -1)
    m = B.shape[1]
    B = _matrix("B", B, (n, m))
    Q = _matrix("Q", Q, (n, n))
    R = _matrix("R", R, (m, m))
    if not np.isfinite(d) or d < 0:
        raise ConfigError("d", f"degree of stability must be a finite number >= 0, got {d}")
    for name, W in (("Q", Q), ("R", R)):
        if not np.allclose(W, W.T, atol=1e-12 * max(1.0, np.abs(W).max())):
            raise ConfigError(name, "must be symmetric")
    if np.linalg.eigvalsh(Q).min() < -1e-12 * max(1.0, np.abs(Q).max()):
        raise ConfigError("Q", "must be positive semi-definite")
    if np.linalg.eigvalsh(R).min() <= 0:
        raise ConfigError("R", "must be positive definite")
    Ad = A + d * np.eye(n)
    if not is_stabilisable(Ad, B):
        raise CatjumpError(
            f"(A + {d} I, B) is not stabilisable: some mode with real part >= -{d} "
            "cannot be moved by the input"
        )
    try:
        P = sla.solve_continuous_are(Ad, B, Q, R)
    except (np.linalg.LinAlgError, ValueError) as e:
        raise CatjumpError(f"Riccati equation has no stabilising solution: {e}") from None
    K = np.linalg.solve(R, B.T @ P)
    eig = np.linalg.eigvals(A - B @ K)
    if not np.all(eig.real < -d + 1e-9 * max(1.0, abs(d))):
        raise CatjumpError(
            f"closed-loop poles {eig} not all left of -{d}: (Q, A + d I) is not detectable"
        )
    eig = eig[np.argsort(eig.real)]
    return LQResult(K=K, P=0.5 * (P + P.T), eigenvalues=eig, d=float(d))
