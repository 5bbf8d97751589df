"""Helpers shared by the jump tests (a reference motion independent of the collocation)."""

from __future__ import annotations

import casadi as ca
import numpy as np


def integrate_under_ramp(pm, x0, grid, a, b, p=None) -> np.ndarray:
    """The phase's forward dynamics integrated by CVODES (tolerances 1e-12) from ``x0``
    under the torques ``a + b t`` [N·m]; rows: the states at ``grid`` [s] (``grid[0] = 0``)."""
    n = pm.n
    x = ca.MX.sym("x", 2 * n)
    t = ca.MX.sym("t")
    fd = pm.view.forward_dynamics(pm.mode)
    tau = ca.DM(a) + ca.DM(b) * t
    p = [] if p is None else p
    ode = {"x": ca.vertcat(x, t), "ode": ca.vertcat(x[n:], fd(x[:n], x[n:], tau, p)[0], 1)}
    F = ca.integrator("F", "cvodes", ode, 0.0, list(grid[1:]),
                      {"abstol": 1e-12, "reltol": 1e-12})
    xs = np.array(F(x0=np.concatenate([x0, [0.0]]))["xf"]).T
    return np.vstack([np.asarray(x0, dtype=float), xs[:, : 2 * n]])
