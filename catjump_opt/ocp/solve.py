"""Solve a transcribed problem with Ipopt and package the result.

``solve`` never raises because the solver failed: a failed or aborted solve returns a
:class:`SolveResult` with ``success=False``, Ipopt's status string and the worst constraint
violation named by phase, node and constraint.  Bad specifications raise ``ConfigError``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, TextIO

import casadi as ca
import numpy as np

from catjump_opt.errors import CatjumpError, ConfigError
from catjump_opt.ocp.assembly import CODEGEN_MODES, default_codegen, structured_derivatives
from catjump_opt.ocp.build import NLP, PhaseLayout, PhaseValues, build
from catjump_opt.ocp.guess import Guess, NLPScaling, initial_point, rescaled
from catjump_opt.ocp.sensitivity import NLPBounds, predict
from catjump_opt.ocp.spec import ProblemSpec
from catjump_opt.ocp.transcription import HermiteSimpson, Transcription
from catjump_opt.trajectory import Segment, Trajectory

Progress = Callable[[int, float, float, float, float], None]

# MUMPS settings (docs/performance.md, "Where an iteration goes"):
# * mumps_mem_percent: Ipopt's default (1000) makes MUMPS allocate 11x its workspace estimate
#   at every factorization; the page faults cost ~1 s of system time in a 171-iteration solve
#   of the jump (2.5 factorizations per iteration).  20 changes only the memory (the iterates
#   agree to rounding); Ipopt doubles it and refactorizes if MUMPS ever runs short.
# * mumps_pivot_order 0 (AMD) instead of Ipopt's automatic choice (MUMPS picks METIS here):
#   about half the CPU per factorization of the jump KKT systems (9 vs 14 ms; 16 vs 37 ms on
#   the 2x mesh).  Pass mumps_pivot_order=7 for the automatic choice.
_DEFAULT_IPOPT = {"linear_solver": "mumps", "print_level": 0, "sb": "yes",
                  "hessian_approximation": "exact", "mumps_mem_percent": 20,
                  "mumps_pivot_order": 0}
_DERIVATIVES = ("structured", "casadi")
_WARM_IPOPT = {"warm_start_init_point": "yes", "warm_start_bound_push": 1e-9,
               "warm_start_bound_frac": 1e-9, "warm_start_slack_bound_push": 1e-9,
               "warm_start_slack_bound_frac": 1e-9, "warm_start_mult_bound_push": 1e-9,
               "mu_init": 1e-5}
# mu_init of a warm start: measured on wall_roof_jump.toml over five changes (roof +-2 cm,
# +5 cm, wall -2 cm, tau_max -5 %): 1e-6 took 21/15/78/106/147 iterations, 1e-5 16/17/72/84/29
# (3e-6: 12/16/72/114/22; 1e-4 and below 1e-6 worse), so 1e-5.
#: ``mu_init`` of a warm start moved by the tangential predictor (a full step, not shortened):
#: the predicted point is near the new optimum, and a larger barrier would first push it off
#: the active bounds.  Measured on wall_roof_jump.toml (roof +2/-2/+5 cm): 1e-5 9/16/14,
#: 1e-6 8/16/14, 1e-7 7/14/14, 1e-8 7/15/14 iterations.  A shortened step (a moved wall: the
#: crouch moves too) keeps 1e-5 (88 iterations; 1e-7: 109).
PREDICTED_MU_INIT = 1e-7


@dataclass(frozen=True)
class Violation:
    """The worst violation of a constraint row or variable bound.

    Attributes
    ----------
    value : float
        Amount by which the row (or bound) is violated, in the row's own units (0 if none).
    phase : str
        Owner: phase name, link name or ``"problem"``.
    node : int or None
        Interval (defects) or point index, None for boundary/link rows.
    constraint : str
        Constraint name (``defect.simpson``, a path constraint name, ``bound.x``...).
    component : str
        Component label (state name for defects and bounds, else the output index).
    """

    value: float
    phase: str
    node: int | None
    constraint: str
    component: str


@dataclass(frozen=True)
class PhaseSolution:
    """Raw solution of one phase on its transcription mesh.

    Attributes
    ----------
    values : PhaseValues
        ``X (n_x, n_xpts)``, ``U``, ``Z (n, n_uzpts)``, ``p``, ``T``.
    layout : PhaseLayout
    xdot : ndarray, shape (n_x, n_uzpts)
        Dynamics evaluated at the ``u``/``z`` points.
    uz_xcol : ndarray of int, shape (n_uzpts,)
        State column of each ``u``/``z`` point.
    t0 : float
        Start time in s.
    x_names, u_names, z_names, p_names : tuple of str
    """

    values: PhaseValues
    layout: PhaseLayout
    xdot: np.ndarray
    uz_xcol: np.ndarray
    t0: float
    x_names: tuple[str, ...]
    u_names: tuple[str, ...]
    z_names: tuple[str, ...]
    p_names: tuple[str, ...]


@dataclass(frozen=True)
class SolveResult:
    """Outcome of :func:`solve`.

    Attributes
    ----------
    status : str
        Ipopt's return status (e.g. ``Solve_Succeeded``), or ``Exception: ...``.
    success : bool
    iterations : int
    solve_time_s : float
        Wall time of the Ipopt run (the call of the constructed solver).
    build_time_s : float
        Wall time of the setup: transcription (:func:`build`) plus ``nlpsol`` construction
        (derivative graphs, sparsity patterns).
    eval_time_s : float
        Wall time in CasADi function evaluations (objective, constraints, gradients,
        Jacobian, Hessian) during the run (sum of the solver's ``t_wall_nlp_*`` stats).
    ipopt_time_s : float
        ``solve_time_s - eval_time_s - callback_time_s``: Ipopt itself (MUMPS linear
        algebra, line search, bookkeeping).
    callback_time_s : float
        Wall time in the progress callback.
    objective : float
        Unscaled objective ``J``.
    max_violation : Violation
    trajectory : Trajectory
        One segment per phase, rows at the transcription's points.
    w : dict of link name -> ndarray (n_w,)
    params : dict of phase name -> dict of parameter name -> float
    durations : dict of phase name -> float
    lam_x, lam_g : ndarray
        Multipliers of the (scaled) NLP, for warm starts.
    x_nlp : ndarray
        Scaled decision vector.
    signature : tuple
        Mesh signature of the NLP (see ``NLP.mesh_signature``).
    transcription : Transcription
    phases : dict of phase name -> PhaseSolution
    p_names : dict of phase name -> tuple of str
    evaluations : dict of str -> (int, float)
        Per CasADi function of the solver (``nlp_f``, ``nlp_g``, ``nlp_grad_f``,
        ``nlp_jac_g``, ``nlp_hess_l``): number of calls and total wall time in s.
    compiled_blocks : tuple of str
        Phases (and ``"<rest>"``, the final-point/boundary/link rows) whose derivatives ran
        as compiled C (``codegen``).
    bounds : NLPBounds
        The NLP's bounds (scaled), kept for the predictor of a later warm start.
    scaling : NLPScaling
        The NLP's variable, row and objective scales, kept for a later warm start on the same
        layout scaled otherwise (:func:`catjump_opt.ocp.guess.rescaled`).
    predictor : dict or None
        When the warm start was moved by :func:`catjump_opt.ocp.sensitivity.predict` first:
        its :meth:`~catjump_opt.ocp.sensitivity.Prediction.summary` (step, active set, time;
        the time is included in ``solve_time_s``).
    """

    status: str
    success: bool
    iterations: int
    solve_time_s: float
    build_time_s: float
    eval_time_s: float
    ipopt_time_s: float
    callback_time_s: float
    objective: float
    max_violation: Violation
    trajectory: Trajectory
    w: dict[str, np.ndarray]
    params: dict[str, dict[str, float]]
    durations: dict[str, float]
    lam_x: np.ndarray
    lam_g: np.ndarray
    x_nlp: np.ndarray
    signature: tuple
    transcription: Any
    phases: dict[str, PhaseSolution] = field(repr=False)
    p_names: dict[str, tuple[str, ...]] = field(repr=False)
    evaluations: dict[str, tuple[int, float]] = field(default_factory=dict, repr=False)
    compiled_blocks: tuple[str, ...] = ()
    bounds: NLPBounds | None = field(default=None, repr=False)
    predictor: dict | None = None
    scaling: NLPScaling | None = field(default=None, repr=False)

    def summary(self) -> dict[str, Any]:
        """Plain scalars, strings and dicts (JSON-ready) describing the outcome."""
        v = self.max_violation
        return {
            "status": self.status, "success": self.success, "iterations": self.iterations,
            "objective": self.objective, "solve_time_s": self.solve_time_s,
            "build_time_s": self.build_time_s, "eval_time_s": self.eval_time_s,
            "ipopt_time_s": self.ipopt_time_s, "callback_time_s": self.callback_time_s,
            "max_violation": {"value": v.value, "phase": v.phase, "node": v.node,
                              "constraint": v.constraint, "component": v.component},
            "durations": dict(self.durations), "params": {k: dict(p) for k, p in
                                                          self.params.items()},
            "w": {k: w.tolist() for k, w in self.w.items()},
            "transcription": repr(self.transcription),
        }

    def dense(self, n_per_interval: int = 10) -> Trajectory:
        """Trajectory densified with the transcription's own interpolating polynomials.

        Each interval gets ``n_per_interval`` uniformly spaced points (``knot=False``) merged
        with the transcription's points (``knot=True`` where ``u``/``z`` live, raw values).
        """
        if not isinstance(n_per_interval, int) or n_per_interval < 1:
            raise ConfigError("n_per_interval", f"expected an integer >= 1, got "
                                                f"{n_per_interval!r}")
        return Trajectory(tuple(_dense_segment(name, ps, self.transcription, n_per_interval)
                                for name, ps in self.phases.items()))


@dataclass
class _CacheEntry:
    problem: ProblemSpec
    nlp: NLP
    derivatives: dict = field(default_factory=dict)  # codegen mode -> Derivatives or False
    solvers: dict = field(default_factory=dict)
    fingerprint: str = ""


def nlp_fingerprint(nlp: NLP) -> str:
    """SHA-256 of the serialised NLP graph ``x -> (f, g)`` (bounds are not part of it).

    Two problems with the same fingerprint have the same objective and constraint functions,
    variable scaling and layout, hence the same derivatives; they may differ in their bounds
    (e.g. a parameter fixed by its bounds).  About 30 ms on the wall-and-roof jump.
    """
    fn = ca.Function("nlp_fingerprint", [nlp.x], [nlp.f, nlp.g])
    return hashlib.sha256(fn.serialize().encode()).hexdigest()


class SolverCache:
    """Reuse of transcriptions, derivatives and Ipopt instances across :func:`solve` calls.

    Pass one instance to successive ``solve(..., cache=cache)`` calls: a solve of the *same*
    ``ProblemSpec`` object (identity, not equality: the spec holds CasADi Functions) with the
    same transcription and ``parallel`` mode reuses the NLP and its structured derivatives;
    with the same options too, the ``nlpsol`` instance itself (only the guess changes).
    A *different* spec whose transcribed NLP has the same graph (:func:`nlp_fingerprint`:
    same functions, scaling and layout, other bounds — e.g. the jump after moving the roof,
    whose geometry enters as parameters fixed by bounds) is transcribed again (~50 ms, for
    its bounds) and reuses the derivatives and Ipopt instances of its twin.
    Owned by the caller; keeps at most ``max_entries`` problems (oldest dropped first).
    """

    def __init__(self, max_entries: int = 4):
        if not isinstance(max_entries, int) or max_entries < 1:
            raise ConfigError("max_entries", f"expected an integer >= 1, got {max_entries!r}")
        self._max = max_entries
        self._entries: list[tuple[tuple, _CacheEntry]] = []

    def __len__(self) -> int:
        return len(self._entries)

    def _entry(self, problem: ProblemSpec, tr: Any, parallel: str) -> _CacheEntry | None:
        for key, e in self._entries:
            if e.problem is problem and key == (repr(tr), parallel):
                return e
        return None

    def _twin(self, fingerprint: str, tr: Any, parallel: str) -> _CacheEntry | None:
        for key, e in self._entries:
            if e.fingerprint == fingerprint and key == (repr(tr), parallel):
                return e
        return None

    def _store(self, tr: Any, parallel: str, entry: _CacheEntry) -> None:
        self._entries.append(((repr(tr), parallel), entry))
        del self._entries[:-self._max]


def print_progress(stream: TextIO | None = None, every: int = 1) -> Progress:
    """A progress printer for CLIs: one line per ``every`` iterations.

    Returns a callable ``(iteration, objective, inf_pr, inf_du, elapsed_s) -> None`` with an
    attribute ``every``: :func:`solve` then calls it (and computes the infeasibilities) only
    on every ``every``-th iteration.
    """
    out = stream or sys.stdout

    def _print(it: int, obj: float, inf_pr: float, inf_du: float, elapsed: float) -> None:
        if it == 0:
            out.write(f"{'iter':>5} {'objective':>14} {'inf_pr':>9} {'inf_du':>9} "
                      f"{'time[s]':>8}\n")
        if it % every == 0:
            out.write(f"{it:5d} {obj:14.7e} {inf_pr:9.2e} {inf_du:9.2e} {elapsed:8.2f}\n")
            out.flush()

    _print.every = every
    return _print


class _IterationCallback(ca.Callback):
    """CasADi iteration callback computing unscaled primal/dual infeasibilities."""

    def __init__(self, nlp: NLP, progress: Progress, t0: float):
        ca.Callback.__init__(self)
        every = getattr(progress, "every", 1)
        self._every = every if isinstance(every, int) and every >= 1 else 1
        self._nx = nlp.n_var
        self._ng = nlp.n_con
        self._progress = progress
        self._t0 = t0
        self._it = 0
        self._lbx, self._ubx = nlp.lbx, nlp.ubx
        self._lbg, self._ubg = nlp.lbg, nlp.ubg
        lam = ca.MX.sym("lam", nlp.n_con)
        grad = ca.gradient(nlp.f + ca.dot(lam, nlp.g), nlp.x)
        self._grad = ca.Function("grad_lag", [nlp.x, lam], [grad])
        self.construct("catjump_progress", {})

    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        return "ret"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        n = ca.nlpsol_out(i)
        if n == "f":
            return ca.Sparsity.scalar()
        if n in ("x", "lam_x"):
            return ca.Sparsity.dense(self._nx)
        if n in ("g", "lam_g"):
            return ca.Sparsity.dense(self._ng)
        return ca.Sparsity(0, 0)

    def eval(self, arg: list) -> list:
        if self._it % self._every:
            self._it += 1
            return [0]
        x = np.asarray(arg[0]).ravel()
        f = float(arg[1])
        g = np.asarray(arg[2]).ravel()
        lam_x = np.asarray(arg[3]).ravel()
        lam_g = np.asarray(arg[4]).ravel()
        inf_pr = max(_violation(g, self._lbg, self._ubg).max(initial=0.0),
                     _violation(x, self._lbx, self._ubx).max(initial=0.0))
        gl = np.asarray(self._grad(x, lam_g)).ravel() + lam_x
        inf_du = float(np.abs(gl).max(initial=0.0))
        self._progress(self._it, f, float(inf_pr), inf_du, time.perf_counter() - self._t0)
        self._it += 1
        return [0]


def _violation(v: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore"):
        return np.maximum(np.maximum(lo - v, v - hi), 0.0)


def _split_options(options: Mapping[str, Any] | None) -> tuple[dict, dict]:
    """Ipopt options (plain keys or ``ipopt.``-prefixed) and ``casadi.``-prefixed ones."""
    ipopt, casadi_opts = {}, {}
    for k, v in (options or {}).items():
        if not isinstance(k, str):
            raise ConfigError("options", f"option names must be strings, got {k!r}")
        if k.startswith("casadi."):
            casadi_opts[k[len("casadi."):]] = v
        elif k.startswith("ipopt."):
            ipopt[k[len("ipopt."):]] = v
        else:
            ipopt[k] = v
    return ipopt, casadi_opts


def solve(problem: ProblemSpec, transcription: Transcription | None = None,
          guess: Guess | None = None, options: Mapping[str, Any] | None = None,
          progress: Progress | None = None, parallel: str = "serial",
          derivatives: str = "structured", cache: SolverCache | None = None,
          codegen: str | None = None, predictor: bool | Mapping[str, float] = True
          ) -> SolveResult:
    """Transcribe ``problem`` and solve it with Ipopt (MUMPS, exact Hessian by default).

    Parameters
    ----------
    problem : ProblemSpec
    transcription : HermiteSimpson or Radau, optional
        Default ``HermiteSimpson()``.
    guess : Guess or mapping of phase name -> PhaseGuess, optional
        See :mod:`catjump_opt.ocp.guess`; ``guess.from_result(previous)`` warm-starts.
    options : mapping, optional
        Ipopt options passed through (``{"max_iter": 200, "tol": 1e-9}``; an ``ipopt.``
        prefix is accepted); keys prefixed ``casadi.`` go to ``nlpsol`` itself.
    progress : callable, optional
        Called each iteration with ``(iteration, objective, inf_pr, inf_du, elapsed_s)``;
        ``inf_pr``/``inf_du`` are the max-norms of the unscaled constraint violation and of
        the Lagrangian gradient of the NLP.  A callable with an integer attribute ``every``
        is called on every ``every``-th iteration only (the Lagrangian gradient costs about
        5 ms on the jump).  See :func:`print_progress`.
    parallel : {"serial", "thread"}
        Evaluation of the mapped per-interval Functions.
    derivatives : {"structured", "casadi"}
        ``"structured"`` (default): gradient, Jacobian and Hessian of the Lagrangian assembled
        from per-interval symbolic derivatives (:mod:`catjump_opt.ocp.assembly`; 2-4x cheaper
        per evaluation); falls back to ``"casadi"`` when a phase's functions are MX-only.
        ``"casadi"``: CasADi differentiates the whole MX graph.
    cache : SolverCache, optional
        Reuse the NLP, derivatives and Ipopt instance of an earlier solve of the *same*
        ``problem`` object with the same transcription, options and mode (no rebuild).
    codegen : {"off", "auto", "on"}, optional
        Compiled C per-interval derivatives (structured mode only), see
        :mod:`catjump_opt.ocp.assembly`.  Default ``$CATJUMP_CODEGEN``, else ``"auto"``: use
        the libraries already in the cache, never compile.
    predictor : bool or mapping
        When the guess is a warm start on the same mesh (``from_result``) whose NLP had other
        bounds (a moved roof, wall or limit), first move it along the solution's tangent
        (:func:`catjump_opt.ocp.sensitivity.predict`; structured derivatives only).  Default
        on; a mapping (possibly empty) passes keyword options to ``predict``
        (``primal_reg``, ``dual_reg``, ``active_tol``, ``max_step``); ``False`` turns it off.
        ``SolveResult.predictor`` records what it did.

    Returns
    -------
    SolveResult
    """
    if derivatives not in _DERIVATIVES:
        raise ConfigError("derivatives", f"expected one of {_DERIVATIVES}, got {derivatives!r}")
    try:
        cg_mode = default_codegen() if codegen is None else codegen
    except CatjumpError as exc:
        raise ConfigError("codegen", str(exc)) from exc
    if cg_mode not in CODEGEN_MODES:
        raise ConfigError("codegen", f"expected one of {CODEGEN_MODES}, got {cg_mode!r}")
    tr = transcription if transcription is not None else HermiteSimpson()
    if cache is not None and not isinstance(cache, SolverCache):
        raise ConfigError("cache", f"expected a SolverCache, got {type(cache).__name__}")
    t_build = time.perf_counter()
    entry = cache._entry(problem, tr, parallel) if cache is not None else None
    if entry is None:
        nlp = build(problem, tr, parallel=parallel)
        fp = nlp_fingerprint(nlp) if cache is not None else ""
        twin = cache._twin(fp, tr, parallel) if cache is not None else None
        entry = _CacheEntry(problem, nlp, fingerprint=fp,
                            derivatives=twin.derivatives if twin else {},
                            solvers=twin.solvers if twin else {})
        if cache is not None:
            cache._store(tr, parallel, entry)
    nlp = entry.nlp
    build_time = time.perf_counter() - t_build
    if isinstance(guess, Guess) and guess.warm is not None:
        guess = dataclasses.replace(guess, warm=rescaled(guess.warm, nlp))
    x0, lam_x0, lam_g0 = initial_point(nlp, guess)
    ipopt_user, casadi_user = _split_options(options)
    ipopt_opts = dict(_DEFAULT_IPOPT)
    if lam_x0 is not None:
        ipopt_opts.update(_WARM_IPOPT)
    ipopt_opts.update(ipopt_user)
    # No ``nlp_grad`` (the Lagrangian's gradient, for the multipliers of nlpsol parameters,
    # which this NLP has none of: the environment is fixed variables): nlpsol would build it by
    # MX reverse AD through the mapped calls, ~1 s of set-up, and it cannot differentiate the
    # compiled constraint values (``Derivatives.g``) at all.  Ipopt gets every derivative it
    # uses from ``grad_f``/``jac_g``/``hess_lag``.
    opts: dict[str, Any] = {"print_time": False, "error_on_fail": False, "calc_lam_p": False,
                            "no_nlp_grad": True}
    opts.update(casadi_user)
    opts["ipopt"] = ipopt_opts
    t_start = time.perf_counter()
    compiled: tuple[str, ...] = ()
    g_expr = nlp.g
    der = None  # the structured Derivatives in use, if any
    if derivatives == "structured" and "grad_f" not in opts and "jac_g" not in opts \
            and "hess_lag" not in opts:
        if cg_mode not in entry.derivatives:
            try:
                entry.derivatives[cg_mode] = structured_derivatives(nlp, parallel=parallel,
                                                                    codegen=cg_mode)
            except CatjumpError as exc:
                if "SX per-interval" not in str(exc):  # else: CasADi's own derivatives
                    raise ConfigError("codegen", str(exc)) from exc
                entry.derivatives[cg_mode] = False
        der = entry.derivatives[cg_mode]
        if der:
            exact = ipopt_opts.get("hessian_approximation", "exact") == "exact"
            opts.update(der.options(exact_hessian=exact))
            compiled = tuple(der.compiled)
            g_expr = der.g(nlp.x)
    args: dict[str, Any] = {"x0": x0, "lbx": nlp.lbx, "ubx": nlp.ubx, "lbg": nlp.lbg,
                            "ubg": nlp.ubg}
    bounds = NLPBounds(np.asarray(nlp.lbx, float), np.asarray(nlp.ubx, float),
                       np.asarray(nlp.lbg, float), np.asarray(nlp.ubg, float))
    warm = guess.warm if isinstance(guess, Guess) else None
    prediction = None
    before = getattr(warm, "bounds", None)  # None too for warm starts pickled before it
    wanted = predictor is True or isinstance(predictor, Mapping)
    if (wanted and lam_x0 is not None and der and before is not None
            and not before.same_as(bounds)):
        kw = dict(predictor) if isinstance(predictor, Mapping) else {}
        prediction = predict(der.jac_g, der.hess_lag, x0, lam_x0, lam_g0, bounds, **kw)
        args["x0"] = prediction.x
        lam_x0, lam_g0 = prediction.lam_x, prediction.lam_g
        if prediction.used and not prediction.shortened and "mu_init" not in ipopt_user:
            ipopt_opts["mu_init"] = PREDICTED_MU_INIT
    solver_key = (derivatives, cg_mode, repr(sorted(ipopt_opts.items())),
                  repr(sorted(casadi_user.items())))
    if lam_x0 is not None:
        args["lam_x0"] = lam_x0
        args["lam_g0"] = lam_g0
    cb = None
    if progress is not None:
        cb = _IterationCallback(nlp, progress, t_start)
        opts["iteration_callback"] = cb
        solver_key = None  # a fresh callback: a fresh solver
    status = "Unknown"
    stats: dict[str, Any] = {}
    setup_time = 0.0
    solver = entry.solvers.get(solver_key) if solver_key is not None else None
    if solver is None:
        try:
            solver = ca.nlpsol("catjump_ocp", "ipopt",
                               {"x": nlp.x, "f": nlp.f, "g": g_expr}, opts)
        except RuntimeError as exc:
            raise ConfigError("options", f"the solver could not be created: "
                                         f"{str(exc).splitlines()[-1][:300]}") from exc
        if cache is not None and solver_key is not None:
            entry.solvers[solver_key] = solver
    # the prediction is part of the solve, not of the set-up
    setup_time = time.perf_counter() - t_start - (prediction.time_s if prediction else 0.0)
    try:
        sol = solver(**args)
        stats = solver.stats()
        status = str(stats.get("return_status", "Unknown"))
        x_opt = np.asarray(sol["x"]).ravel()
        lam_x = np.asarray(sol["lam_x"]).ravel()
        lam_g = np.asarray(sol["lam_g"]).ravel()
        success = bool(stats.get("success", False))
    except RuntimeError as exc:
        status = f"Exception: {exc}".splitlines()[0][:300]
        x_opt, lam_x, lam_g = x0, np.zeros(nlp.n_var), np.zeros(nlp.n_con)
        success = False
    solve_time = time.perf_counter() - t_start - setup_time  # includes the prediction
    eval_time = sum(float(v) for k, v in stats.items() if k.startswith("t_wall_nlp_"))
    cb_time = float(stats.get("t_wall_callback_fun", 0.0))
    evals = {k[len("t_wall_"):]: (int(stats.get("n_call_" + k[len("t_wall_"):], 0)),
                                  float(v))
             for k, v in stats.items() if k.startswith("t_wall_nlp_")}
    res = _package(nlp, x_opt, lam_x, lam_g, status, success,
                   int(stats.get("iter_count", 0)), solve_time, eval_time, cb_time,
                   build_time + setup_time)
    return dataclasses.replace(res, evaluations=evals, compiled_blocks=compiled, bounds=bounds,
                               scaling=NLPScaling.of(nlp),
                               predictor=({**prediction.summary(),
                                          "mu_init": ipopt_opts.get("mu_init")}
                                         if prediction else None))


def _package(nlp: NLP, x_opt: np.ndarray, lam_x: np.ndarray, lam_g: np.ndarray, status: str,
             success: bool, iterations: int, solve_time: float, eval_time: float,
             cb_time: float, build_time: float) -> SolveResult:
    f_fn = ca.Function("fg", [nlp.x], [nlp.f, nlp.g])
    f_val, g_val = f_fn(x_opt)
    g_val = np.asarray(g_val).ravel()
    objective = float(f_val) / float(nlp.problem.objective_scale)
    viol = _worst_violation(nlp, x_opt, g_val)
    values, w = nlp.unpack(x_opt)
    phases: dict[str, PhaseSolution] = {}
    t0 = 0.0
    for ph in nlp.problem.phases:
        lay = nlp.layouts[ph.name]
        pv = values[ph.name]
        uz_xcol = _uz_xcol(lay, nlp.transcription)
        xdot = _eval_dynamics(nlp.dynamics[ph.name], pv, uz_xcol)
        phases[ph.name] = PhaseSolution(values=pv, layout=lay, xdot=xdot, uz_xcol=uz_xcol,
                                        t0=t0, x_names=ph.x_names, u_names=ph.u_names,
                                        z_names=ph.z_names, p_names=ph.p_names)
        t0 += pv.T
    traj = Trajectory(tuple(_raw_segment(n, ps, nlp.transcription) for n, ps in phases.items()))
    return SolveResult(
        status=status, success=success, iterations=iterations, solve_time_s=solve_time,
        build_time_s=build_time, eval_time_s=eval_time,
        ipopt_time_s=max(solve_time - eval_time - cb_time, 0.0), callback_time_s=cb_time,
        objective=objective, max_violation=viol, trajectory=traj, w=w,
        params={n: dict(zip(ps.p_names, ps.values.p.tolist(), strict=True))
                for n, ps in phases.items()},
        durations={n: ps.values.T for n, ps in phases.items()},
        lam_x=lam_x, lam_g=lam_g, x_nlp=x_opt, signature=nlp.mesh_signature(),
        transcription=nlp.transcription, phases=phases,
        p_names={n: ps.p_names for n, ps in phases.items()},
    )


def _worst_violation(nlp: NLP, x_opt: np.ndarray, g_val: np.ndarray) -> Violation:
    best = Violation(0.0, "", None, "", "")
    if g_val.size:
        vg = _violation(g_val, nlp.lbg, nlp.ubg)
        i = int(np.argmax(vg))
        if vg[i] > 0:
            r = nlp.rows[i]
            best = Violation(float(vg[i]), r.owner, r.node, r.name, r.label)
    vx = _violation(x_opt, nlp.lbx, nlp.ubx) * nlp.scale
    if vx.size:
        i = int(np.argmax(vx))
        if vx[i] > best.value:
            v = nlp.variables[i]
            best = Violation(float(vx[i]), v.owner, v.node, f"bound.{v.kind}", v.name)
    return best


def _uz_xcol(lay: PhaseLayout, tr: Transcription) -> np.ndarray:
    n_uo = len(tr.uz_tau)
    cols = lay.x_cols[:, list(tr.uz_x_col[:n_uo])].ravel()
    if tr.shares_end_uz:
        cols = np.concatenate([cols, [lay.n_xpts - 1]])
    return cols.astype(int)


def _eval_dynamics(dyn: ca.Function, pv: PhaseValues, uz_xcol: np.ndarray) -> np.ndarray:
    n = uz_xcol.size
    fm = dyn.map(n)
    out = fm(pv.X[:, uz_xcol], pv.U, pv.Z, pv.p)
    return np.asarray(out, dtype=float).reshape(pv.X.shape[0], n)


def _raw_segment(name: str, ps: PhaseSolution, tr: Transcription) -> Segment:
    """Rows at the state points; ``u``/``z`` from their points, interpolated elsewhere."""
    lay, pv = ps.layout, ps.values
    T = pv.T
    t = ps.t0 + lay.s_x * T
    U = np.zeros((lay.n_u, lay.n_xpts))
    Z = np.zeros((lay.n_z, lay.n_xpts))
    knot = np.zeros(lay.n_xpts, dtype=bool)
    U[:, ps.uz_xcol] = pv.U
    Z[:, ps.uz_xcol] = pv.Z
    knot[ps.uz_xcol] = True
    missing = np.nonzero(~knot)[0]
    n_xo = len(tr.x_tau)
    for c in missing:
        k = min(c // n_xo, lay.n_intervals - 1)
        tau = np.array([(lay.s_x[c] - lay.starts[k]) / lay.fractions[k]])
        _, u, z = _interval_poly(ps, tr, k, tau)
        U[:, c], Z[:, c] = u[0], z[0]
    return Segment(name=name, t=t, x=pv.X.T, u=U.T, z=Z.T, knot=knot, x_names=ps.x_names,
                   u_names=ps.u_names, z_names=ps.z_names,
                   params=dict(zip(ps.p_names, pv.p.tolist(), strict=True)))


def _interval_poly(ps: PhaseSolution, tr: Transcription, k: int, tau: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    lay, pv = ps.layout, ps.values
    h = pv.T * lay.fractions[k]
    X = pv.X[:, lay.x_cols[k]]
    uc = lay.uz_cols[k]
    return tr.interpolate(X, pv.U[:, uc], pv.Z[:, uc], ps.xdot[:, uc], tau, h)


def _first_match(near: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The rows of ``near`` (bool, points x own points) that match, and each one's first
    matching column."""
    rows = np.flatnonzero(near.any(axis=1))
    return rows, near[rows].argmax(axis=1)


def _dense_segment(name: str, ps: PhaseSolution, tr: Transcription, n: int) -> Segment:
    lay, pv = ps.layout, ps.values
    N = lay.n_intervals
    own_x = np.asarray(tr.x_tau)
    uz_t = np.asarray(tr.uz_tau)
    grid = np.linspace(0.0, 1.0, n + 1)[:-1]
    taus = np.unique(np.concatenate([grid, own_x, uz_t[uz_t < 1.0]]))
    # the transcription's own points among taus (the same in every interval): raw values there
    near_uz = np.abs(taus[:, None] - uz_t[None, :]) < 1e-12
    mx, jx = _first_match(np.abs(taus[:, None] - own_x[None, :]) < 1e-12)
    mu, ju = _first_match(near_uz)
    is_knot0 = near_uz.any(axis=1)
    # an interior knot carries the u/z of the interval ending there
    carry = (taus == 0.0) & ~is_knot0 & (not tr.shares_end_uz)
    ts, xs, us, zs, kn = [], [], [], [], []
    for k in range(N):
        x, u, z = _interval_poly(ps, tr, k, taus)
        is_knot = is_knot0.copy()
        x[mx] = pv.X[:, lay.x_cols[k, jx]].T
        u[mu] = pv.U[:, lay.uz_cols[k, ju]].T
        z[mu] = pv.Z[:, lay.uz_cols[k, ju]].T
        if k > 0 and carry.any():
            u[carry] = pv.U[:, lay.uz_cols[k - 1, -1]]
            z[carry] = pv.Z[:, lay.uz_cols[k - 1, -1]]
            is_knot[carry] = True
        ts.append(ps.t0 + pv.T * (lay.starts[k] + lay.fractions[k] * taus))
        xs.append(x)
        us.append(u)
        zs.append(z)
        kn.append(is_knot)
    # final point of the phase
    ts.append(np.array([ps.t0 + pv.T]))
    xs.append(pv.X[:, -1][None, :])
    us.append(pv.U[:, -1][None, :] if lay.n_uzpts else np.zeros((1, lay.n_u)))
    zs.append(pv.Z[:, -1][None, :] if lay.n_uzpts else np.zeros((1, lay.n_z)))
    kn.append(np.array([True]))
    return Segment(name=name, t=np.concatenate(ts), x=np.vstack(xs), u=np.vstack(us),
                   z=np.vstack(zs), knot=np.concatenate(kn), x_names=ps.x_names,
                   u_names=ps.u_names, z_names=ps.z_names,
                   params=dict(zip(ps.p_names, pv.p.tolist(), strict=True)))
