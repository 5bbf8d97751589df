"""One classical RK4 step with an input that varies linearly over the step."""

from __future__ import annotations

from collections.abc import Callable

import casadi as ca


def linear_input_rk4(f: Callable, nx: int, nu: int, name: str = "rk4",
                     n_p: int | None = None, sym=ca.MX) -> ca.Function:
    """``(x (nx), u0 (nu), u1 (nu), h) -> x(h)`` for ``x' = f(x, u)``, ``u`` linear from u0 to u1.

    Parameters
    ----------
    f : callable
        ``f(x, u) -> x'`` on CasADi symbols of type ``sym`` (e.g. a robot's explicit forward
        dynamics); with ``n_p`` given, ``f(x, u, p) -> x'``.
    nx, nu : int
        State and input sizes.
    n_p : int, optional
        Size of a parameter input ``p``: the step is then ``(x, u0, u1, h, p) -> x(h)``.
    sym : casadi.MX or casadi.SX
        Symbol type (SX for an ``f`` that calls compiled Functions: cheaper to evaluate).
    """
    x = sym.sym("x", nx)
    u0 = sym.sym("u0", nu)
    u1 = sym.sym("u1", nu)
    h = sym.sym("h")
    extra = [] if n_p is None else [sym.sym("p", n_p)]
    um = 0.5 * (u0 + u1)
    k1 = f(x, u0, *extra)
    k2 = f(x + 0.5 * h * k1, um, *extra)
    k3 = f(x + 0.5 * h * k2, um, *extra)
    k4 = f(x + h * k3, u1, *extra)
    return ca.Function(name, [x, u0, u1, h, *extra],
                       [x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])
