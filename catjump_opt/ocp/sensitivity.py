"""First-order (tangential) predictor of a warm start after the NLP's bounds changed.

Moving the roof changes only bounds of the NLP: the environment values are variables fixed by
their bounds, and a crouch or a limit moves other bounds.  Handing Ipopt the previous optimum
as it is makes its first iterations crawl: the point sits on bounds and rows that the change
made wrong.  The predictor instead moves the primal-dual point along the solution's tangent,
as in parametric sensitivity analysis (sIPOPT; Fiacco's theorem): with ``A`` the rows and
bounds active at the optimum ``(x*, lam*)`` (equalities, fixed variables, and inequalities
whose multiplier exceeds ``active_tol``) and ``H`` the Hessian of the Lagrangian there, it
solves

    [ H + d_p I   A^T    ] [dx  ]   [ 0            ]
    [ A          -d_d I  ] [dlam] = [ b_new - A x* ]

where ``b_new`` are the active rows' and bounds' new values (their residual at ``x*`` is
included, so the step also closes what the old point violated).  ``d_p`` (primal) keeps the
system well posed where the reduced Hessian is singular; ``d_d`` (dual) where active rows
are dependent.  A step longer than ``max_step`` (max-norm, scaled variables) is shortened to
it: a change that far from linear (e.g. a new crouch) is left to Ipopt.  Multipliers of
inequalities that would change sign are set to zero; ``x`` is clipped into the new bounds.

For a QP with a fixed active set (e.g. a linear-quadratic OCP) and no regularisation the
predicted point is the new optimum exactly (tested).  The engine's default ``d_p`` is tiny;
the jump uses 1e-2 (``catjump_opt.jump.solve.WARM_PREDICTOR``), with which raising the roof
2 cm takes 9 instead of 16 warm iterations and 5 cm 14 instead of 103 (docs/performance.md,
twelfth round; 7 and 14 since :data:`catjump_opt.ocp.solve.PREDICTED_MU_INIT`).  The KKT
matrix is assembled from numpy triplets and solved with one MUMPS factorization through
CasADi (SuperLU when that is not accurate, see :func:`_solve_symmetric`): ~0.05 s per
prediction for the jump's 3,150 variables and ~2,600 active rows, derivatives included
(thirteenth round; 0.08-0.17 s before).
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

#: A row or bound counts as active when its multiplier's magnitude exceeds this.
ACTIVE_TOL = 1e-6
#: Primal regularisation ``d_p`` (scaled variables).
PRIMAL_REG = 1e-8
#: Dual regularisation ``d_d``.
DUAL_REG = 1e-6
#: Longest step (max-norm of ``dx``, scaled variables) taken as predicted.
MAX_STEP = 1.0


@dataclass(frozen=True)
class NLPBounds:
    """The bounds of an NLP: ``lbx, ubx`` (n_var,) and ``lbg, ubg`` (n_con,), scaled."""

    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray

    def same_as(self, other: NLPBounds) -> bool:
        return all(np.array_equal(a, b) for a, b in zip(
            (self.lbx, self.ubx, self.lbg, self.ubg),
            (other.lbx, other.ubx, other.lbg, other.ubg), strict=True))


@dataclass(frozen=True)
class Prediction:
    """The predicted warm start and what it took.

    Attributes
    ----------
    x, lam_x, lam_g : ndarray
        Predicted decision vector (scaled) and multipliers.
    step : float
        Max-norm of the step as solved (before shortening), scaled variables.
    shortened : bool
        True when the step was longer than ``max_step`` and shortened to it.
    active_rows, active_bounds : int
        Sizes of the active set.
    time_s : float
        Wall time of the prediction (derivatives, factorization, solve) [s].
    max_step : float
        The step length it was shortened to when ``shortened``.
    used : bool
        False when the KKT system could not be solved (singular, or a non-finite step, e.g.
        from a point that is no optimum): ``x`` and the multipliers are then the old ones.
    """

    x: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray
    step: float
    shortened: bool
    active_rows: int
    active_bounds: int
    time_s: float
    max_step: float = MAX_STEP
    used: bool = True

    def summary(self) -> dict:
        return {"used": self.used, "step": self.step, "shortened": self.shortened,
                "max_step": self.max_step, "active_rows": self.active_rows,
                "active_bounds": self.active_bounds, "time_s": self.time_s}


@dataclass(frozen=True)
class _SymmetricTriplets:
    """A symmetric ``N x N`` sparse matrix by the triplets of its upper triangle (no
    duplicates).  Assembled in numpy: CasADi's ``DM`` algebra (``blockcat``, slicing,
    transposes) took ~20 ms for the jump's KKT matrix, this ~3 ms."""

    n: int
    row: np.ndarray
    col: np.ndarray
    val: np.ndarray

    @staticmethod
    def summed(n: int, row: np.ndarray, col: np.ndarray, val: np.ndarray
               ) -> _SymmetricTriplets:
        """From upper-triangle triplets that may repeat (repeats are added)."""
        key, inv = np.unique(col.astype(np.int64) * n + row, return_inverse=True)
        return _SymmetricTriplets(n, key % n, key // n, np.bincount(inv, weights=val))

    def upper_dm(self) -> ca.DM:
        """The upper triangle as a CasADi ``DM`` (column-major, as ``Linsol`` wants it)."""
        colind = np.searchsorted(self.col, np.arange(self.n + 1))  # sorted by column, row
        sp = ca.Sparsity(self.n, self.n, colind.tolist(), self.row.tolist())
        return ca.DM(sp, self.val)

    def matvec(self, x: np.ndarray) -> np.ndarray:
        """``K x`` for the whole symmetric ``K``."""
        off = self.row != self.col
        return (np.bincount(self.row, self.val * x[self.col], self.n)
                + np.bincount(self.col[off], self.val[off] * x[self.row[off]], self.n))


def _solve_symmetric(K: _SymmetricTriplets, rhs: np.ndarray, rtol: float = 1e-4
                     ) -> np.ndarray:
    """``K^-1 rhs`` for a symmetric sparse ``K``.

    First MUMPS (CasADi's ``Linsol``, the library Ipopt uses): one factorization and solve,
    17-27 ms for the wall jump's 5,736 rows (each ``Linsol.solve`` factorizes afresh, so there
    is no separate ``nfact``; CasADi's own sparse LDL^T took 50 % longer, its symbolic
    analysis alone ~28 ms).  A predictor needs no more accuracy than ``rtol``: the relative
    residual ``|K x - rhs| / |rhs|`` is ~5e-6 for the jump.  Above ``rtol`` one step of
    iterative refinement follows (a second factorization).  MUMPS's symmetric mode does not
    pivot for indefiniteness, so when the refined residual is still too large (e.g. an
    unregularised KKT matrix with a zero block) the system is solved again with SuperLU
    (scipy, partial pivoting; ~140 ms for the jump, plus ~0.5 s to import ``scipy.sparse``).
    """
    U = K.upper_dm()
    lin = ca.Linsol("predictor", "mumps", U.sparsity(), {"symmetric": True})
    try:
        scale = max(float(np.abs(rhs).max(initial=0.0)), np.finfo(float).tiny)
        x = np.asarray(lin.solve(U, ca.DM(rhs)), dtype=float).ravel()
        for refine in (True, False):
            r = rhs - K.matvec(x)
            if np.all(np.isfinite(x)) and np.abs(r).max(initial=0.0) <= rtol * scale:
                return x
            if refine:
                x = x + np.asarray(lin.solve(U, ca.DM(r)), dtype=float).ravel()
    finally:
        with _quiet_c_stdout():  # MUMPS prints a banner on the C stdout when it is freed
            del lin
    import scipy.sparse as sp
    import scipy.sparse.linalg as sla

    off = K.row != K.col
    Ks = sp.csc_matrix((np.concatenate([K.val, K.val[off]]),
                        (np.concatenate([K.row, K.col[off]]),
                         np.concatenate([K.col, K.row[off]]))), shape=(K.n, K.n))
    return sla.splu(Ks, permc_spec="COLAMD").solve(rhs)


def _flush_native_stdout() -> None:
    """Flush C stdio and every loaded gfortran runtime's units (Linux; else C stdio only)."""
    try:
        with open("/proc/self/maps") as fh:
            paths = {ln.split()[-1] for ln in fh if "libgfortran" in ln}
    except OSError:
        paths = set()
    for path in sorted(paths):
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(path)._gfortran_flush_i4(None)
    ctypes.CDLL(None).fflush(None)


@contextlib.contextmanager
def _quiet_c_stdout():
    """File descriptor 1 on the null device for the block, native buffers flushed on both
    sides.

    CasADi's MUMPS interface frees its instance with ``JOB = -2``, and MUMPS (Fortran) then
    prints "Entering DMUMPS ... with JOB = -2" on unit 6, the process's ``stdout``: on the
    console of every warm command and sweep worker, or at exit into a redirected log (gfortran
    buffers regular files).  Without a C library or file descriptor 1 (some embedded
    interpreters) the block runs as it is.
    """
    try:
        sys.stdout.flush()
        _flush_native_stdout()
        saved = os.dup(1)
    except (OSError, AttributeError, ValueError):
        yield
        return
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, 1)
        yield
    finally:
        with contextlib.suppress(OSError, AttributeError):
            _flush_native_stdout()
        os.dup2(saved, 1)
        os.close(saved)
        os.close(null)


