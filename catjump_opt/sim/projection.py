"""Projection of a mechanical state ``x = [q; dq]`` onto holonomic constraints ``c(q) = 0``.

Positions: Gauss-Newton steps in the metric of the mass matrix,
``q <- q + d`` with ``d = argmin 1/2 d^T M d  s.t.  c(q) + J(q) d = 0``, i.e. the KKT system
``[M J^T; J 0] [d; mu] = [0; -c]`` (``n_iter`` fixed iterations; quadratic convergence, so two
iterations take a drift of 1e-6 m to round-off).

Velocities: the M-orthogonal projection onto the null space of ``J``,
``dq <- argmin 1/2 (dq' - dq)^T M (dq' - dq)  s.t.  J dq' = 0``, i.e.
``[M J^T; J 0] [dq'; mu] = [M dq; 0]``; it removes the constraint-violating part of the velocity
with the least kinetic-energy change (it is the same map as a perfectly inelastic impact).
"""

from __future__ import annotations

from collections.abc import Callable

import casadi as ca


def _kkt(M, J):
    k = J.shape[0]
    return ca.vertcat(ca.horzcat(M, J.T), ca.horzcat(J, ca.MX.zeros(k, k)))


def build_projection(
    nq: int,
    mass: Callable[[ca.MX], ca.MX],
    residual: Callable[[ca.MX], ca.MX],
    jacobian: Callable[[ca.MX], ca.MX] | None = None,
    n_iter: int = 2,
    name: str = "project",
) -> ca.Function:
    """A CasADi Function ``x (2 nq) -> x_projected (2 nq)``.

    Parameters
    ----------
    nq : int
        Number of generalised coordinates.
    mass : callable
        ``q (nq,) -> M (nq, nq)`` symmetric positive definite (MX in, MX out).
    residual : callable
        ``q -> c(q) (k,)``; ``k = 0`` gives the identity.
    jacobian : callable or None
        ``q -> dc/dq (k, nq)``; ``None`` differentiates ``residual`` with CasADi.  An explicit
        Jacobian may carry rows whose residual is identically zero (a coordinate held fixed
        by the position step, constrained only at velocity level).
    n_iter : int
        Gauss-Newton iterations on the positions.
    name : str
        Function name.
    """
    x = ca.MX.sym("x", 2 * nq)
    q, dq = x[:nq], x[nq:]
    qs = ca.MX.sym("q", nq)
    r_sym = residual(qs)
    if r_sym.numel() == 0:
        return ca.Function(name, [x], [x])
    J_sym = jacobian(qs) if jacobian is not None else ca.jacobian(r_sym, qs)
    rfun = ca.Function(f"{name}_c", [qs], [r_sym, J_sym])
    k = r_sym.numel()
    for _ in range(n_iter):
        r, J = rfun(q)
        sol = ca.solve(_kkt(mass(q), J), ca.vertcat(ca.MX.zeros(nq, 1), -r), "qr")
        q = q + sol[:nq]
    _, J = rfun(q)
    M = mass(q)
    sol = ca.solve(_kkt(M, J), ca.vertcat(M @ dq, ca.MX.zeros(k, 1)), "qr")
    return ca.Function(name, [x], [ca.vertcat(q, sol[:nq])], {"cse": True})


def constraint_residuals(
    nq: int, residual: Callable[[ca.MX], ca.MX],
    jacobian: Callable[[ca.MX], ca.MX] | None = None, name: str = "drift"
) -> ca.Function:
    """``x -> (|c(q)|_inf, |J(q) dq|_inf)``: position and velocity drift of a state.

    ``jacobian`` (``q -> J``) defaults to the derivative of ``residual``.
    """
    q = ca.MX.sym("q", nq)
    dq = ca.MX.sym("dq", nq)
    r = residual(q)
    if r.numel() == 0:
        return ca.Function(name, [ca.vertcat(q, dq)], [ca.MX(0), ca.MX(0)])
    v = jacobian(q) @ dq if jacobian is not None else ca.jtimes(r, q, dq)
    inner = ca.Function(f"{name}_qdq", [q, dq], [ca.norm_inf(r), ca.norm_inf(v)])
    x = ca.MX.sym("x", 2 * nq)
    return ca.Function(name, [x], inner(x[:nq], x[nq:]))
