"""Problem builders shared by the tests of catjump_opt.ocp (literature test problems)."""

from __future__ import annotations

import casadi as ca
import numpy as np

from catjump_opt.ocp import LinkSpec, PathConstraint, PhaseSpec, ProblemSpec, continuity

INF = np.inf
L_BD = 1.0 / 9.0  # Bryson-Denham position limit l
G0 = 9.80665


def double_integrator(name: str, n: int, duration: tuple[float, float], *, x_max: float = INF,
                      x0=None, xf=None, **kw) -> PhaseSpec:
    """x'' = u with cost int u^2/2; states (x, v), control u."""
    return PhaseSpec(
        name=name, x_names=("x", "v"), u_names=("u",),
        dynamics=lambda x, u, z, p: ca.vertcat(x[1], u[0]),
        n_intervals=n, duration=duration,
        x_bounds=([-INF, -INF], [x_max, INF]),
        x0_bounds=None if x0 is None else (x0[0], x0[1]),
        xf_bounds=None if xf is None else (xf[0], xf[1]),
        running_cost=lambda x, u, z, p: u[0] ** 2 / 2, **kw)


def bryson_denham(n: int = 40, **kw) -> ProblemSpec:
    """One-phase Bryson-Denham: x(0)=0, v(0)=1, x(1)=0, v(1)=-1, x <= 1/9; J* = 4/(9 l) = 4."""
    ph = double_integrator("arc", n, (1.0, 1.0), x_max=L_BD,
                           x0=([0, 1], [0, 1]), xf=([0, -1], [0, -1]), **kw)
    return ProblemSpec((ph,))


def bryson_denham_3(n: int = 12) -> ProblemSpec:
    """Bryson-Denham split into free-arc / constrained-arc / free-arc phases.

    Phase ``on`` keeps x = l, v = 0 (as bounds), the durations are free and sum to 1.
    Analytic: durations 3l, 1-6l, 3l = 1/3 each, J = 4.
    """
    a = double_integrator("rise", n, (0.05, 1.0), x_max=L_BD, x0=([0, 1], [0, 1]),
                          xf=([L_BD, -INF], [L_BD, INF]))
    b = PhaseSpec(name="on", x_names=("x", "v"), u_names=("u",),
                  dynamics=lambda x, u, z, p: ca.vertcat(x[1], u[0]), n_intervals=n,
                  duration=(0.05, 1.0), x_bounds=([L_BD, 0.0], [L_BD, 0.0]),
                  running_cost=lambda x, u, z, p: u[0] ** 2 / 2)
    c = double_integrator("fall", n, (0.05, 1.0), x_max=L_BD, xf=([0, -1], [0, -1]))
    return ProblemSpec((a, b, c), links=(continuity("rise", "on", 2),
                                         continuity("on", "fall", 2)),
                       total_duration=(1.0, 1.0))


def brachistochrone(n: int = 20) -> ProblemSpec:
    """dymos statement: (0, 10) -> x = 10, y = 5, v0 = 0, min t_f; t_f = 1.8016 s."""
    ph = PhaseSpec(
        name="slide", x_names=("x", "y", "v"), u_names=("theta",),
        dynamics=lambda s, u, z, p: ca.vertcat(s[2] * ca.sin(u[0]), -s[2] * ca.cos(u[0]),
                                               G0 * ca.cos(u[0])),
        n_intervals=n, duration=(0.5, 10.0),
        u_bounds=([np.deg2rad(0.01)], [np.deg2rad(179.9)]),
        x0_bounds=([0, 10, 0], [0, 10, 0]), xf_bounds=([10, 5, -INF], [10, 5, INF]),
        terminal_cost=lambda x0, xf, p, T: T)
    return ProblemSpec((ph,))


def lq(n: int, horizon: float = 2.0) -> ProblemSpec:
    """min 1/2 int (x^2 + u^2), x' = u, x(0) = 1, x(T) free.

    Closed form: x = cosh(T - t)/cosh(T), u = -tanh(T - t) x, J = tanh(T)/2.
    """
    ph = PhaseSpec(name="lq", x_names=("x",), u_names=("u",), dynamics=lambda x, u, z, p: u,
                   n_intervals=n, duration=(horizon, horizon), x0_bounds=([1.0], [1.0]),
                   running_cost=lambda x, u, z, p: (x[0] ** 2 + u[0] ** 2) / 2)
    return ProblemSpec((ph,))


def jump_problem(target: float, w_max: float = INF) -> ProblemSpec:
    """Rest on [0,1], velocity jump w >= 0 at t = 1, then reach (target, 0) at t = 2.

    Minimum-energy transfer on a unit interval from (0, w) to (target, 0) costs
    J(w) = 6 d^2 - 6 d e + 2 e^2 with d = target - w, e = -w.
    """
    a = double_integrator("rest", 6, (1.0, 1.0), x0=([0, 0], [0, 0]), xf=([0, 0], [0, 0]))
    b = double_integrator("go", 12, (1.0, 1.0), xf=([target, 0], [target, 0]))
    link = LinkSpec(name="kick", before="rest", after="go",
                    fn=lambda xf, pb, x0, pa, w: x0 - ca.vertcat(xf[0], xf[1] + w[0]),
                    lb=[0, 0], ub=[0, 0], w_names=("dv",), w_bounds=([0.0], [w_max]))
    return ProblemSpec((a, b), links=(link,))


def pendulum_dae(n: int, theta0: float, horizon: float, length: float = 1.0) -> ProblemSpec:
    """Point-mass pendulum in Cartesian coordinates with the rod-tension multiplier.

    x = (px, py, vx, vy), z = (ax, ay, lam); path equalities (index-reduced DAE):
    ax + lam px = 0, ay + lam py + g = 0, px ax + py ay + vx^2 + vy^2 = 0.
    """
    def eqs(x, u, z, p):
        return ca.vertcat(z[0] + z[2] * x[0], z[1] + z[2] * x[1] + G0,
                          x[0] * z[0] + x[1] * z[1] + x[2] ** 2 + x[3] ** 2)

    x0 = [length * np.sin(theta0), -length * np.cos(theta0), 0.0, 0.0]
    ph = PhaseSpec(name="swing", x_names=("px", "py", "vx", "vy"), u_names=(),
                   z_names=("ax", "ay", "lam"),
                   dynamics=lambda x, u, z, p: ca.vertcat(x[2], x[3], z[0], z[1]),
                   n_intervals=n, duration=(horizon, horizon), x0_bounds=(x0, x0),
                   path=(PathConstraint("rod", eqs, 0.0, 0.0),))
    return ProblemSpec((ph,))
