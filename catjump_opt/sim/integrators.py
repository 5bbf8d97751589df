"""One-step integrators around CasADi ``integrator`` objects.

For each mode the dynamics ``f(x, u)`` are time-scaled, ``dx/ds = h f(x, u)`` on ``s in [0, 1]``,
so a single CasADi integrator object integrates any step length ``h`` with ``u`` held constant
(``p = [u; h]``).  Schemes:

* ``"cvodes"``: variable-order BDF/Adams (SUNDIALS) with ``abstol``/``reltol``;
* ``"rk"``: classical fixed-step RK4 with ``n_substeps`` sub-steps per call;
* ``"collocation"``: fixed-step Legendre collocation (``degree``) with ``n_substeps`` elements.

Fixed-step schemes re-integrating a shorter step (event location) use ``n_substeps`` sub-steps
of that shorter step, so they are at least as accurate there as on the full step.
The step Function also returns the mode's guard values at the end state, so an accepted step
costs a single CasADi call.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from catjump_opt.errors import ConfigError

METHODS = ("cvodes", "rk", "collocation")


@dataclass(frozen=True)
class IntegratorOptions:
    """Choice and tolerances of the per-step integrator.

    Parameters
    ----------
    method : {"cvodes", "rk", "collocation"}
        Scheme (see module docstring).
    abstol, reltol : float
        CVODES tolerances.
    n_substeps : int
        Sub-steps (RK4) or finite elements (collocation) per integrator call.
    degree : int
        Collocation degree.
    """

    method: str = "cvodes"
    abstol: float = 1e-10
    reltol: float = 1e-10
    n_substeps: int = 1
    degree: int = 3

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ConfigError("integrator.method",
                              f"unknown method {self.method!r}; expected one of {METHODS}")
        if not (self.abstol > 0 and self.reltol > 0):
            raise ConfigError("integrator.abstol", "tolerances must be > 0")
        if int(self.n_substeps) != self.n_substeps or self.n_substeps < 1:
            raise ConfigError("integrator.n_substeps",
                              f"must be an integer >= 1, got {self.n_substeps!r}")
        if self.degree < 1:
            raise ConfigError("integrator.degree", f"must be >= 1, got {self.degree!r}")

    def casadi_options(self) -> dict:
        if self.method == "cvodes":
            return {"abstol": self.abstol, "reltol": self.reltol, "max_num_steps": 100000,
                    "show_eval_warnings": False}
        if self.method == "rk":
            return {"number_of_finite_elements": int(self.n_substeps), "simplify": True}
        return {"number_of_finite_elements": int(self.n_substeps),
                "interpolation_order": int(self.degree), "simplify": True,
                "rootfinder": "fast_newton"}


class Stepper:
    """Integrates one mode over a step of length ``h`` with ``u`` held.

    Parameters
    ----------
    dynamics : casadi.Function
        ``(x (nx,), u (nu,)) -> xdot (nx,)``.
    guard_fn : casadi.Function or None
        ``(x, u) -> g (k,)``, all guards of the mode stacked; ``None`` if the mode has none.
    options : IntegratorOptions
    name : str
        Used in CasADi function names.
    project_fn : casadi.Function or None
        ``x -> x`` applied to the end state inside the same call (before the guards).
    """

    def __init__(self, dynamics: ca.Function, guard_fn: ca.Function | None,
                 options: IntegratorOptions, name: str = "mode",
                 project_fn: ca.Function | None = None):
        nx = dynamics.size1_in(0) * dynamics.size2_in(0)
        nu = dynamics.size1_in(1) * dynamics.size2_in(1)
        self.nx, self.nu = nx, nu
        x = ca.MX.sym("x", nx)
        p = ca.MX.sym("p", nu + 1)
        u, h = p[:nu], p[nu]
        ode = h * ca.reshape(dynamics(ca.reshape(x, dynamics.size_in(0)),
                                      ca.reshape(u, dynamics.size_in(1))), nx, 1)
        safe = "".join(c if c.isalnum() else "_" for c in name)
        integ = ca.integrator(f"I_{safe}", options.method, {"x": x, "p": p, "ode": ode},
                              0.0, 1.0, options.casadi_options())
        x0 = ca.MX.sym("x0", nx)
        uu = ca.MX.sym("u", nu)
        hh = ca.MX.sym("h")
        xf = integ(x0=x0, p=ca.vertcat(uu, hh))["xf"]
        if project_fn is not None:
            xf = ca.vec(project_fn(xf))
        outs = [xf]
        if guard_fn is not None:
            outs += [ca.vec(guard_fn(x0, uu)), ca.vec(guard_fn(xf, uu))]
        else:
            outs += [ca.MX(0, 1), ca.MX(0, 1)]
        self._step = ca.Function(f"step_{safe}", [x0, uu, hh], outs, {"cse": True})
        self._guards = guard_fn

    def step(self, x: np.ndarray, u: np.ndarray,
             h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Integrate from ``x`` over ``h`` [s].

        Returns
        -------
        x_end : ndarray (nx,)
        g_start, g_end : ndarray (k,)
            Guards at ``(x, u)`` and at ``(x_end, u)``.

        Raises ``RuntimeError`` if the CasADi integrator fails.
        """
        xf, g0, g1 = self._step.call([ca.DM(x), ca.DM(u), ca.DM(h)])
        return xf.full().ravel(), g0.full().ravel(), g1.full().ravel()

    def guards(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Guard values at ``x`` (k,)."""
        if self._guards is None:
            return np.zeros(0)
        return np.asarray(self._guards.call([ca.DM(x), ca.DM(u)])[0].full()).ravel()


def stack_guards(guards, nx: int, nu: int, name: str) -> ca.Function | None:
    """One CasADi Function ``(x, u) -> [g_1; ...; g_k]`` from CasADi guard Functions.

    Python-callable guards are wrapped with :class:`casadi.Callback`-free evaluation: they are
    not supported inside the step Function and make this return ``None`` (the engine then
    evaluates guards separately).
    """
    if not guards:
        return None
    if not all(isinstance(g.fn, ca.Function) for g in guards):
        return None
    x = ca.MX.sym("x", nx)
    u = ca.MX.sym("u", nu)
    vals = []
    for g in guards:
        f = g.fn
        xi = ca.reshape(x, f.size_in(0))
        ui = ca.reshape(u, f.size_in(1)) if f.n_in() > 1 else None
        out = f(xi, ui) if ui is not None else f(xi)
        if out.numel() != 1:
            raise ConfigError(f"guard[{g.name}].fn", f"must return a scalar, got {out.shape}")
        vals.append(out)
    safe = "".join(c if c.isalnum() else "_" for c in name)
    return ca.Function(f"guards_{safe}", [x, u], [ca.vertcat(*vals)], {"cse": True})
