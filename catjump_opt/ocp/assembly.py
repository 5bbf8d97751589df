"""Structured first and second derivatives of a transcribed NLP.

CasADi's default for an MX NLP is to differentiate the whole MX graph: the Jacobian and the
Hessian of the Lagrangian are then obtained by many directional sweeps through the mapped
per-interval calls (one per colour of the sparsity pattern).  Here every phase's per-interval
Function is differentiated *once*, symbolically in SX, on its own local inputs
``y = [vec X, vec U, vec Z, p, T]`` (scaled NLP variables):

* ``jac(y) -> nonzeros of d[defects; path]/dy``,
* ``hess(y, lam, sigma) -> nonzeros of triu d2(sigma cost + lam . g)/dy2``,
* ``grad(y) -> nonzeros of d cost/dy``,

and those small Functions are ``map``-ped over the intervals.  The global matrices are
assembled from the mapped nonzeros by one constant gather (Jacobian: every row belongs to
exactly one interval, so no two local entries share a global position) or one constant sparse
sum (Hessian and gradient: neighbouring intervals share their knot, ``p`` and ``T``).  The
remaining rows (final-point, boundary, link, total-duration) form one small Function of the
whole decision vector, expanded to SX when possible and differentiated directly.

The result is three Functions with the signatures ``nlpsol``'s Ipopt plugin expects for its
``grad_f``, ``jac_g`` and ``hess_lag`` options.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from catjump_opt.errors import CatjumpError
from catjump_opt.ocp.build import NLP, IntervalBlock

_MAP_MODES = ("serial", "thread")


@dataclass(frozen=True)
class Derivatives:
    """Structured derivative Functions of an :class:`~catjump_opt.ocp.build.NLP`.

    Attributes
    ----------
    grad_f : casadi.Function
        ``(x, p) -> (f, grad_f_x)``; ``grad_f_x`` dense, shape (n_var, 1).
    jac_g : casadi.Function
        ``(x, p) -> (g, jac_g_x)``; ``jac_g_x`` sparse, shape (n_con, n_var).
    hess_lag : casadi.Function
        ``(x, p, lam_f, lam_g) -> triu_hess_gamma_x_x``; upper triangle of
        ``d2(lam_f f + lam_g . g)/dx2``, sparse, shape (n_var, n_var).
    local : dict of str -> casadi.Function
        The per-interval ``jac``/``hess``/``grad`` Functions by ``"<phase>.<kind>"`` (for code
        generation).
    """

    grad_f: ca.Function
    jac_g: ca.Function
    hess_lag: ca.Function
    local: dict

    def options(self, exact_hessian: bool = True) -> dict:
        """The ``nlpsol`` options that install these Functions."""
        out = {"grad_f": self.grad_f, "jac_g": self.jac_g}
        if exact_hessian:
            out["hess_lag"] = self.hess_lag
        return out


@dataclass(frozen=True)
class _Local:
    """Symbolic derivatives of one block on its local inputs."""

    grad: ca.Function
    jac: ca.Function
    hess: ca.Function
    grad_sp: ca.Sparsity
    jac_sp: ca.Sparsity
    hess_sp: ca.Sparsity


def _nz(expr: ca.SX) -> ca.SX:
    """The structural nonzeros of ``expr`` as a column."""
    return ca.sparsity_cast(expr, ca.Sparsity.dense(expr.nnz(), 1))


def _local_derivatives(blk: IntervalBlock, obj_scale: float) -> _Local:
    """Differentiate one phase's interval Function on its scaled local inputs."""
    n_y = blk.var_index.shape[0]
    y = ca.SX.sym("y", n_y)
    frac = ca.SX.sym("frac")
    phys = y * ca.DM(blk.var_scale)
    args = []
    o = 0
    for r, c in blk.shapes:
        args.append(ca.reshape(phys[o:o + r * c], r, c))
        o += r * c
    T = phys[o]
    defects, path, cost = blk.function(*args, T * frac)
    g = ca.vertcat(defects, path)
    cost = cost * obj_scale
    lam = ca.SX.sym("lam", g.numel())
    sigma = ca.SX.sym("sigma")
    jac = ca.jacobian(g, y)
    grad = ca.jacobian(cost, y)
    hess = ca.triu(ca.hessian(sigma * cost + ca.dot(lam, g), y)[0])
    name = blk.function.name()
    return _Local(
        grad=ca.Function(f"{name}_grad", [y, frac], [_nz(grad)], ["y", "frac"], ["grad"]),
        jac=ca.Function(f"{name}_jac", [y, frac], [_nz(jac)], ["y", "frac"], ["jac"]),
        hess=ca.Function(f"{name}_hess", [y, frac, lam, sigma], [_nz(hess)],
                         ["y", "frac", "lam", "sigma"], ["hess"]),
        grad_sp=grad.sparsity(), jac_sp=jac.sparsity(), hess_sp=hess.sparsity(),
    )


