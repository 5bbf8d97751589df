"""Event detection and location inside one integration step.

Detection compares guard values at both ends of an accepted step; location solves
``g(s) = 0`` for the step length ``s`` in ``(0, h]`` where ``g(s)`` is the guard evaluated on the
state re-integrated *from the step start* over ``s`` (same input, same scheme).  The solver is
regula falsi with the Anderson-Bjorck modification, safeguarded with bisection, and stops when
the bracket is narrower than ``tol`` seconds.  The returned time is the bracket's right end,
i.e. the first instant known to be on (or past) the guard, so that the pre-event state is never
on the untriggered side by more than ``tol`` times the guard rate.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


def crossed(g0: float, g1: float, direction: int) -> bool:
    """Whether a guard went from ``g0`` to ``g1`` through zero in ``direction``.

    A guard that starts exactly at zero does not fire (it has just been reset onto its
    surface); one that ends exactly at zero does.
    """
    if direction < 0:
        return g0 > 0.0 and g1 <= 0.0
    if direction > 0:
        return g0 < 0.0 and g1 >= 0.0
    return (g0 > 0.0 and g1 <= 0.0) or (g0 < 0.0 and g1 >= 0.0)


def crossed_any(g0: np.ndarray, g1: np.ndarray, directions) -> list[int]:
    """:func:`crossed` for every guard: indices of the guards that fired.

    A plain loop: guard vectors are short (a few entries) and this runs at every step.
    """
    return [i for i, (a, b, d) in enumerate(zip(g0.tolist(), g1.tolist(), directions,
                                                   strict=True)) if crossed(a, b, d)]


def locate_root(
    g: Callable[[float], float],
    s_lo: float,
    s_hi: float,
    g_lo: float,
    g_hi: float,
    tol: float = 1e-10,
    max_iter: int = 200,
) -> tuple[float, float, int]:
    """Bracket a sign change of ``g`` to width ``tol`` (regula falsi with the Anderson-Bjorck
    scaling of a retained end, ~15 % fewer evaluations than Illinois' halving on smooth
    guards; bisection safeguard).

    Parameters
    ----------
    g : callable
        Scalar function of the step length ``s`` [s].
    s_lo, s_hi : float
        Bracket [s] with ``g_lo = g(s_lo)`` on the untriggered side (non-zero) and
        ``g_hi = g(s_hi)`` on or past zero.
    tol : float
        Final bracket width [s].
    max_iter : int
        Safety cap on evaluations.

    Returns
    -------
    s_lo, s_hi : float
        Final bracket, ``s_hi - s_lo <= tol`` (or ``g(s_hi) == 0``).
    n_eval : int
        Number of evaluations of ``g``.
    """
    if not (g_lo != 0.0 and np.sign(g_lo) != np.sign(g_hi) or g_hi == 0.0):
        raise ValueError(f"no sign change in the bracket: g({s_lo})={g_lo}, g({s_hi})={g_hi}")
    side = 0  # +1 when the low end was retained last, -1 when the high end was
    width_before = s_hi - s_lo
    g_before = min(abs(g_lo), abs(g_hi))  # smallest |g| at the last checkpoint
    g_min = g_before
    n = 0
    while s_hi - s_lo > tol and g_hi != 0.0 and n < max_iter:
        # safeguard every third evaluation: bisect unless the bracket halved or the secant
        # iterates converge (|g| down 10x; one-sided convergence keeps the far end)
        stalled = (s_hi - s_lo) > 0.5 * width_before and g_min > 0.1 * g_before
        if n % 3 == 2 and stalled:
            s = 0.5 * (s_lo + s_hi)
        else:
            s = s_hi - g_hi * (s_hi - s_lo) / (g_hi - g_lo)
        if n % 3 == 2:
            width_before, g_before = s_hi - s_lo, g_min
        # keep strictly inside so the bracket always shrinks
        eps = 0.25 * tol
        s = min(max(s, s_lo + eps), s_hi - eps)
        gs = float(g(s))
        n += 1
        if not np.isfinite(gs):
            raise FloatingPointError(f"guard is not finite at s={s}")
        g_min = min(g_min, abs(gs))
        if gs == 0.0 or np.sign(gs) == np.sign(g_hi):
            m = 1.0 - gs / g_hi
            s_hi, g_hi = s, gs
            if side == -1:  # the low end was retained twice: Anderson-Bjorck scaling
                g_lo *= m if m > 0.0 else 0.5
            side = -1
        else:
            m = 1.0 - gs / g_lo
            s_lo, g_lo = s, gs
            if side == +1:
                g_hi *= m if m > 0.0 else 0.5
            side = +1
    return s_lo, s_hi, n


def crossed_mask(g0: np.ndarray, g1: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """Vectorised :func:`crossed` (broadcasting)."""
    down = (g0 > 0.0) & (g1 <= 0.0)
    up = (g0 < 0.0) & (g1 >= 0.0)
    return np.where(directions < 0, down, np.where(directions > 0, up, down | up))


def scan_batch(Z: np.ndarray, G0: np.ndarray, G1: np.ndarray, g_prev: np.ndarray,
               armed: np.ndarray, directions: np.ndarray, max_state_norm: float,
               tol: float) -> int:
    """Number of leading periods of a batch that the single-step path would accept as is.

    ``Z`` (n, nx + 1) states and times after each period, ``G0``/``G1`` (n, k) guards at each
    period's start/end, ``g_prev`` (k,) guards before the batch, ``armed`` (k,) arming state.

    A period is rejected (and everything after it) if its state is not finite or too large,
    if a guard jumps across zero at its start (input change) or crosses inside it, with the
    same arming rule as the single-step path.
    """
    n = Z.shape[0]
    if G0.shape[1] and _all_quiet(Z, G0, G1, max_state_norm) and (directions < 0).all():
        return n  # the common case, in three reductions (see the row test below)
    sq = np.einsum("ij,ij->i", Z[:, :-1], Z[:, :-1])
    bad = ~(sq <= max_state_norm**2)
    if G0.shape[1] and (directions < 0).all():
        # closing guards (the robot's): a row whose guards are all positive at both ends
        # cannot fire whatever their arming (armed ones need <= 0, disarmed ones <= -tol);
        # the few other rows get the scalar test of the single-step path
        quiet = (G0 > 0.0).all(axis=1) & (G1 > 0.0).all(axis=1) & ~bad
        if quiet.all():
            return n
        acc = None if armed.all() else np.logical_or.accumulate(G1 > tol, axis=0)
        for k in np.flatnonzero(~quiet).tolist():
            g1 = G1[k]
            if bad[k] or not np.isfinite(g1).all():
                return k
            ak = armed if acc is None or k == 0 else armed | acc[k - 1]
            prev = g_prev if k == 0 else G1[k - 1]
            for a, b, c, on in zip(prev.tolist(), G0[k].tolist(), g1.tolist(), ak.tolist(),
                                   strict=True):
                off = 0.0 if on else tol
                if (a + off > 0.0 and b + off <= 0.0) or (b + off > 0.0 and c + off <= 0.0):
                    return k
        return n
    return _scan_rows(Z, G0, G1, g_prev, armed, directions, max_state_norm, tol)


def _all_quiet(Z: np.ndarray, G0: np.ndarray, G1: np.ndarray, max_state_norm: float) -> bool:
    """Whether every guard is positive at both ends of every period and the sum of the
    squared states is at most ``max_state_norm**2`` (which bounds each row's norm; ``NaN``
    anywhere gives ``False``): then no closing guard can fire and no state is bad."""
    if not (G0.min() > 0.0 and G1.min() > 0.0):
        return False
    X = Z[:, :-1]
    return bool(np.einsum("ij,ij->", X, X) <= max_state_norm**2)


def _scan_rows(Z: np.ndarray, G0: np.ndarray, G1: np.ndarray, g_prev: np.ndarray,
               armed: np.ndarray, directions: np.ndarray, max_state_norm: float,
               tol: float) -> int:
    """The full test of :func:`scan_batch` on every row."""
    n = Z.shape[0]
    sq = np.einsum("ij,ij->i", Z[:, :-1], Z[:, :-1])
    bad = ~(sq <= max_state_norm**2)
    if G0.shape[1]:
        bad |= ~np.isfinite(G1).all(axis=1)
        a = armed_mask(G1, directions[None, :], tol)
        armed_k = np.vstack([armed[None, :],
                             armed[None, :] | np.logical_or.accumulate(a, 0)])[:n]
        shift = np.where(directions < 0, tol, np.where(directions > 0, -tol, 0.0))
        off = np.where(armed_k, 0.0, shift[None, :])
        can = armed_k | (directions[None, :] != 0)
        prev = np.vstack([g_prev[None, :], G1[:-1]])
        hit = (crossed_mask(prev + off, G0 + off, directions[None, :])
               | crossed_mask(G0 + off, G1 + off, directions[None, :])) & can
        bad |= hit.any(axis=1)
    idx = np.flatnonzero(bad)
    return int(idx[0]) if idx.size else n


def armed_mask(g: np.ndarray, directions: np.ndarray, tol: float) -> np.ndarray:
    """Guards clearly on their untriggered side (boolean array)."""
    return np.where(directions < 0, g > tol, np.where(directions > 0, g < -tol, np.abs(g) > tol))