def _triplets(M: ca.DM) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Row, column and value arrays of a sparse ``DM``'s nonzeros."""
    sp = M.sparsity()
    col = np.repeat(np.arange(M.shape[1]), np.diff(np.asarray(sp.colind())))
    return np.asarray(sp.row(), dtype=np.int64), col, np.asarray(M.nonzeros(), dtype=float)


def _kkt(J: ca.DM, Hu: ca.DM, ig: np.ndarray, ib: np.ndarray, primal_reg: float,
         dual_reg: float) -> _SymmetricTriplets:
    """The regularised KKT matrix ``[[H + d_p I, A^T], [A, -d_d I]]``, ``A = [J[ig]; I[ib]]``."""
    n = J.shape[1]
    m = ig.size + ib.size
    hr, hc, hv = _triplets(Hu)
    jr, jc, jv = _triplets(J)
    pos = np.full(J.shape[0], -1)
    pos[ig] = np.arange(ig.size)
    keep = pos[jr] >= 0
    diag = np.arange(n + m)
    return _SymmetricTriplets.summed(
        n + m,
        np.concatenate([hr, jc[keep], ib, diag]),
        np.concatenate([hc, n + pos[jr[keep]], n + ig.size + np.arange(ib.size), diag]),
        np.concatenate([hv, jv[keep], np.ones(ib.size),
                        np.r_[np.full(n, primal_reg), np.full(m, -dual_reg)]]))


