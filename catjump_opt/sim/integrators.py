"""One-step integrators around CasADi ``integrator`` objects.

For each mode the dynamics ``f(x, u)`` are time-scaled, ``dx/ds = h f(x, u)`` on ``s in [0, 1]``,
so a single CasADi integrator object integrates any step length ``h`` with ``u`` held constant
(``p = [u; h]``).  Schemes:

* ``"cvodes"``: variable-order BDF/Adams (SUNDIALS) with ``abstol``/``reltol``;
* ``"rk"``: classical fixed-step RK4 with ``n_substeps`` sub-steps per call;
* ``"collocation"``: fixed-step Legendre collocation (``degree``) with ``n_substeps`` elements;
* ``"rk4"``: the same classical RK4 as ``"rk"`` but written out as one MX expression fused with
  the projection and the guards (no CasADi integrator object); optionally JIT-compiled with
  ``jit=True`` (needs a C compiler; the generated files are temporary and removed).  On the robot
  it is ~3x cheaper per step than ``"rk"`` without JIT.
* ``"rosw"``: the Rosenbrock-W method ROS34PW2 (order 3, L-stable, 4 stages) written out and
  fused like ``"rk4"``, with the mode's ``stiff`` solve (:class:`~catjump_opt.sim.system.Mode`)
  as the linear part: linearly implicit in the stiff directions (the robot: the joint friction),
  explicit elsewhere, no Newton iterations.  Stable at steps where RK4 diverges (the robot's
  friction time constants are ~0.3 ms: RK4 needs <= 0.9 ms, ``"rosw"`` runs at 1 ms and longer).

Fixed-step schemes re-integrating a shorter step (event location) use ``n_substeps`` sub-steps
of that shorter step, so they are at least as accurate there as on the full step.
The step Function also returns the mode's guard values at the end state, so an accepted step
costs a single CasADi call.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass

import casadi as ca
import numpy as np

from catjump_opt.errors import ConfigError

METHODS = ("cvodes", "rk", "collocation", "rk4", "rosw")

#: ROS34PW2 (Rang & Angermann, BIT 45 (2005) 761-787): a 4-stage Rosenbrock-W method of
#: order 3 for *any* approximate Jacobian ``T`` (W-method), L-stable and stiffly accurate.
#: Hairer-Wanner form: ``(I - h gamma T) k_i = h f(x0 + sum_j A_ij k_j) + h T sum_j G_ij k_j``,
#: ``x1 = x0 + sum_i b_i k_i``.
ROS34PW2_GAMMA = 4.3586652150845900e-01
ROS34PW2_A = ((), (8.7173304301691801e-01,),
              (8.4457060015369423e-01, -1.1299064236397981e-01),
              (0.0, 0.0, 1.0))
ROS34PW2_G = ((), (-8.7173304301691801e-01,),
              (-9.0338057013044082e-01, 5.4180672388095326e-02),
              (2.4212380706095346e-01, -1.2232505839045147e+00, 5.4526025533510214e-01))
ROS34PW2_B = (2.4212380706095346e-01, -1.2232505839045147e+00, 1.5452602553351023e+00,
              4.3586652150845900e-01)


@dataclass(frozen=True)
class IntegratorOptions:
    """Choice and tolerances of the per-step integrator.

    Parameters
    ----------
    method : {"cvodes", "rk", "collocation", "rk4"}
        Scheme (see module docstring).
    abstol, reltol : float
        CVODES tolerances.
    n_substeps : int
        Sub-steps (RK4) or finite elements (collocation) per integrator call.
    degree : int
        Collocation degree.
    jit : bool
        JIT-compile the step Function (C compiler ``gcc`` via CasADi's ``shell`` compiler).
    jit_dir : str or None
        Parent folder of the per-mode build folders (``tempfile.mkdtemp``); ``None`` uses the
        system temporary folder.  Nothing is written to the working directory.
    jit_flags : tuple of str
        gcc flags of the JIT build of the steps.
    """

    method: str = "cvodes"
    abstol: float = 1e-10
    reltol: float = 1e-10
    n_substeps: int = 1
    degree: int = 3
    jit: bool = False
    jit_dir: str | None = None
    jit_flags: tuple = ("-O1",)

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
        if self.method in ("rk4", "rosw"):
            return {}
        if self.method == "cvodes":
            return {"abstol": self.abstol, "reltol": self.reltol, "max_num_steps": 100000,
                    "show_eval_warnings": False}
        if self.method == "rk":
            return {"number_of_finite_elements": int(self.n_substeps), "simplify": True}
        return {"number_of_finite_elements": int(self.n_substeps),
                "interpolation_order": int(self.degree), "simplify": True,
                "rootfinder": "fast_newton"}


class FastCall:
    """Evaluate a CasADi Function through preallocated numpy buffers (``Function.buffer``).

    Avoids the ~10-20 us per-argument DM conversions of ``Function.call``; outputs are
    returned as fresh copies (the buffers are reused by the next call).  Not re-entrant.
    """

    def __init__(self, fn: ca.Function):
        self.fn = fn
        self._ins = [np.zeros(fn.nnz_in(i)) for i in range(fn.n_in())]
        self._outs = [np.zeros(fn.nnz_out(i)) for i in range(fn.n_out())]
        for i in range(fn.n_in()):
            if fn.nnz_in(i) != fn.numel_in(i):
                raise ValueError(f"{fn.name()}: input {i} must be dense")
        for i in range(fn.n_out()):
            if fn.nnz_out(i) != fn.numel_out(i):
                raise ValueError(f"{fn.name()}: output {i} must be dense")
        self._buf, self._eval = fn.buffer()
        for i, a in enumerate(self._ins):
            self._buf.set_arg(i, memoryview(a))
        for i, a in enumerate(self._outs):
            self._buf.set_res(i, memoryview(a))

    def __call__(self, *args) -> list[np.ndarray]:
        for a, v in zip(self._ins, args, strict=True):
            a[:] = v
        self._eval()
        if self._buf.ret() != 0:
            raise RuntimeError(f"evaluation of {self.fn.name()} failed")
        return [o.copy() for o in self._outs]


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
    stiff_fn : casadi.Function or None
        The ``"rosw"`` linear solve ``(x0, hg, r, s) -> (I - hg T)^-1 (r + T s)`` (see
        :class:`~catjump_opt.sim.system.Mode`); ``None``: ``T = 0``.
    """

    def __init__(self, dynamics: ca.Function, guard_fn: ca.Function | None,
                 options: IntegratorOptions, name: str = "mode",
                 project_fn: ca.Function | None = None,
                 stiff_fn: ca.Function | None = None):
        nx = dynamics.size1_in(0) * dynamics.size2_in(0)
        nu = dynamics.size1_in(1) * dynamics.size2_in(1)
        self.nx, self.nu = nx, nu
        x = ca.MX.sym("x", nx)
        p = ca.MX.sym("p", nu + 1)
        u, h = p[:nu], p[nu]
        ode = h * ca.reshape(dynamics(ca.reshape(x, dynamics.size_in(0)),
                                      ca.reshape(u, dynamics.size_in(1))), nx, 1)
        safe = "".join(c if c.isalnum() else "_" for c in name)
        fused = options.method in ("rk4", "rosw")
        if not fused:
            integ = ca.integrator(f"I_{safe}", options.method, {"x": x, "p": p, "ode": ode},
                                  0.0, 1.0, options.casadi_options())
        x0 = ca.MX.sym("x0", nx)
        uu = ca.MX.sym("u", nu)
        hh = ca.MX.sym("h")
        def f(xx):
            return ca.reshape(dynamics(ca.reshape(xx, dynamics.size_in(0)),
                                       ca.reshape(uu, dynamics.size_in(1))), nx, 1)

        xf, hs = x0, hh / int(options.n_substeps)
        if options.method == "rk4":
            for _ in range(int(options.n_substeps)):
                k1 = f(xf)
                k2 = f(xf + hs / 2 * k1)
                k3 = f(xf + hs / 2 * k2)
                k4 = f(xf + hs * k3)
                xf = xf + hs / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        elif options.method == "rosw":
            for _ in range(int(options.n_substeps)):
                xf = _rosw_step(f, stiff_fn, xf, hs)
        else:
            xf = integ(x0=x0, p=ca.vertcat(uu, hh))["xf"]
        if project_fn is not None:
            xf = ca.vec(project_fn(xf))
        outs = [xf]
        if guard_fn is not None:
            outs += [ca.vec(guard_fn(x0, uu)), ca.vec(guard_fn(xf, uu))]
        else:
            outs += [ca.MX(0, 1), ca.MX(0, 1)]
        outs = [ca.densify(o) for o in outs]  # FastCall needs dense buffers
        fopts: dict = {"cse": True}
        step = ca.Function(f"step_{safe}", [x0, uu, hh], outs, fopts)
        if fused:
            try:  # pure-SX dynamics/guards/projection: one flat SX expression (fast VM, JIT)
                step = _jit_sx(step.expand(), {"cse": True}, prefix="sx")
            except RuntimeError:
                pass  # e.g. an MX linear-solver node: keep the MX graph
        if options.jit:
            build_dir = tempfile.mkdtemp(prefix=f"catjump_jit_{safe}_", dir=options.jit_dir)
            jit_opts = {"cse": True, "jit": True, "compiler": "shell", "jit_temp_suffix": True,
                        "jit_cleanup": True, "jit_name": "jit_step",
                        "jit_options": {"flags": list(options.jit_flags), "verbose": False,
                                        "directory": os.path.join(build_dir, "")}}
            step = ca.Function(f"jit_{safe}", [x0, uu, hh], step(x0, uu, hh), jit_opts) \
                if step.is_a("MXFunction") else _jit_sx(step, jit_opts)
        self._step = step
        self._guards = guard_fn
        self._fast_step = FastCall(self._step)
        self._fast_guards = FastCall(guard_fn) if guard_fn is not None else None
        self._batches: dict = {}
        self.n_guards = int(self._step.numel_out(1))

    def batch(self, controller: ca.Function, n: int) -> FastCall:
        """``n`` ZOH periods in one call: ``(z0 = [x; t], h, D (nu, n)) -> (Z, U, G0, G1)``.

        Each period evaluates ``u = controller(t, x) + d_k``, one step of length ``h`` and the
        guards at its start and end; ``Z`` (nx + 1, n) holds ``[x; t]`` after each period.
        Built once per (controller, n) with CasADi ``mapaccum``.
        """
        key = (id(controller), n)
        if key not in self._batches:
            z = ca.MX.sym("z", self.nx + 1)
            h = ca.MX.sym("h")
            d = ca.MX.sym("d", self.nu)
            x, t = z[: self.nx], z[self.nx]
            u = controller(t, x) + d
            xf, g0, g1 = self._step(x, u, h)
            one = ca.Function("zoh_period", [z, h, d], [ca.vertcat(xf, t + h), u, g0, g1])
            self._batches[key] = (FastCall(one.mapaccum("zoh_batch", n)), controller)
        return self._batches[key][0]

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
        xf, g0, g1 = self._fast_step(x, u, h)
        return xf, g0, g1

    def guards(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Guard values at ``x`` (k,)."""
        if self._fast_guards is None:
            return np.zeros(0)
        return self._fast_guards(x, u)[0]


def _rosw_step(f, stiff_fn: ca.Function | None, x0: ca.MX, h: ca.MX) -> ca.MX:
    """One ROS34PW2 step of length ``h`` from ``x0`` (symbolic; ``f(x) -> xdot``)."""
    k: list = []
    hg = h * ROS34PW2_GAMMA
    for a_i, g_i in zip(ROS34PW2_A, ROS34PW2_G, strict=True):
        y = x0 + sum((a * kj for a, kj in zip(a_i, k, strict=True) if a != 0.0), ca.MX(0))
        r = h * f(y)
        if stiff_fn is None:
            k.append(r)
            continue
        s = h * sum((g * kj for g, kj in zip(g_i, k, strict=True) if g != 0.0),
                    ca.MX.zeros(x0.shape[0], 1))
        k.append(ca.vec(stiff_fn(x0, hg, r, s)))
    return x0 + sum((b * kj for b, kj in zip(ROS34PW2_B, k, strict=True)), ca.MX(0))


def _jit_sx(fn: ca.Function, opts: dict, prefix: str = "jit") -> ca.Function:
    """Copy of an SX Function rebuilt with ``opts`` (common-subexpression elimination, JIT)."""
    ins = [ca.SX.sym(f"i{k}", fn.sparsity_in(k)) for k in range(fn.n_in())]
    return ca.Function(f"{prefix}_{fn.name()}", ins, fn(*ins), opts)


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
    return ca.Function(f"guards_{safe}", [x, u], [ca.densify(ca.vertcat(*vals))], {"cse": True})
