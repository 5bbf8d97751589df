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

The same factorisations give the impact map / velocity projection
``dq+ = dq - M^{-1} J^T X^{-1} J dq`` and the M-metric Gauss-Newton position step
``d = -M^{-1} J^T X^{-1} r``.
"""

from __future__ import annotations

import casadi as ca

from catjump_opt.model.contact import ContactMode
from catjump_opt.model.robot import RobotModel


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


def _jacobian(model: RobotModel, mode: ContactMode, q):
    return ca.vertcat(model.Jb(q), ca.DM(model.contact_jacobian(mode)))


def forward_dynamics_sx(model: RobotModel, mode: ContactMode,
                        kernels: SchurKernels | None = None) -> ca.Function:
    """``(q, dq, tau) -> (ddq (12), lam_b (3), lam_v (2k))`` as one SX Function.

    Same equations and sign conventions as ``model.forward_dynamics(mode)``.
    """
    kernels = kernels or SchurKernels()
    q = ca.SX.sym("q", 12)
    dq = ca.SX.sym("dq", 12)
    tau = ca.SX.sym("tau", 6)
    J = _jacobian(model, mode, q)
    f = (ca.DM(model.B) @ tau - ca.DM(model.friction_vector(mode)) * dq
         - model.Cdq(q, dq) - model.G(q))
    c = ca.vertcat(-model.dJb_dq(q, dq), ca.SX.zeros(J.shape[0] - 3, 1))
    ddq, lam = kernels(model.M(q), J, f, c)
    return ca.Function(f"fd_sx_{mode.ident}", [q, dq, tau], [ddq, lam[:3], lam[3:]],
                       ["q", "dq", "tau"], ["ddq", "lam_b", "lam_v"], {"cse": True})


def impact_sx(model: RobotModel, mode_after: ContactMode,
              kernels: SchurKernels | None = None) -> ca.Function:
    """``(q, dq_minus) -> (dq_plus, Lambda_b, Lambda_v)`` (perfectly inelastic, eq. 17-19).

    ``[M J^T; J 0] [dq+; Lambda] = [M dq-; 0]``.
    """
    kernels = kernels or SchurKernels()
    q = ca.SX.sym("q", 12)
    dqm = ca.SX.sym("dq_minus", 12)
    J = _jacobian(model, mode_after, q)
    M = model.M(q)
    dqp, Lam = kernels(M, J, M @ dqm, ca.SX.zeros(J.shape[0], 1))
    return ca.Function(f"impact_sx_{mode_after.ident}", [q, dqm], [dqp, Lam[:3], Lam[3:]],
                       {"cse": True})


def projection_sx(model: RobotModel, mode: ContactMode, residual, n_iter: int = 1,
                  kernels: SchurKernels | None = None) -> ca.Function:
    """``x (24) -> x`` projected onto the constraints of ``mode`` (see :mod:`.projection`).

    ``residual(q)`` gives the position residual rows matching ``[J_b; J_v]``.  Positions:
    ``[M J^T; J 0] [d; mu] = [0; -r]``, ``q += d`` (``n_iter`` times); velocities: the impact
    map with the same ``J``.
    """
    kernels = kernels or SchurKernels()
    x = ca.SX.sym("x", 24)
    q, dq = x[:12], x[12:]
    for _ in range(n_iter):
        J = _jacobian(model, mode, q)
        d, _ = kernels(model.M(q), J, ca.SX.zeros(12, 1), -residual(q))
        q = q + d
    J = _jacobian(model, mode, q)
    M = model.M(q)
    dq, _ = kernels(M, J, M @ dq, ca.SX.zeros(J.shape[0], 1))
    return ca.Function(f"project_sx_{mode.ident}", [x], [ca.vertcat(q, dq)], {"cse": True})


def friction_solve_sx(model: RobotModel, mode: ContactMode,
                      kernels: SchurKernels | None = None) -> ca.Function:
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
    J = _jacobian(model, mode, q)
    Mg = model.M(q) + hg * D
    g = ca.DM(dvec) * (hg * r[12:] + s[12:])
    a, _ = kernels(Mg, J, g, ca.SX.zeros(J.shape[0], 1))
    return ca.Function(f"friction_solve_{mode.ident}", [x0, hg, r, s],
                       [ca.vertcat(r[:12], r[12:] - a)], ["x0", "hg", "r", "s"], ["k"])