def _active(lam: np.ndarray, lo: np.ndarray, hi: np.ndarray, tol: float
            ) -> tuple[np.ndarray, np.ndarray]:
    """Indices of the active entries and the bound each sits on (CasADi's sign convention:
    a negative multiplier holds the lower bound, a positive one the upper)."""
    eq = lo == hi
    act = eq | (np.abs(lam) > tol)
    idx = np.flatnonzero(act)
    side = np.where(eq[idx] | (lam[idx] < 0), lo[idx], hi[idx])
    return idx, side


def predict(jac_g: ca.Function, hess_lag: ca.Function, x: np.ndarray,
            lam_x: np.ndarray, lam_g: np.ndarray, new: NLPBounds, *,
            active_tol: float = ACTIVE_TOL, primal_reg: float = PRIMAL_REG,
            dual_reg: float = DUAL_REG, max_step: float = MAX_STEP) -> Prediction:
    """The tangential predictor of the optimum ``(x, lam_x, lam_g)`` for the bounds ``new``.

    Parameters
    ----------
    jac_g, hess_lag : casadi.Function
        ``(x, p) -> (g, J)`` and ``(x, p, lam_f, lam_g) -> triu(H)`` of the NLP (e.g.
        :class:`catjump_opt.ocp.assembly.Derivatives`); ``p`` is empty.
    x, lam_x, lam_g : ndarray
        The previous optimum (scaled decision vector) and its multipliers (CasADi's signs).
    new : NLPBounds
        The NLP's new bounds (the active set is taken from the multipliers, so the previous
        bounds are not needed: the previous optimum satisfied them).
    """
    t0 = time.perf_counter()
    x = np.asarray(x, dtype=float)
    lam_x = np.asarray(lam_x, dtype=float)
    lam_g = np.asarray(lam_g, dtype=float)
    n = x.size
    none = ca.DM(0, 1)
    g_val, J = jac_g(x, none)
    gx = np.asarray(g_val, dtype=float).ravel()
    J = ca.DM(J)
    Hu = ca.DM(hess_lag(x, none, 1.0, lam_g))  # upper triangle
    ig, g_to = _active(lam_g, new.lbg, new.ubg, active_tol)
    ib, x_to = _active(lam_x, new.lbx, new.ubx, active_tol)
    K = _kkt(J, Hu, ig, ib, primal_reg, dual_reg)
    rhs = np.concatenate([np.zeros(n), g_to - gx[ig], x_to - x[ib]])
    try:
        sol = _solve_symmetric(K, rhs)
    except RuntimeError:  # SuperLU: "Factor is exactly singular"
        sol = np.full(K.n, np.nan)
    if not np.all(np.isfinite(sol)):
        return Prediction(x=x, lam_x=lam_x, lam_g=lam_g, step=float("nan"), shortened=False,
                          active_rows=int(ig.size), active_bounds=int(ib.size),
                          time_s=time.perf_counter() - t0, max_step=max_step, used=False)
    dx, dlam = sol[:n], sol[n:]
    step = float(np.abs(dx).max(initial=0.0))
    scale = min(1.0, max_step / step) if step > 0 else 1.0
    x_new = np.clip(x + scale * dx, new.lbx, new.ubx)
    lg = lam_g.copy()
    lg[ig] += scale * dlam[: ig.size]
    lx = lam_x.copy()
    lx[ib] += scale * dlam[ig.size:]
    for lam, old, lo, hi in ((lg, lam_g, new.lbg, new.ubg), (lx, lam_x, new.lbx, new.ubx)):
        flipped = (lo != hi) & (np.sign(lam) != np.sign(old))
        lam[flipped] = 0.0
    return Prediction(x=x_new, lam_x=lx, lam_g=lg, step=step, shortened=scale < 1.0,
                      active_rows=int(ig.size), active_bounds=int(ib.size),
                      time_s=time.perf_counter() - t0, max_step=max_step)
