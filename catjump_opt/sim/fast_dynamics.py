"""SX constrained dynamics of the robot by the paper's Schur-complement form (eq. 20-21).

The model's :meth:`~catjump_opt.model.robot.RobotModel.forward_dynamics` solves the full KKT
system with an MX linear-solver node (exact, but ~15 us per evaluation here).  For simulation
only (never inside an NLP) this module writes the same equations as a pure SX expression:

    lambda = X^{-1} (J M^{-1} f - c),  X = J M^{-1} J^T,   ddq = M^{-1} (f - J^T lambda)

with ``f = B tau + Q_fric - C dq - G`` and ``c = -dJ dq``, solving with ``M`` by a symbolic
Cholesky factorisation of each 6x6 chain block (``M`` is block diagonal and SPD) and with the
small SPD ``X`` (3 + 2k rows) by a symbolic Cholesky factorisation too.  No pivoting is needed
for SPD matrices, so the expression is numerically stable away from constraint singularities
(where ``J`` loses rank and every method fails).  Agreement with the model's KKT solve is
tested to 1e-9 in all 16 modes.

``M`` and ``C dq`` are written in closed form per chain (:func:`chain_mass`,
:func:`chain_bias`: 239 and 271 SX instructions for both chains, against 576 and 1,581 for
the model's automatically differentiated Lagrangian terms, to which they are tested equal);
a simulator step costs ~40 % fewer instructions with them.

The same factorisations give the impact map / velocity projection
``dq+ = dq - M^{-1} J^T X^{-1} J dq`` and the M-metric Gauss-Newton position step
``d = -M^{-1} J^T X^{-1} r``.

Sliding (Coulomb) contacts (``slide = {chain: s}``, ``s = +1/-1`` the sign of the toe's
tangential velocity along ``surface_tangent``): a sliding toe keeps only its normal row
``n^T E_c`` in the constraint Jacobian ``J``, and its multiplier ``lambda_n`` acts along
``A = (n - mu s t)^T E_c`` (the world force on the toe is ``f_n (n - mu s t)``,
``f_n = -lambda_n``).  The KKT matrix ``[M A^T; J 0]`` is then not symmetric:
``X = J M^{-1} A^T`` is solved by an LU factorisation without pivoting, with the sticking rows
(an SPD leading block) first and the sliding rows last (their pivots vanish exactly at a
Painleve singularity, where every method fails).  The multipliers are returned in the sticking
layout (two world components per pinned toe, ``lam_v = (n - mu s t) lambda_n`` for a sliding
toe), so normal forces, guards and impulses read the same way in every mode.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import casadi as ca
import numpy as np

from catjump_opt.model.contact import ContactMode, surface_normal, surface_tangent
from catjump_opt.model.robot import CHAIN_OFFSET, RobotModel

#: Sliding toes of a mode: ``{chain: s}`` with ``s = +1 / -1`` (empty: every toe sticks).
Slide = Mapping[str, int]


def chol(A: ca.SX) -> ca.SX:
    """Lower Cholesky factor ``L`` (n, n) of a symmetric positive definite SX matrix.

    Each column is scaled by the reciprocal of its pivot (one division per column instead of
    one per entry: divisions are the slowest arithmetic of the compiled steps).
    """
    n = A.shape[0]
    L = [[ca.SX(0) for _ in range(n)] for _ in range(n)]
    for j in range(n):
        s = A[j, j] - sum((L[j][k] ** 2 for k in range(j)), ca.SX(0))
        L[j][j] = ca.sqrt(s)
        inv = L[j][j] / s  # = 1 / L[j][j]; CasADi would fold t * (1 / L) back into t / L
        for i in range(j + 1, n):
            t = A[i, j] - sum((L[i][k] * L[j][k] for k in range(j)), ca.SX(0))
            L[i][j] = t * inv
    return ca.vertcat(*[ca.horzcat(*row) for row in L])


def _reciprocal(d: ca.SX) -> ca.SX:
    """``1 / d`` as an expression that products do not fold back into divisions
    (``x * (1 / d)`` simplifies to ``x / d`` in CasADi; ``x * (d / d^2)`` stays a product)."""
    return d / (d * d)


def chol_solve(L: ca.SX, B: ca.SX) -> ca.SX:
    """Solve ``L L^T Y = B`` by forward and back substitution (B: (n, m)).

    The pivots' reciprocals are formed once (shared by all columns and, through common
    subexpression elimination, by every solve with the same ``L``).
    """
    n = L.shape[0]
    m = B.shape[1]
    inv = [_reciprocal(L[i, i]) for i in range(n)]
    cols = []
    for c in range(m):
        z = [None] * n
        for i in range(n):
            z[i] = (B[i, c] - sum((L[i, k] * z[k] for k in range(i)), ca.SX(0))) * inv[i]
        y = [None] * n
        for i in reversed(range(n)):
            y[i] = (z[i] - sum((L[k, i] * y[k] for k in range(i + 1, n)), ca.SX(0))) * inv[i]
        cols.append(ca.vertcat(*y))
    return ca.horzcat(*cols) if cols else ca.SX(n, 0)


def lu_solve(A: ca.SX, B: ca.SX) -> ca.SX:
    """Solve ``A Y = B`` by a Doolittle LU factorisation without pivoting (A: (n, n), B: (n, m)).

    For the small nonsymmetric Schur complements of sliding contacts, whose leading block is
    SPD (see the module docstring); a zero pivot gives a non-finite result.
    """
    n = A.shape[0]
    U = [[A[i, j] for j in range(n)] for i in range(n)]
    L = [[ca.SX(0) for _ in range(n)] for _ in range(n)]
    inv = [ca.SX(0)] * n
    for j in range(n):
        inv[j] = _reciprocal(U[j][j])
        for i in range(j + 1, n):
            L[i][j] = U[i][j] * inv[j]
            for c in range(j + 1, n):
                U[i][c] = U[i][c] - L[i][j] * U[j][c]
    cols = []
    for c in range(B.shape[1]):
        z = [None] * n
        for i in range(n):
            z[i] = B[i, c] - sum((L[i][k] * z[k] for k in range(i)), ca.SX(0))
        y = [None] * n
        for i in reversed(range(n)):
            y[i] = (z[i] - sum((U[i][k] * y[k] for k in range(i + 1, n)), ca.SX(0))) * inv[i]
        cols.append(ca.vertcat(*y))
    return ca.horzcat(*cols) if cols else ca.SX(n, 0)


class BlockMassSolver:
    """Solves with the block-diagonal mass matrix ``diag(M_F, M_R)`` (two 6x6 SPD blocks)."""

    def __init__(self, M: ca.SX):
        self.LF = chol(M[0:6, 0:6])
        self.LR = chol(M[6:12, 6:12])

    def solve(self, B: ca.SX) -> ca.SX:
        return ca.vertcat(chol_solve(self.LF, B[0:6, :]), chol_solve(self.LR, B[6:12, :]))


class SchurKernels:
    """SX Functions ``(M, J, f, c) -> (y, lam)`` solving ``[M J^T; J 0] [y; lam] = [f; c]``.

    ``lam = X^{-1} (J M^{-1} f - c)``, ``X = J M^{-1} J^T``, ``y = M^{-1} (f - J^T lam)``, with
    ``M`` (12, 12) block diagonal SPD and ``J`` (k, 12) of full row rank.  One Function per
    ``k`` is built on first use (the symbolic factorisations are built once, then every mode
    calls them), so building all 16 modes stays cheap.
    """

    def __init__(self) -> None:
        self._by_k: dict[int, ca.Function] = {}

    def __call__(self, M, J, f, c):
        k = J.shape[0]
        if k not in self._by_k:
            Ms = ca.SX.sym("M", 12, 12)
            Js = ca.SX.sym("J", k, 12)
            fs = ca.SX.sym("f", 12)
            cs = ca.SX.sym("c", k)
            ms = BlockMassSolver(Ms)
            MiJt = ms.solve(Js.T)
            LX = chol(Js @ MiJt)
            Mif = ms.solve(fs)
            lam = chol_solve(LX, Js @ Mif - cs)
            self._by_k[k] = ca.Function(f"schur_{k}", [Ms, Js, fs, cs], [Mif - MiJt @ lam, lam])
        return self._by_k[k](M, J, f, c)

    def unsymmetric(self, M, J, A, f, c):
        """``(y, lam)`` solving ``[M A^T; J 0] [y; lam] = [f; c]`` (``A``, ``J``: (k, 12)).

        ``lam = X^{-1} (J M^{-1} f - c)`` with ``X = J M^{-1} A^T`` by :func:`lu_solve`,
        ``y = M^{-1} (f - A^T lam)``.  One Function per ``k``, built on first use.
        """
        k = J.shape[0]
        key = ("u", k)
        if key not in self._by_k:
            Ms = ca.SX.sym("M", 12, 12)
            Js = ca.SX.sym("J", k, 12)
            As = ca.SX.sym("A", k, 12)
            fs = ca.SX.sym("f", 12)
            cs = ca.SX.sym("c", k)
            ms = BlockMassSolver(Ms)
            MiAt = ms.solve(As.T)
            Mif = ms.solve(fs)
            lam = lu_solve(Js @ MiAt, Js @ Mif - cs)
            self._by_k[key] = ca.Function(f"schur_u_{k}", [Ms, Js, As, fs, cs],
                                          [Mif - MiAt @ lam, lam])
        return self._by_k[key](M, J, A, f, c)


@dataclass(frozen=True)
class ContactRows:
    """Constraint and force rows of the pinned toes of a mode with sliding toes.

    Attributes
    ----------
    J : ndarray, shape (k, 12)
        Constraint rows: two (``x_c``, ``y_c``) per sticking toe (contact order), then one
        normal row ``n^T E_c`` per sliding toe.
    A : ndarray, shape (k, 12)
        Force rows (the generalised force is ``-A^T lam``): equal to ``J`` for sticking toes,
        ``(n - mu s t)^T E_c`` for sliding toes.
    L : ndarray, shape (2 n_contacts, k)
        ``lam_v = L lam``: the multipliers in the sticking layout (world components per toe).
    """

    J: np.ndarray
    A: np.ndarray
    L: np.ndarray


def contact_rows(model: RobotModel, mode: ContactMode, slide: Slide) -> ContactRows:
    """:class:`ContactRows` of ``mode`` with the toes of ``slide`` sliding (``mu`` from
    ``model.env``)."""
    contacts = mode.contacts
    stick = [(i, c, sf) for i, (c, sf) in enumerate(contacts) if not slide.get(c)]
    sliding = [(i, c, sf) for i, (c, sf) in enumerate(contacts) if slide.get(c)]
    k = 2 * len(stick) + len(sliding)
    J, A = np.zeros((k, 12)), np.zeros((k, 12))
    L = np.zeros((2 * len(contacts), k))
    r = 0
    for i, c, _ in stick:
        o = CHAIN_OFFSET[c]
        for a in range(2):
            J[r, o + a] = A[r, o + a] = 1.0
            L[2 * i + a, r] = 1.0
            r += 1
    for i, c, sf in sliding:
        o = CHAIN_OFFSET[c]
        n, t = np.array(surface_normal(sf)), np.array(surface_tangent(sf))
        d = n - model.env.mu(sf) * slide[c] * t
        J[r, o: o + 2] = n
        A[r, o: o + 2] = d
        L[2 * i: 2 * i + 2, r] = d
        r += 1
    return ContactRows(J, A, L)


def chain_bias(q: ca.SX, dq: ca.SX, m, l, a) -> ca.SX:
    """Velocity-product force ``C(q, dq) dq`` (6,) of one chain in closed form [N, N·m].

    A second derivation of the Lagrangian term ``d/dt(dT/d dq) - dT/dq - M ddq`` of
    :func:`catjump_opt.model.lagrange.lagrangian_terms` (which differentiates the kinetic
    energy symbolically, ~790 SX instructions per chain), here ~5x fewer.  With the link
    centres of mass ``p_i = (x, y) + sum_{k<i} l_k e(phi_k) + a_i e(phi_i)``,
    ``e(phi) = (cos phi, sin phi)``, absolute angles ``phi_i = th_1 + ... + th_i`` and
    ``w_k = dphi_k``, the kinetic energy is ``sum_i m_i |J_i dq|^2 / 2 + J_i w_i^2 / 2`` and the
    equations of motion are ``sum_i m_i J_i^T (J_i ddq + b_i) + ...`` with the
    velocity-product accelerations ``b_i = -sum_{k<i} l_k w_k^2 e(phi_k) - a_i w_i^2 e(phi_i)``
    (the rotational Jacobians are constant: no term).  ``J_i^T b_i`` has the components
    ``b_i`` (toe ``x, y``) and ``sum_{k=j..i} r_ik e_perp(phi_k) . b_i`` (joint ``j``),
    ``r_ik = l_k`` (``k < i``), ``a_i`` (``k = i``), ``e_perp = (-sin, cos)``.

    Parameters
    ----------
    q, dq : (6,) SX
        ``[x, y, th1, th2, th3, th4]`` [m, rad] and their rates.
    m, l, a : sequences of 4 float
        Link masses [kg], lengths [m] and centre-of-mass offsets [m].
    """
    phi, w = [], []
    for i in range(4):
        phi.append(q[2 + i] + (phi[-1] if phi else 0))
        w.append(dq[2 + i] + (w[-1] if w else 0))
    cs = [(ca.cos(p), ca.sin(p)) for p in phi]
    # centripetal accelerations l_k w_k^2 e_k and a_i w_i^2 e_i
    bx, by = [], []  # b_i components, times m_i
    acc_x = acc_y = 0
    for i in range(4):
        w2 = w[i] * w[i]
        bxi = -(acc_x + a[i] * w2 * cs[i][0])
        byi = -(acc_y + a[i] * w2 * cs[i][1])
        bx.append(m[i] * bxi)
        by.append(m[i] * byi)
        acc_x = acc_x + l[i] * w2 * cs[i][0]
        acc_y = acc_y + l[i] * w2 * cs[i][1]
    # T_k = e_perp(phi_k) . sum_{i>=k} r_ik m_i b_i
    torque = []
    for k in range(4):
        sx = a[k] * bx[k] + sum((l[k] * bx[i] for i in range(k + 1, 4)), 0)
        sy = a[k] * by[k] + sum((l[k] * by[i] for i in range(k + 1, 4)), 0)
        torque.append(-cs[k][1] * sx + cs[k][0] * sy)
    joints = [sum(torque[j:], 0) for j in range(4)]
    return ca.vertcat(sum(bx, 0), sum(by, 0), *joints)


def chain_mass(q: ca.SX, m, l, a, J) -> ca.SX:
    """Mass matrix (6, 6) of one chain in closed form [kg, kg·m, kg·m²].

    A second derivation of the ``M`` of :func:`catjump_opt.model.lagrange.lagrangian_terms`
    (``sum_i m_i J_i^T J_i + J_i Jw_i^T Jw_i``, ~290 SX instructions per chain), here ~3x
    fewer: in the absolute coordinates ``z = (x, y, phi_1..phi_4)`` (notation of
    :func:`chain_bias`) ``M_z[x, x] = M_z[y, y] = sum_i m_i``,
    ``M_z[x, phi_k] = -S_k sin phi_k``, ``M_z[y, phi_k] = S_k cos phi_k`` with
    ``S_k = m_k a_k + l_k sum_{i>k} m_i``, ``M_z[phi_k, phi_j] = l_k S_j cos(phi_j - phi_k)``
    (``k < j``) and ``M_z[phi_k, phi_k] = m_k a_k^2 + l_k^2 sum_{i>k} m_i + J_k``; the relative
    angles ``phi = L th`` (``L`` lower triangular ones) give ``M = T^T M_z T``, i.e. suffix
    sums over the angle indices.

    Parameters
    ----------
    q : (6,) SX
        ``[x, y, th1, th2, th3, th4]`` [m, rad].
    m, l, a, J : sequences of 4 float
        Link masses [kg], lengths [m], centre-of-mass offsets [m], inertias [kg·m²].
    """
    phi = []
    for i in range(4):
        phi.append(q[2 + i] + (phi[-1] if phi else 0))
    c = [ca.cos(p) for p in phi]
    s = [ca.sin(p) for p in phi]
    tail = [sum(m[i + 1:], 0.0) for i in range(4)]  # mass beyond link k
    S = [m[k] * a[k] + l[k] * tail[k] for k in range(4)]
    mz = [[None] * 4 for _ in range(4)]
    for k in range(4):
        mz[k][k] = ca.SX(m[k] * a[k] ** 2 + l[k] ** 2 * tail[k] + J[k])
        for j in range(k + 1, 4):
            mz[k][j] = mz[j][k] = l[k] * S[j] * (c[j] * c[k] + s[j] * s[k])
    zx = [-S[k] * s[k] for k in range(4)]
    zy = [S[k] * c[k] for k in range(4)]

    def suffix(v):  # suffix sums: entry a is sum_{k>=a} v[k]
        out = [v[3]]
        for k in (2, 1, 0):
            out.insert(0, v[k] + out[0])
        return out

    rows = [suffix(row) for row in mz]           # sum over the second index
    cols = [suffix([rows[k][b] for k in range(4)]) for b in range(4)]  # then the first
    mt = sum(m, 0.0)
    M = ca.SX.zeros(6, 6)
    M[0, 0] = M[1, 1] = mt
    for b, (vx, vy) in enumerate(zip(suffix(zx), suffix(zy), strict=True)):
        M[0, 2 + b] = M[2 + b, 0] = vx
        M[1, 2 + b] = M[2 + b, 1] = vy
        for a_ in range(4):
            M[2 + a_, 2 + b] = cols[b][a_]
    return M


def mass_sx(model: RobotModel, q: ca.SX) -> ca.SX:
    """Block-diagonal ``M(q)`` (12, 12) of both chains by :func:`chain_mass` (the model's
    ``M``)."""
    blocks = []
    for chain in ("F", "R"):
        c = model.params.chain(chain)
        o = CHAIN_OFFSET[chain]
        blocks.append(chain_mass(q[o:o + 6], c.m, c.l, c.a, c.J))
    return ca.diagcat(*blocks)


def bias_sx(model: RobotModel, q: ca.SX, dq: ca.SX) -> ca.SX:
    """``C(q, dq) dq`` (12,) of both chains by :func:`chain_bias` (the model's ``Cdq``)."""
    parts = []
    for chain in ("F", "R"):
        c = model.params.chain(chain)
        o = CHAIN_OFFSET[chain]
        parts.append(chain_bias(q[o:o + 6], dq[o:o + 6], c.m, c.l, c.a))
    return ca.vertcat(*parts)


def _rows_sx(model: RobotModel, mode: ContactMode, slide: Slide, q):
    """``(J, A, L)``: full constraint and force rows ``[J_b; J_c]``, ``[J_b; A_c]`` (SX) and
    the contact multiplier map (DM) of a mode with sliding toes."""
    rows = contact_rows(model, mode, slide)
    Jb = model.Jb(q)
    return ca.vertcat(Jb, ca.DM(rows.J)), ca.vertcat(Jb, ca.DM(rows.A)), ca.DM(rows.L)


def _jacobian(model: RobotModel, mode: ContactMode, q):
    return ca.vertcat(model.Jb(q), ca.DM(model.contact_jacobian(mode)))


def forward_dynamics_sx(model: RobotModel, mode: ContactMode,
                        kernels: SchurKernels | None = None,
                        slide: Slide | None = None) -> ca.Function:
    """``(q, dq, tau) -> (ddq (12), lam_b (3), lam_v (2k))`` as one SX Function.

    Same equations and sign conventions as ``model.forward_dynamics(mode)``.  With ``slide``
    (non-empty) the toes it names slide (module docstring); ``lam_v`` keeps the sticking layout
    (two world components per pinned toe, ``f = -lam_v``).
    """
    kernels = kernels or SchurKernels()
    if slide:
        return _forward_dynamics_slide(model, mode, kernels, slide)
    q = ca.SX.sym("q", 12)
    dq = ca.SX.sym("dq", 12)
    tau = ca.SX.sym("tau", 6)
    J = _jacobian(model, mode, q)
    f = (ca.DM(model.B) @ tau - ca.DM(model.friction_vector(mode)) * dq
         - bias_sx(model, q, dq) - model.G(q))
    c = ca.vertcat(-model.dJb_dq(q, dq), ca.SX.zeros(J.shape[0] - 3, 1))
    ddq, lam = kernels(mass_sx(model, q), J, f, c)
    return ca.Function(f"fd_sx_{mode.ident}", [q, dq, tau], [ddq, lam[:3], lam[3:]],
                       ["q", "dq", "tau"], ["ddq", "lam_b", "lam_v"], {"cse": True})


def _forward_dynamics_slide(model: RobotModel, mode: ContactMode, kernels: SchurKernels,
                            slide: Slide) -> ca.Function:
    q = ca.SX.sym("q", 12)
    dq = ca.SX.sym("dq", 12)
    tau = ca.SX.sym("tau", 6)
    J, A, L = _rows_sx(model, mode, slide, q)
    f = (ca.DM(model.B) @ tau - ca.DM(model.friction_vector(mode)) * dq
         - bias_sx(model, q, dq) - model.G(q))
    c = ca.vertcat(-model.dJb_dq(q, dq), ca.SX.zeros(J.shape[0] - 3, 1))
    ddq, lam = kernels.unsymmetric(mass_sx(model, q), J, A, f, c)
    return ca.Function(f"fd_sx_{slide_ident(mode, slide)}", [q, dq, tau],
                       [ddq, lam[:3], L @ lam[3:]], ["q", "dq", "tau"],
                       ["ddq", "lam_b", "lam_v"], {"cse": True})


def slide_ident(mode: ContactMode, slide: Slide) -> str:
    """Identifier of a mode with sliding toes, e.g. ``'R_wall_slide_Rn'``."""
    tags = "".join(f"{c}{'p' if s > 0 else 'n'}" for c, s in sorted(slide.items()) if s)
    return f"{mode.ident}_slide_{tags}" if tags else mode.ident


def impact_sx(model: RobotModel, mode_after: ContactMode,
              kernels: SchurKernels | None = None,
              slide: Slide | None = None) -> ca.Function:
    """``(q, dq_minus) -> (dq_plus, Lambda_b, Lambda_v)`` (perfectly inelastic, eq. 17-19).

    ``[M J^T; J 0] [dq+; Lambda] = [M dq-; 0]``.  With ``slide``: a sliding impact of the toes
    it names (normal velocity to zero, tangential impulse ``-mu s Lambda_n``):
    ``[M A^T; J 0] [dq+; Lambda] = [M dq-; 0]``, ``Lambda_v`` in the sticking layout.
    """
    kernels = kernels or SchurKernels()
    if slide:
        q = ca.SX.sym("q", 12)
        dqm = ca.SX.sym("dq_minus", 12)
        J, A, L = _rows_sx(model, mode_after, slide, q)
        M = mass_sx(model, q)
        dqp, Lam = kernels.unsymmetric(M, J, A, M @ dqm, ca.SX.zeros(J.shape[0], 1))
        return ca.Function(f"impact_sx_{slide_ident(mode_after, slide)}", [q, dqm],
                           [dqp, Lam[:3], L @ Lam[3:]], {"cse": True})
    q = ca.SX.sym("q", 12)
    dqm = ca.SX.sym("dq_minus", 12)
    J = _jacobian(model, mode_after, q)
    M = mass_sx(model, q)
    dqp, Lam = kernels(M, J, M @ dqm, ca.SX.zeros(J.shape[0], 1))
    return ca.Function(f"impact_sx_{mode_after.ident}", [q, dqm], [dqp, Lam[:3], Lam[3:]],
                       {"cse": True})


def projection_sx(model: RobotModel, mode: ContactMode, residual, n_iter: int = 1,
                  kernels: SchurKernels | None = None,
                  slide: Slide | None = None) -> ca.Function:
    """``x (24) -> x`` projected onto the constraints of ``mode`` (see :mod:`.projection`).

    ``residual(q)`` gives the position residual rows matching ``[J_b; J_v]``.  Positions:
    ``[M J^T; J 0] [d; mu] = [0; -r]``, ``q += d`` (``n_iter`` times); velocities: the impact
    map with the same ``J``.  With ``slide`` the sliding toes keep only their normal rows
    (``J`` of :func:`contact_rows`; ``residual`` must match it): the projection stays the
    symmetric, least-kinetic-energy one (no friction acts in a projection).
    """
    kernels = kernels or SchurKernels()
    x = ca.SX.sym("x", 24)
    q, dq = x[:12], x[12:]

    def jac(qq):
        return _rows_sx(model, mode, slide, qq)[0] if slide else _jacobian(model, mode, qq)

    for _ in range(n_iter):
        J = jac(q)
        d, _ = kernels(mass_sx(model, q), J, ca.SX.zeros(12, 1), -residual(q))
        q = q + d
    J = jac(q)
    M = mass_sx(model, q)
    dq, _ = kernels(M, J, M @ dq, ca.SX.zeros(J.shape[0], 1))
    name = slide_ident(mode, slide) if slide else mode.ident
    return ca.Function(f"project_sx_{name}", [x], [ca.vertcat(q, dq)], {"cse": True})


def friction_solve_sx(model: RobotModel, mode: ContactMode,
                      kernels: SchurKernels | None = None,
                      slide: Slide | None = None) -> ca.Function:
    """The linear solve of a Rosenbrock-W step with the joint friction as its stiff part.

    ``(x0 (24), hg, r (24), s (24)) -> (I - hg T)^-1 (r + T s)`` [same units as ``r``] with
    ``T`` the friction block of the Jacobian of the constrained dynamics at ``x0``:
    ``T = [[0, 0], [0, -W D]]``, ``D = diag(friction_vector(mode))`` [N·m·s/rad] and
    ``W = M^-1 - M^-1 J^T X^-1 J M^-1`` the constrained inverse inertia of ``mode``
    (``hg`` [s] is the step length times the method's ``gamma``).

    With ``W_g`` the constrained inverse of ``M + hg D`` (the same KKT form as the
    dynamics, with a heavier but still block-diagonal SPD mass matrix),
    ``(I + hg W D)^-1 W = W_g``, so the velocity rows are
    ``r_v - W_g D (hg r_v + s_v)``: one Schur solve, no 12x12 factorisation; the position
    rows (``T`` has none) are ``r_q``.
    """
    kernels = kernels or SchurKernels()
    x0 = ca.SX.sym("x0", 24)
    hg = ca.SX.sym("hg")
    r = ca.SX.sym("r", 24)
    s = ca.SX.sym("s", 24)
    q = x0[:12]
    dvec = [float(v) for v in model.friction_vector(mode)]
    D = ca.diag(ca.DM(dvec))
    Mg = mass_sx(model, q) + hg * D
    g = ca.DM(dvec) * (hg * r[12:] + s[12:])
    if slide:
        J, A, _ = _rows_sx(model, mode, slide, q)
        a, _ = kernels.unsymmetric(Mg, J, A, g, ca.SX.zeros(J.shape[0], 1))
    else:
        J = _jacobian(model, mode, q)
        a, _ = kernels(Mg, J, g, ca.SX.zeros(J.shape[0], 1))
    name = slide_ident(mode, slide) if slide else mode.ident
    return ca.Function(f"friction_solve_{name}", [x0, hg, r, s],
                       [ca.vertcat(r[:12], r[12:] - a)], ["x0", "hg", "r", "s"], ["k"])
