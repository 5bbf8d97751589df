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

``IntegratorOptions(method="rosw", tol=...)`` adds adaptive sub-stepping: the embedded
second-order solution (``ROS34PW2_BHAT``) estimates each step's error; a step above ``tol`` is
redone in 4 parts inside the same compiled call and, if still above, by a step-size controller
(:meth:`Stepper.adaptive_step`).  The input stays held over the whole step.
The step Function also returns the mode's guard values at the end state, so an accepted step
costs a single CasADi call.
"""

from __future__ import annotations

import math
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
#: The embedded second-order solution of ROS34PW2 (same stages): ``x1 - x1_hat`` estimates the
#: local error of the second-order solution, an upper estimate of that of ``x1`` (O(h^3)).
ROS34PW2_BHAT = (3.7810903145819369e-01, -9.6042292212423178e-02, 5.0000000000000000e-01,
                 2.1793326075422950e-01)
#: Adaptive sub-stepping (``IntegratorOptions.tol``): step-size factor bounds and safety factor
#: of the controller ``h_new = h * clip(SAFETY * (tol / err)^(1/3), SHRINK_MIN, GROW_MAX)``.
ADAPT_SAFETY, ADAPT_SHRINK_MIN, ADAPT_GROW_MAX = 0.9, 0.1, 4.0


@dataclass(frozen=True)
class IntegratorOptions:
    """Choice and tolerances of the per-step integrator.

    Parameters
    ----------
    method : {"cvodes", "rk", "collocation", "rk4", "rosw"}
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
    tol : float or None
        ``"rosw"`` only: adaptive sub-stepping.  Every step is first taken as ``n_substeps``
        sub-steps (as without ``tol``); if its embedded error estimate (max over the sub-steps
        of ``max_i |w_i (x1 - x1_hat)_i|``, see ``ROS34PW2_BHAT``) exceeds ``tol``, the step is
        redone as a sequence of sub-steps whose lengths are chosen by the standard controller
        (``ADAPT_*``) so that each one's estimate is at most ``tol``.  The input is held over the
        whole step either way.  ``None`` (default): fixed sub-steps.  Units: those of the
        weighted state (the robot: m and rad with velocity weight 0).
    error_weights : tuple of float or None
        ``w`` (nx,) of the error estimate; ``None``: all ones.
    max_substeps : int
        With ``tol``: a step needing more sub-steps than this raises ``RuntimeError``.
    refine : int
        With ``tol``: a step above ``tol`` is first redone inside the same compiled call as
        ``refine`` equal parts (each ``n_substeps`` sub-steps; a CasADi conditional, evaluated
        only when needed), so that batches need not stop there; only a step still above
        ``tol`` goes to the sub-step controller in Python.  1: no compiled refinement.
    """

    method: str = "cvodes"
    abstol: float = 1e-10
    reltol: float = 1e-10
    n_substeps: int = 1
    degree: int = 3
    jit: bool = False
    jit_dir: str | None = None
    jit_flags: tuple = ("-O1",)
    tol: float | None = None
    error_weights: tuple | None = None
    max_substeps: int = 1000
    refine: int = 4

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
        if self.tol is not None:
            if self.method != "rosw":
                raise ConfigError("integrator.tol", f"adaptive sub-stepping needs method "
                                  f"'rosw' (an embedded error estimate), got {self.method!r}")
            if isinstance(self.tol, bool) or not (isinstance(self.tol, (int, float))
                                                  and math.isfinite(self.tol) and self.tol > 0):
                raise ConfigError("integrator.tol", f"must be a finite number > 0, "
                                  f"got {self.tol!r}")
        if self.error_weights is not None and not all(
                isinstance(w, (int, float)) and math.isfinite(w) and w >= 0
                for w in self.error_weights):
            raise ConfigError("integrator.error_weights",
                              f"must be finite numbers >= 0, got {self.error_weights!r}")
        if isinstance(self.max_substeps, bool) or not isinstance(self.max_substeps, int) \
                or self.max_substeps < 1:
            raise ConfigError("integrator.max_substeps",
                              f"must be an integer >= 1, got {self.max_substeps!r}")

        if isinstance(self.refine, bool) or not isinstance(self.refine, int) or self.refine < 1:
            raise ConfigError("integrator.refine", f"must be an integer >= 1, got {self.refine!r}")

    @property
    def adaptive(self) -> bool:
        """Whether steps are sub-divided by the embedded error estimate (``tol`` set)."""
        return self.tol is not None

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

    Notes
    -----
    With ``options.tol`` the compiled step has a fourth output, the weighted embedded error
    estimate (scalar), and :meth:`step` sub-divides steps whose estimate exceeds ``tol``
    (:meth:`adaptive_step`); batches (:meth:`batch`) return the estimate of every period so
    that the engine can hand the periods above ``tol`` to :meth:`step`.
    """

    def __init__(self, dynamics: ca.Function, guard_fn: ca.Function | None,
                 options: IntegratorOptions, name: str = "mode",
                 project_fn: ca.Function | None = None,
                 stiff_fn: ca.Function | None = None):
        nx = dynamics.size1_in(0) * dynamics.size2_in(0)
        nu = dynamics.size1_in(1) * dynamics.size2_in(1)
        self.nx, self.nu = nx, nu
        self.options = options
        self.adaptive = options.adaptive
        safe = "".join(c if c.isalnum() else "_" for c in name)
        fused = options.method in ("rk4", "rosw")
        x0 = ca.MX.sym("x0", nx)
        uu = ca.MX.sym("u", nu)
        hh = ca.MX.sym("h")
        if fused:
            xf, err = _fused_steps(dynamics, stiff_fn, options, x0, uu, hh, nx)
        else:
            xf, err = _integrator_step(dynamics, options, safe, x0, uu, hh, nx, nu), None
        if project_fn is not None:
            xf = ca.vec(project_fn(xf))
        outs = [xf]
        if guard_fn is not None:
            outs += [ca.vec(guard_fn(x0, uu)), ca.vec(guard_fn(xf, uu))]
        else:
            outs += [ca.MX(0, 1), ca.MX(0, 1)]
        if err is not None:
            outs.append(err)
        outs = [ca.densify(o) for o in outs]  # FastCall needs dense buffers
        step = ca.Function(f"step_{safe}", [x0, uu, hh], outs, {"cse": True})
        if fused:
            try:  # pure-SX dynamics/guards/projection: one flat SX expression (fast VM, JIT)
                step = _jit_sx(step.expand(), {"cse": True}, prefix="sx")
            except RuntimeError:
                pass  # e.g. an MX linear-solver node: keep the MX graph
        if self.adaptive and options.refine > 1:  # compiled as a whole below (one C call)
            step = _refined_function(step, _refinement(step, options, safe), f"astep_{safe}")
        if options.jit:
            step = _jit_step(step, options, safe, [x0, uu, hh])
        self._step = step
        #: the projection alone, compiled (JIT with an SX projection), else ``None``
        self.fast_project = None
        if options.jit and fused and project_fn is not None and project_fn.is_a("SXFunction"):
            self.fast_project = FastCall(_jit_step(project_fn, options, f"proj_{safe}", None))
        self._guards = guard_fn
        self._fast_step = FastCall(self._step)
        self._fast_guards = FastCall(guard_fn) if guard_fn is not None else None
        self._batches: dict = {}
        self.n_guards = int(self._step.numel_out(1))
        #: sub-step calls made by :meth:`adaptive_step` (a counter for reports)
        self.n_refined_calls = 0

    def batch(self, controller: ca.Function, n: int) -> FastCall:
        """``n`` ZOH periods in one call: ``(z0 = [x; t], h, D (nu, n)) -> (Z, U, G0, G1[, E])``.

        Each period evaluates ``u = controller(t, x)[0] + d_k`` (the first output, a column),
        one step of length ``h`` and the
        guards at its start and end; ``Z`` (nx + 1, n) holds ``[x; t]`` after each period;
        ``E`` (n,), only with ``options.tol``, the error estimate of each period's (first
        attempt) step.  Built once per (controller, n) with CasADi ``mapaccum``.
        """
        key = (id(controller), n)
        if key not in self._batches:
            z = ca.MX.sym("z", self.nx + 1)
            h = ca.MX.sym("h")
            d = ca.MX.sym("d", self.nu)
            x, t = z[: self.nx], z[self.nx]
            u = controller.call([t, x])[0] + d  # the first output
            out = self._step(x, u, h)
            one = ca.Function("zoh_period", [z, h, d],
                              [ca.vertcat(out[0], t + h), u, *out[1:]])
            self._batches[key] = (FastCall(one.mapaccum("zoh_batch", n)), controller)
        return self._batches[key][0]

    def step(self, x: np.ndarray, u: np.ndarray,
             h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Integrate from ``x`` over ``h`` [s] (sub-divided by the error estimate with
        ``options.tol``, see :meth:`adaptive_step`).

        Returns
        -------
        x_end : ndarray (nx,)
        g_start, g_end : ndarray (k,)
            Guards at ``(x, u)`` and at ``(x_end, u)``.

        Raises ``RuntimeError`` if the CasADi integrator fails.
        """
        if self.adaptive:
            return self.adaptive_step(x, u, h)
        xf, g0, g1 = self._fast_step(x, u, h)
        return xf, g0, g1

    def adaptive_step(self, x: np.ndarray, u: np.ndarray,
                      h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`step` with error control (``options.tol``).

        The step is first taken whole (``n_substeps`` sub-steps and, above ``tol``, the
        compiled refinement into ``refine`` parts: the same call as a batch period); if its
        estimate still exceeds ``tol`` it is redone from ``x`` as sub-steps ``h_j``
        (each one call of the same compiled attempt, refinement included, projected at its
        end) with the first length ``h / refine`` scaled by the rejected estimate and every
        further one from the last estimate by
        ``h_j * clip(ADAPT_SAFETY (tol / err)^(1/3), ADAPT_SHRINK_MIN, ADAPT_GROW_MAX)``;
        a sub-step above ``tol`` is rejected and retried shorter.  The last sub-step ends
        exactly at ``h``.  Deterministic in ``(x, u, h)`` (event location re-integrates the
        step over shorter ``h`` the same way).
        """
        tol = float(self.options.tol)
        xf, g0, g1, e = self._fast_step(x, u, h)
        err = float(e[0])
        if err <= tol or h <= 0.0:
            return xf, g0, g1
        if not math.isfinite(err):
            raise RuntimeError(f"non-finite error estimate over a step of {h:.3g} s")
        s, xc, calls = 0.0, x, 0
        parts = self.options.refine  # err is that of the compiled refinement's parts
        hs = h / parts * _step_factor(err, tol)
        while s < h:
            if s + 1.05 * hs >= h:  # the last sub-step ends at h (no sliver after it)
                hs = h - s
            xn, _, gn, e = self._fast_step(xc, u, hs)
            err = float(e[0])
            calls += 1
            if calls > self.options.max_substeps:
                raise RuntimeError(f"more than {self.options.max_substeps} sub-steps for one "
                                   f"step of {h:.3g} s (error estimate {err:.3g} > tol {tol:.3g})")
            if not math.isfinite(err):
                raise RuntimeError(f"non-finite error estimate at sub-step {hs:.3g} s")
            if err <= tol:
                s = h if hs == h - s else s + hs
                xc, g1 = xn, gn
            hs *= _step_factor(err, tol)
        self.n_refined_calls += calls
        return xc, g0, g1

    def guards(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Guard values at ``x`` (k,)."""
        if self._fast_guards is None:
            return np.zeros(0)
        return self._fast_guards(x, u)[0]


def _refinement(step: ca.Function, options: IntegratorOptions,
                safe: str) -> tuple[ca.Function, float]:
    """``(switch, tol)``: ``switch(c, x, u, h, x1, g1, e1) -> (x1, g1, e1)`` passes the first
    attempt through for ``c = 0`` and redoes the step as ``options.refine`` equal parts of
    ``step`` for ``c = 1`` (``Function.conditional``: the parts are evaluated only then);
    the estimate returned is that of the result (max over the parts)."""
    r = int(options.refine)
    x, u, h = (ca.MX.sym(n, step.sparsity_in(i)) for i, n in enumerate(("x", "u", "h")))
    xa, ga, ea = (ca.MX.sym(n, step.sparsity_out(i))
                  for n, i in (("xa", 0), ("ga", 2), ("ea", 3)))
    keep = ca.Function(f"keep_{safe}", [x, u, h, xa, ga, ea], [xa, ga, ea])
    xr, gr, er = x, ga, None
    for _ in range(r):
        xr, _, gr, ek = step(xr, u, h / r)
        er = ek if er is None else ca.fmax(er, ek)
    parts = ca.Function(f"parts_{safe}", [x, u, h, xa, ga, ea], [xr, gr, er])
    return ca.Function.conditional(f"refine_{safe}", [keep], parts), float(options.tol)


def _refined_call(step: ca.Function, refine: tuple[ca.Function, float] | None, x: ca.MX,
                  u: ca.MX, h: ca.MX) -> list:
    """Symbolic ``[x1, g0, g1(, e)]`` of ``step`` followed by the refinement (if any)."""
    out = step(x, u, h)
    if refine is None:
        return list(out)
    switch, tol = refine
    xf, g0, g1, e = out
    xo, go, eo = switch(e > tol, x, u, h, xf, g1, e)
    return [xo, g0, go, eo]


def _refined_function(step: ca.Function, refine: tuple[ca.Function, float],
                      name: str) -> ca.Function:
    """:func:`_refined_call` as a Function with the signature of ``step``."""
    x, u, h = (ca.MX.sym(n, step.sparsity_in(i)) for i, n in enumerate(("x", "u", "h")))
    return ca.Function(name, [x, u, h], _refined_call(step, refine, x, u, h))


def _step_factor(err: float, tol: float) -> float:
    """Step-length factor of the error controller (order 3 estimate: exponent 1/3)."""
    if err <= 0.0:
        return ADAPT_GROW_MAX
    return min(max(ADAPT_SAFETY * (tol / err) ** (1.0 / 3.0), ADAPT_SHRINK_MIN), ADAPT_GROW_MAX)


def _fused_steps(dynamics: ca.Function, stiff_fn: ca.Function | None,
                 options: IntegratorOptions, x0: ca.MX, u: ca.MX, h: ca.MX,
                 nx: int) -> tuple[ca.MX, ca.MX | None]:
    """``n_substeps`` RK4 or ROS34PW2 sub-steps of ``h / n_substeps`` from ``x0`` (symbolic).

    Returns the end state and, with ``options.tol``, the weighted error estimate (max over
    the sub-steps), else ``None``.
    """
    def f(xx):
        return ca.reshape(dynamics(ca.reshape(xx, dynamics.size_in(0)),
                                   ca.reshape(u, dynamics.size_in(1))), nx, 1)

    n = int(options.n_substeps)
    xf, hs = x0, h / n
    errs = []
    w = None
    if options.adaptive:
        w = ca.DM(np.ones(nx) if options.error_weights is None
                  else np.asarray(options.error_weights, dtype=float))
        if w.numel() != nx:
            raise ConfigError("integrator.error_weights",
                              f"expected {nx} weights, got {w.numel()}")
    for _ in range(n):
        if options.method == "rk4":
            k1 = f(xf)
            k2 = f(xf + hs / 2 * k1)
            k3 = f(xf + hs / 2 * k2)
            k4 = f(xf + hs * k3)
            xf = xf + hs / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        else:
            xf, e = _rosw_step(f, stiff_fn, xf, hs)
            if w is not None:
                errs.append(ca.mmax(ca.fabs(w * e)))
    if w is None:
        return xf, None
    err = errs[0]
    for e in errs[1:]:
        err = ca.fmax(err, e)
    return xf, err


def _integrator_step(dynamics: ca.Function, options: IntegratorOptions, safe: str, x0: ca.MX,
                     u: ca.MX, h: ca.MX, nx: int, nu: int) -> ca.MX:
    """End state of a CasADi ``integrator`` over the time-scaled step ``dx/ds = h f``."""
    x = ca.MX.sym("x", nx)
    p = ca.MX.sym("p", nu + 1)
    ode = p[nu] * ca.reshape(dynamics(ca.reshape(x, dynamics.size_in(0)),
                                      ca.reshape(p[:nu], dynamics.size_in(1))), nx, 1)
    integ = ca.integrator(f"I_{safe}", options.method, {"x": x, "p": p, "ode": ode},
                          0.0, 1.0, options.casadi_options())
    return integ(x0=x0, p=ca.vertcat(u, h))["xf"]


def _jit_step(step: ca.Function, options: IntegratorOptions, safe: str, syms) -> ca.Function:
    """The step Function compiled with gcc (build folder from ``tempfile.mkdtemp``)."""
    build_dir = tempfile.mkdtemp(prefix=f"catjump_jit_{safe}_", dir=options.jit_dir)
    jit_opts = {"cse": True, "jit": True, "compiler": "shell", "jit_temp_suffix": True,
                "jit_cleanup": True, "jit_name": "jit_step",
                "jit_options": {"flags": list(options.jit_flags), "verbose": False,
                                "directory": os.path.join(build_dir, "")}}
    if step.is_a("MXFunction"):
        return ca.Function(f"jit_{safe}", syms, step(*syms), jit_opts)
    return _jit_sx(step, jit_opts)


def _rosw_step(f, stiff_fn: ca.Function | None, x0: ca.MX, h: ca.MX) -> tuple[ca.MX, ca.MX]:
    """One ROS34PW2 step of length ``h`` from ``x0`` (symbolic; ``f(x) -> xdot``).

    Returns ``(x1, x1 - x1_hat)``: the third-order end state and its difference to the
    embedded second-order one (``ROS34PW2_BHAT``); the difference is not used without
    ``tol`` (and then not in the compiled code).
    """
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
    x1 = x0 + sum((b * kj for b, kj in zip(ROS34PW2_B, k, strict=True)), ca.MX(0))
    e = sum(((b - bh) * kj for b, bh, kj in zip(ROS34PW2_B, ROS34PW2_BHAT, k, strict=True)),
            ca.MX(0))
    return x1, e


def _jit_sx(fn: ca.Function, opts: dict, prefix: str = "jit") -> ca.Function:
    """Copy of an SX Function rebuilt with ``opts`` (common-subexpression elimination, JIT)."""
    ins = [ca.SX.sym(f"i{k}", fn.sparsity_in(k)) for k in range(fn.n_in())]
    return ca.Function(f"{prefix}_{fn.name()}", ins, fn.call(ins), opts)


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