def _rest_derivatives(nlp: NLP) -> _Local:
    """Derivatives of the rest block on the whole decision vector (``frac`` unused)."""
    fn = nlp.rest.function
    sym = ca.SX
    try:
        fn = fn.expand()
    except RuntimeError:
        sym = ca.MX
    v = sym.sym("v", nlp.n_var)
    frac = sym.sym("frac", 0, 1)
    lam = sym.sym("lam", fn.numel_out(1))
    sigma = sym.sym("sigma")
    cost, g = fn(v)
    grad = ca.jacobian(cost, v)
    jac = ca.jacobian(g, v)
    hess = ca.triu(ca.hessian(sigma * cost + ca.dot(lam, g), v)[0])
    return _Local(
        grad=ca.Function("nlp_rest_grad", [v, frac], [_nz(grad)]),
        jac=ca.Function("nlp_rest_jac", [v, frac], [_nz(jac)]),
        hess=ca.Function("nlp_rest_hess", [v, frac, lam, sigma], [_nz(hess)]),
        grad_sp=grad.sparsity(), jac_sp=jac.sparsity(), hess_sp=hess.sparsity(),
    )


def _triplets(sp: ca.Sparsity) -> tuple[np.ndarray, np.ndarray]:
    r, c = sp.get_triplet()
    return np.asarray(r, dtype=np.int64), np.asarray(c, dtype=np.int64)


def _sum_matrix(n_out: int, targets: np.ndarray) -> ca.DM:
    """Constant sparse ``A (n_out, M)`` with ``A[targets[m], m] = 1``."""
    m = targets.size
    sp = ca.Sparsity.triplet(n_out, m, targets.tolist(), list(range(m)))
    return ca.DM(sp, 1.0)


