"""One classical RK4 step with an input that varies linearly over the step."""

from __future__ import annotations

from collections.abc import Callable

import casadi as ca


def linear_input_rk4(f: Callable, nx: int, nu: int, name: str = "rk4") -> ca.Function:
    """``(x (nx), u0 (nu), u1 (nu), h) -> x(h)`` for ``x' = f(x, u)``, ``u`` linear from u0 to u1.

    Parameters
    ----------
    f : callable
        ``f(x, u) -> x'`` on CasADi MX (e.g. a robot's explicit forward dynamics).
    nx, nu : int
        State and input sizes.
    """
    x = ca.MX.sym("x", nx)
    u0 = ca.MX.sym("u0", nu)
    u1 = ca.MX.sym("u1", nu)
    h = ca.MX.sym("h")
    um = 0.5 * (u0 + u1)
    k1 = f(x, u0)
    k2 = f(x + 0.5 * h * k1, um)
    k3 = f(x + 0.5 * h * k2, um)
    k4 = f(x + h * k3, u1)
    return ca.Function(name, [x, u0, u1, h], [x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])