def structured_derivatives(nlp: NLP, parallel: str = "serial") -> Derivatives:
    """Build the structured ``grad_f``, ``jac_g`` and ``hess_lag`` of ``nlp``.

    Parameters
    ----------
    nlp : NLP
        A problem transcribed by :func:`catjump_opt.ocp.build.build`.
    parallel : {"serial", "thread"}
        Evaluation of the mapped local derivatives.

    Returns
    -------
    Derivatives

    Raises
    ------
    CatjumpError
        If a phase's interval Function could not be built in SX (MX-only user functions):
        use CasADi's own derivatives then.
    """
    if parallel not in _MAP_MODES:
        raise CatjumpError(f"parallel: expected one of {_MAP_MODES}, got {parallel!r}")
    if nlp.rest is None or any(not b.is_sx for b in nlp.blocks):
        raise CatjumpError("structured derivatives need SX per-interval functions")
    n_var, n_con = nlp.n_var, nlp.n_con
    obj_scale = float(nlp.problem.objective_scale)
    x = nlp.x
    p = ca.MX.sym("p", 0, 1)
    lam_f = ca.MX.sym("lam_f")
    lam_g = ca.MX.sym("lam_g", n_con)

    grad_parts, jac_parts, hess_parts = [], [], []
    g_tr = ([], [])  # gradient: (target index,)
    j_tr = ([], [])  # jacobian: (row, col)
    h_tr = ([], [])  # hessian: (row, col), row <= col
    local_fns: dict[str, ca.Function] = {}
    for blk in nlp.blocks:
        loc = _local_derivatives(blk, obj_scale)
        N = blk.var_index.shape[1]
        n_y = blk.var_index.shape[0]
        n_r = blk.row_index.shape[0]
        local_fns.update({f"{blk.phase}.grad": loc.grad, f"{blk.phase}.jac": loc.jac,
                          f"{blk.phase}.hess": loc.hess})

        def mapped(f: ca.Function, N: int = N) -> ca.Function:
            if parallel == "thread" and N > 1:
                return f.map(N, "thread", 2)
            return f.map(N, "serial")

        Y = ca.reshape(x[blk.var_index.ravel(order="F").tolist()], n_y, N)
        FR = ca.DM(blk.fractions).T
        LAM = ca.reshape(lam_g[blk.row_index.ravel(order="F").tolist()], n_r, N)
        grad_parts.append(ca.vec(mapped(loc.grad)(Y, FR)))
        jac_parts.append(ca.vec(mapped(loc.jac)(Y, FR)))
        hess_parts.append(ca.vec(mapped(loc.hess)(Y, FR, LAM, lam_f)))
        # global positions, interval after interval (matching vec of the mapped outputs)
        _, gc = _triplets(loc.grad_sp)
        jr, jc = _triplets(loc.jac_sp)
        hr, hc = _triplets(loc.hess_sp)
        g_tr[1].append(blk.var_index[gc, :].T.ravel())
        j_tr[0].append(blk.row_index[jr, :].T.ravel())
        j_tr[1].append(blk.var_index[jc, :].T.ravel())
        a, b = blk.var_index[hr, :].T.ravel(), blk.var_index[hc, :].T.ravel()
        h_tr[0].append(np.minimum(a, b))
        h_tr[1].append(np.maximum(a, b))

    rest = _rest_derivatives(nlp)
    rows = nlp.rest.row_index
    none = ca.MX(0, 1)
    grad_parts.append(rest.grad(x, none))
    jac_parts.append(rest.jac(x, none))
    hess_parts.append(rest.hess(x, none, lam_g[rows.tolist()] if rows.size else none, lam_f))
    _, gc = _triplets(rest.grad_sp)
    jr, jc = _triplets(rest.jac_sp)
    hr, hc = _triplets(rest.hess_sp)
    g_tr[1].append(gc)
    j_tr[0].append(rows[jr])
    j_tr[1].append(jc)
    h_tr[0].append(np.minimum(hr, hc))
    h_tr[1].append(np.maximum(hr, hc))

    # ---- gradient: dense, summed
    g_tgt = np.concatenate(g_tr[1])
    grad_nz = ca.vertcat(*grad_parts)
    grad = ca.mtimes(_sum_matrix(n_var, g_tgt), grad_nz) if g_tgt.size else ca.MX.zeros(n_var)
    grad = ca.densify(grad)
    # ---- Jacobian: unique positions, one permutation
    jr_all, jc_all = np.concatenate(j_tr[0]), np.concatenate(j_tr[1])
    jsp, mapping = ca.Sparsity.triplet(n_con, n_var, jr_all.tolist(), jc_all.tolist(), True)
    mapping_a = np.asarray(mapping, dtype=np.int64)
    if jsp.nnz() != jr_all.size:
        raise CatjumpError("internal error: two Jacobian entries share a position")
    perm = np.empty(jr_all.size, dtype=np.int64)
    perm[mapping_a] = np.arange(jr_all.size)
    jac_nz = ca.vertcat(*jac_parts)
    jac = ca.sparsity_cast(jac_nz[perm.tolist()], jsp) if jr_all.size else ca.MX(n_con, n_var)
    # ---- Hessian: duplicates summed
    hr_all, hc_all = np.concatenate(h_tr[0]), np.concatenate(h_tr[1])
    hsp, mapping = ca.Sparsity.triplet(n_var, n_var, hr_all.tolist(), hc_all.tolist(), True)
    hess_nz = ca.vertcat(*hess_parts)
    if hr_all.size:
        hess = ca.sparsity_cast(
            ca.mtimes(_sum_matrix(hsp.nnz(), np.asarray(mapping, dtype=np.int64)), hess_nz),
            hsp)
    else:
        hess = ca.MX(n_var, n_var)

    return Derivatives(
        grad_f=ca.Function("nlp_grad_f", [x, p], [nlp.f, grad],
                           ["x", "p"], ["f", "grad_f_x"]),
        jac_g=ca.Function("nlp_jac_g", [x, p], [nlp.g, jac],
                          ["x", "p"], ["g", "jac_g_x"]),
        hess_lag=ca.Function("nlp_hess_l", [x, p, lam_f, lam_g], [hess],
                             ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"]),
        local=local_fns,
    )
