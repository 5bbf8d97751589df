"""Speed benchmark of the jump trajectory optimisation (``catjump bench``).

Measures, for one problem config: NLP size, build time (model + NLP + solver setup), Ipopt
iterations, wall time of a cold-start solve split into function evaluations (per CasADi
function) and Ipopt internals, peak memory, final constraint violation; optionally the warm
re-solve after moving the roof up, the cost of refining the mesh (1x/2x/4x intervals) and a
straightforward baseline (CasADi ``Opti``, MX, trapezoidal collocation, CasADi's own
derivatives, no variable scaling) solved in the same run.

No plotting, no files: :func:`run_bench` returns a :class:`BenchReport`, :func:`format_report`
renders it as text and :meth:`BenchReport.to_dict` as JSON-ready data.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import re
import resource
import tempfile
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from catjump_opt.config import ProblemConfig, load_config, with_intervals
from catjump_opt.errors import ConfigError

#: Evaluation functions reported, in table order (CasADi's names without ``nlp_``).
FUNCTIONS = ("f", "g", "grad_f", "jac_g", "hess_l")
#: Roof displacement of the warm re-solve [m].
WARM_ROOF_SHIFT = 0.02
#: Interval divisor of ``--quick``.
QUICK_DIVISOR = 4


@dataclass(frozen=True)
class SolveFigures:
    """Measured figures of one solve.

    Attributes
    ----------
    label : str
        What was solved (``cold``, ``warm``, ``2x``, ``baseline`` ...).
    n_var, n_con, n_intervals : int
        NLP size and total number of collocation intervals.
    model_time_s : float
        Robot model, initial posture, phase functions and guess [s].
    build_time_s : float
        NLP transcription, derivative Functions and ``nlpsol`` construction [s].
    status : str
    success : bool
    iterations : int
    objective : float
    solve_time_s : float
        Wall time of the Ipopt run [s].
    eval_time_s, ipopt_time_s : float
        Function evaluations and Ipopt internals (linear algebra, line search) [s].
    evaluations : dict of str -> (int, float)
        Calls and total wall time [s] per evaluation function (``f``, ``g``, ``grad_f``,
        ``jac_g``, ``hess_l``).
    max_violation : float
        Worst constraint or bound violation of the solution (row units).
    peak_rss_mb : float
        Peak resident memory of the process after this solve [MB].
    cpu_time_s : float
        Process CPU time of model + build + solve [s] (all threads; less sensitive than wall
        times to other load on the machine).
    ipopt_cpu_s : float
        CPU time of the whole Ipopt run by Ipopt's own timing statistics [s] (NaN if absent).
    linear_solver_cpu_s : float
        CPU time (user + system) Ipopt spent computing search directions: MUMPS
        factorizations and back-solves [s].
    factorizations : int
        KKT factorizations (Ipopt's trial factorizations, inertia corrections included;
        -1 if not measured).
    backsolve_cpu_s : float
        Part of ``linear_solver_cpu_s`` in back-solves [s].
    compiled_blocks : int
        Blocks (phases and the rest block) whose derivatives ran as compiled C.
    coarse_time_s : float
        ``[solver] coarse_start``: wall time of the coarse first solve, whole [s] (0 without).
    coarse_iterations : int
        Its Ipopt iterations (0 without).
    """

    label: str
    n_var: int
    n_con: int
    n_intervals: int
    model_time_s: float
    build_time_s: float
    status: str
    success: bool
    iterations: int
    objective: float
    solve_time_s: float
    eval_time_s: float
    ipopt_time_s: float
    evaluations: dict = field(default_factory=dict)
    max_violation: float = float("nan")
    peak_rss_mb: float = float("nan")
    cpu_time_s: float = float("nan")
    ipopt_cpu_s: float = float("nan")
    linear_solver_cpu_s: float = float("nan")
    factorizations: int = -1
    backsolve_cpu_s: float = float("nan")
    compiled_blocks: int = 0
    coarse_time_s: float = 0.0
    coarse_iterations: int = 0

    @property
    def total_time_s(self) -> float:
        """Coarse first solve (if any) + model + build + solve [s]."""
        return self.coarse_time_s + self.model_time_s + self.build_time_s + self.solve_time_s

    @property
    def per_iteration_ms(self) -> float:
        """Solve time per Ipopt iteration [ms]."""
        return 1e3 * self.solve_time_s / max(self.iterations, 1)

    @property
    def factorizations_per_iteration(self) -> float:
        return self.factorizations / max(self.iterations, 1) if self.factorizations >= 0 \
            else float("nan")

    @property
    def ms_per_factorization(self) -> float:
        """CPU per KKT factorization (search-direction time less back-solves) [ms]."""
        if self.factorizations <= 0:
            return float("nan")
        return 1e3 * (self.linear_solver_cpu_s - self.backsolve_cpu_s) / self.factorizations

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["evaluations"] = {k: {"calls": int(c), "total_s": float(t)}
                            for k, (c, t) in self.evaluations.items()}
        d["total_time_s"] = self.total_time_s
        d["per_iteration_ms"] = self.per_iteration_ms
        d["factorizations_per_iteration"] = self.factorizations_per_iteration
        d["ms_per_factorization"] = self.ms_per_factorization
        return d


@dataclass(frozen=True)
class BenchReport:
    """Everything ``catjump bench`` measured.

    Attributes
    ----------
    config : str
        Config file.
    quick : bool
        Intervals divided by :data:`QUICK_DIVISOR`.
    cold : SolveFigures
        Cold-start solve.
    warm : SolveFigures or None
        Warm re-solve after moving the roof up by :data:`WARM_ROOF_SHIFT`.
    scaling : tuple of SolveFigures
        Cold solves with the intervals multiplied by each factor (label ``"<k>x"``) and, if
        asked, the same meshes started from the 1x solution (label ``"<k>x<1x"``).
    baseline : SolveFigures or None
        The straightforward variant (see module docstring).
    cached_build_s : float
        NLP + solver setup of a second solve of the same problem through an
        :class:`~catjump_opt.ocp.solve.SolverCache` [s].
    codegen : str
        Code-generation mode of the solves (``off``, ``auto``, ``on``).
    codegen_compare : tuple of SolveFigures
        Cold solves with ``codegen="off"`` and ``"on"`` side by side (labels ``SX``, ``C``).
    whole_s : tuple of float
        Wall times of the whole ``catjump solve CONFIG --no-plots --quiet`` command in fresh
        processes [s] (:func:`whole_command_times`; empty unless asked).
    """

    config: str
    quick: bool
    cold: SolveFigures
    warm: SolveFigures | None = None
    scaling: tuple[SolveFigures, ...] = ()
    baseline: SolveFigures | None = None
    cached_build_s: float = float("nan")
    codegen: str = "auto"
    codegen_compare: tuple[SolveFigures, ...] = ()
    whole_s: tuple[float, ...] = ()

    @property
    def baseline_ratio(self) -> float | None:
        """Baseline total time / cold total time (model + build + solve)."""
        if self.baseline is None:
            return None
        return self.baseline.total_time_s / max(self.cold.total_time_s, 1e-12)

    @property
    def baseline_cpu_ratio(self) -> float | None:
        """Baseline CPU time / cold CPU time (model + build + solve)."""
        if self.baseline is None:
            return None
        return self.baseline.cpu_time_s / max(self.cold.cpu_time_s, 1e-12)

    def to_dict(self) -> dict[str, Any]:
        return {
            "config": self.config, "quick": self.quick, "cold": self.cold.to_dict(),
            "warm": None if self.warm is None else self.warm.to_dict(),
            "scaling": [s.to_dict() for s in self.scaling],
            "baseline": None if self.baseline is None else self.baseline.to_dict(),
            "baseline_ratio": self.baseline_ratio,
            "baseline_cpu_ratio": self.baseline_cpu_ratio,
            "cached_build_s": self.cached_build_s,
            "codegen": self.codegen,
            "codegen_compare": [s.to_dict() for s in self.codegen_compare],
            "whole_s": list(self.whole_s),
        }


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def with_roof(cfg: ProblemConfig, shift: float) -> ProblemConfig:
    """``cfg`` with the roof moved up by ``shift`` [m]."""
    return dataclasses.replace(cfg, env=dataclasses.replace(cfg.env,
                                                            roof_y=cfg.env.roof_y + shift))


_TIMING = r"^\s*{}\.*:\s*([\d.]+) \(sys:\s*([\d.]+) wall:\s*([\d.]+)\)"


def ipopt_profile(log: str) -> dict[str, float]:
    """CPU times and the factorization count from an Ipopt output file.

    ``log`` is the text of an Ipopt ``output_file`` written with ``file_print_level`` >= 6
    (the ``Number of trial factorizations performed`` lines) and
    ``print_timing_statistics=yes``.  Returns ``ipopt_cpu_s``, ``linear_solver_cpu_s``
    (``ComputeSearchDirection``, user + system), ``backsolve_cpu_s`` and ``factorizations``.
    """
    def cpu(name: str) -> float:
        m = re.search(_TIMING.format(name), log, re.M)
        return float(m.group(1)) + float(m.group(2)) if m else float("nan")

    counts = re.findall(r"Number of trial factorizations performed: (\d+)", log)
    return {"ipopt_cpu_s": cpu("OverallAlgorithm"),
            "linear_solver_cpu_s": cpu("ComputeSearchDirection"),
            "backsolve_cpu_s": cpu("LinearSystemBackSolve"),
            "factorizations": sum(int(c) for c in counts) if counts else -1}


@contextlib.contextmanager
def _profiled(opts: Mapping[str, Any]):
    """Ipopt options writing the timing statistics and factorization counts to a temporary
    file; yields ``(options, read)`` where ``read()`` parses the file (:func:`ipopt_profile`).
    The extra output does not change the iterates."""
    with tempfile.TemporaryDirectory(prefix="catjump-bench-") as tmp:
        path = os.path.join(tmp, "ipopt.log")
        o = dict(opts)
        o.update({"print_timing_statistics": "yes", "output_file": path,
                  "file_print_level": 6})

        def read() -> dict[str, float]:
            if not os.path.exists(path):
                return {}
            with open(path, errors="replace") as fh:
                return ipopt_profile(fh.read())

        yield o, read


@contextlib.contextmanager
def _codegen_env(mode: str | None):
    """Set ``$CATJUMP_CODEGEN`` for the solves inside (``solve_jump`` reads it)."""
    from catjump_opt.ocp.assembly import CODEGEN_ENV

    old = os.environ.get(CODEGEN_ENV)
    if mode is not None:
        os.environ[CODEGEN_ENV] = mode
    try:
        yield
    finally:
        if old is None:
            os.environ.pop(CODEGEN_ENV, None)
        else:
            os.environ[CODEGEN_ENV] = old


def _profiled_solve(label: str, cfg: ProblemConfig, opts: Mapping[str, Any], n_int: int,
                    warm_start=None, cache=None) -> tuple[SolveFigures, Any]:
    from catjump_opt.jump.solve import solve_jump

    with _profiled(opts) as (o, read):
        c0 = time.process_time()
        sol = solve_jump(cfg, warm_start=warm_start, ipopt=o, cache=cache)
        cpu = time.process_time() - c0
        prof = read()
    return dataclasses.replace(_figures(label, sol, n_int, cpu), **prof), sol


def _figures(label: str, sol, n_intervals: int, cpu: float) -> SolveFigures:
    r = sol.result
    evals = {k[len("nlp_"):]: v for k, v in r.evaluations.items() if k.startswith("nlp_")}
    stage = sol.coarse
    return SolveFigures(
        label=label, n_var=int(r.x_nlp.size), n_con=int(r.lam_g.size),
        n_intervals=n_intervals, model_time_s=float(sol.setup_time_s),
        build_time_s=float(r.build_time_s), status=r.status, success=bool(r.success),
        iterations=int(r.iterations), objective=float(r.objective),
        solve_time_s=float(r.solve_time_s), eval_time_s=float(r.eval_time_s),
        ipopt_time_s=float(r.ipopt_time_s), evaluations=evals,
        max_violation=float(r.max_violation.value), peak_rss_mb=_peak_rss_mb(),
        cpu_time_s=cpu, compiled_blocks=len(getattr(r, "compiled_blocks", ())),
        coarse_time_s=stage.time_s if stage is not None else 0.0,
        coarse_iterations=stage.iterations if stage is not None else 0,
    )


def run_bench(config: str | Path, *, quick: bool = False, warm: bool = False,
              scaling: bool = False, baseline: bool = False,
              factors: Sequence[int] = (1, 2, 4), refine: bool = True, coarse: bool = True,
              ipopt: Mapping[str, Any] | None = None, log=None, codegen: str | None = None,
              compare_codegen: bool = False, whole: int = 0) -> BenchReport:
    """Run the benchmark on the jump of ``config``.

    Parameters
    ----------
    config : path
        Problem config (TOML).
    quick : bool
        Divide every phase's intervals by :data:`QUICK_DIVISOR` (at least 2).
    warm, scaling, baseline : bool
        Also run the warm re-solve, the mesh-refinement table, the baseline.
    factors : sequence of int
        Interval multipliers of the scaling table.
    refine : bool
        In the scaling table, also solve each refined mesh starting from the 1x solution
        (re-gridded through its interpolating polynomials; label ``"<k>x<1x"``).
    coarse : bool
        In the scaling table, also solve each refined mesh with ``[solver] coarse_start = k``
        (label ``"<k>x coarse"``: the 1x mesh solved cold first, inside the timed solve).
    ipopt : mapping, optional
        Extra Ipopt options for every solve (e.g. ``{"max_iter": 50}``).
    log : callable, optional
        Called with a progress message before each solve.
    codegen : {"off", "auto", "on"}, optional
        Compiled C derivatives for every solve (:mod:`catjump_opt.ocp.assembly`); default
        ``$CATJUMP_CODEGEN``, else ``"auto"`` (the libraries already cached).
    compare_codegen : bool
        Also solve the cold start with ``codegen="off"`` and ``"on"`` side by side (``on``
        compiles what the cache lacks first, untimed).
    whole : int
        Also time the whole ``catjump solve`` command this many times
        (:func:`whole_command_times`; the config as it is, also with ``quick``).

    Returns
    -------
    BenchReport
    """
    from catjump_opt.jump.problem import JumpCache
    from catjump_opt.ocp.assembly import CODEGEN_MODES, default_codegen
    from catjump_opt.ocp.guess import from_result

    if codegen is not None and codegen not in CODEGEN_MODES:
        raise ConfigError("codegen", f"expected one of {CODEGEN_MODES}, got {codegen!r}")
    say = log or (lambda msg: None)
    cfg = load_config(config)
    if quick:
        cfg = with_intervals(cfg, divisor=QUICK_DIVISOR)
    if not all(isinstance(k, int) and k >= 1 for k in factors):
        raise ConfigError("factors", f"expected integers >= 1, got {list(factors)!r}")
    if not isinstance(whole, int) or isinstance(whole, bool) or whole < 0:
        raise ConfigError("whole", f"expected an integer >= 0, got {whole!r}")
    opts = dict(ipopt or {})
    n_int = sum(pc.intervals for pc in cfg.phases)

    with _codegen_env(codegen):
        mode = default_codegen()
        say(f"cold start (codegen {mode})")
        jump_cache = JumpCache()
        cold, sol = _profiled_solve("cold", cfg, opts, n_int, cache=jump_cache)
        say("second build of the same problem (SolverCache)")
        cached = _cached_build(cfg, sol, opts)
        warm_fig = None
        if warm:
            say(f"warm re-solve, roof +{WARM_ROOF_SHIFT} m (JumpCache of the cold start)")
            warm_fig, _ = _profiled_solve("warm", with_roof(cfg, WARM_ROOF_SHIFT), opts, n_int,
                                          warm_start=from_result(sol.result), cache=jump_cache)
        table = []
        if scaling:
            for k in factors:
                if k == 1:
                    table.append(dataclasses.replace(cold, label="1x"))
                    continue
                say(f"scaling {k}x")
                cfg_k = with_intervals(cfg, factor=k)
                n_k = sum(pc.intervals for pc in cfg_k.phases)
                table.append(_profiled_solve(f"{k}x", cfg_k, opts, n_k)[0])
                if refine:
                    say(f"scaling {k}x from the 1x solution")
                    table.append(_profiled_solve(f"{k}x<1x", cfg_k, opts, n_k,
                                                 warm_start=from_result(sol.result))[0])
                if coarse:
                    say(f"scaling {k}x with coarse_start = {k} (the 1x mesh solved first)")
                    table.append(_profiled_solve(f"{k}x coarse", dataclasses.replace(
                        cfg_k, coarse_start=k), opts, n_k)[0])
    compare = ()
    if compare_codegen:
        compare = _compare_codegen(cfg, opts, n_int, say)
    base = None
    if baseline:
        say("baseline (Opti, MX, trapezoidal)")
        base = baseline_solve(cfg, opts)
    whole_s: tuple[float, ...] = ()
    if whole:
        say(f"the whole catjump solve command, {whole} times after one untimed run")
        whole_s = whole_command_times(config, whole)
    return BenchReport(config=str(config), quick=quick, cold=cold, warm=warm_fig,
                       scaling=tuple(table), baseline=base, cached_build_s=cached,
                       codegen=mode, codegen_compare=compare, whole_s=whole_s)


def whole_command_times(config: str | Path, runs: int) -> tuple[float, ...]:
    """Wall times [s] of ``catjump solve CONFIG --out TMP --no-plots --quiet``, each in a
    fresh Python process (imports, problem, guess, solve, check and files: what a user
    waits for), after one untimed run that fills the on-disk caches (problem, crouch, key
    poses) as any earlier command of the same config does.  The processes inherit this
    one's environment (``OMP_NUM_THREADS``, ``CATJUMP_*``); a package whose bytecode is not
    compiled (``PYTHONDONTWRITEBYTECODE``) pays ~0.3 s more per run.

    Raises
    ------
    ConfigError
        ``runs`` not an integer >= 1.
    CatjumpError
        A run exits with a code other than 0 (solved) or 1 (solve failed, files written).
    """
    import subprocess
    import sys

    from catjump_opt.errors import CatjumpError

    if not isinstance(runs, int) or isinstance(runs, bool) or runs < 1:
        raise ConfigError("whole", f"expected an integer >= 1, got {runs!r}")
    times = []
    with tempfile.TemporaryDirectory(prefix="catjump_whole_") as tmp:
        cmd = [sys.executable, "-m", "catjump_opt.cli", "solve", str(config), "--out",
               str(Path(tmp) / "run"), "--no-plots", "--quiet"]
        for k in range(runs + 1):
            t0 = time.perf_counter()
            p = subprocess.run(cmd, capture_output=True, text=True)
            dt = time.perf_counter() - t0
            if p.returncode not in (0, 1):
                tail = (p.stderr or p.stdout).strip().splitlines()[-3:]
                raise CatjumpError(f"catjump solve {config} exited with {p.returncode}: "
                                   + " | ".join(tail))
            if k:
                times.append(dt)
    return tuple(times)


def _compare_codegen(cfg: ProblemConfig, opts: Mapping[str, Any], n_int: int,
                     say) -> tuple[SolveFigures, ...]:
    """Cold solves with the SX and the compiled per-interval derivatives, same options."""
    from catjump_opt.jump.problem import build_jump_problem
    from catjump_opt.jump.solve import transcription_of
    from catjump_opt.ocp.assembly import structured_derivatives
    from catjump_opt.ocp.build import build

    say("codegen: compiling what the cache lacks (untimed)")
    structured_derivatives(build(build_jump_problem(cfg).spec, transcription_of(cfg)),
                           codegen="on")
    out = []
    for mode, label in (("off", "SX"), ("auto", "C")):
        with _codegen_env(mode):
            say(f"codegen comparison: cold start, {label}")
            out.append(_profiled_solve(label, cfg, opts, n_int)[0])
    return tuple(out)


def _cached_build(cfg: ProblemConfig, sol, opts: Mapping[str, Any]) -> float:
    """Build time of the second of two solves of ``sol``'s problem sharing a SolverCache."""
    from catjump_opt.jump.solve import DEFAULT_IPOPT, transcription_of
    from catjump_opt.ocp.guess import from_result
    from catjump_opt.ocp.solve import SolverCache, solve

    o = dict(DEFAULT_IPOPT)
    o.update(cfg.ipopt)
    o.update(opts)
    o["max_iter"] = 0
    cache = SolverCache()
    guess = from_result(sol.result)
    tr = transcription_of(cfg)
    solve(sol.problem.spec, tr, guess, o, cache=cache)
    return float(solve(sol.problem.spec, tr, guess, o, cache=cache).build_time_s)


# ---------------------------------------------------------------------------------------------
# baseline


def baseline_solve(cfg: ProblemConfig, ipopt: Mapping[str, Any] | None = None) -> SolveFigures:
    """Solve the jump the straightforward way, for comparison.

    CasADi ``Opti`` (MX), trapezoidal collocation on the Hermite–Simpson state points (the same
    number of state points, so ``2 N`` intervals per phase), constraints added node by node,
    no variable scaling, CasADi's own derivatives of the MX graph, default Ipopt options
    (MUMPS).  The initial guess is the cold-start guess sampled at the nodes (a cruder guess
    does not converge, which would make the comparison meaningless).
    """
    from catjump_opt.jump.guess import initial_guess
    from catjump_opt.jump.problem import build_jump_problem
    from catjump_opt.jump.solve import DEFAULT_IPOPT
    from catjump_opt.ocp.build import build
    from catjump_opt.ocp.guess import initial_point
    from catjump_opt.ocp.transcription import HermiteSimpson

    c0 = time.process_time()
    t0 = time.perf_counter()
    jp = build_jump_problem(cfg)
    guess = initial_guess(jp)
    spec = jp.spec
    ref = build(spec, HermiteSimpson())
    v0, _, _ = initial_point(ref, guess)
    values, _ = ref.unpack(v0)
    t_model = time.perf_counter() - t0

    t0 = time.perf_counter()
    opti = ca.Opti()
    J = 0
    ends = {}
    T_all = []
    n_int = 0
    for i, ph in enumerate(spec.phases):
        lay = ref.layouts[ph.name]
        pv = values[ph.name]
        M = lay.n_xpts
        s = lay.s_x
        n_int += M - 1
        X = opti.variable(ph.n_x, M)
        U = opti.variable(ph.n_u, M) if ph.n_u else ca.MX(0, M)
        Z = opti.variable(ph.n_z, M) if ph.n_z else ca.MX(0, M)
        p = opti.variable(ph.n_p) if ph.n_p else ca.MX(0, 1)
        T = opti.variable()
        T_all.append(T)
        # guess: the cold-start values at the state points (u, z interpolated onto them)
        opti.set_initial(X, pv.X)
        for var, val in ((U, pv.U), (Z, pv.Z)):
            if val.shape[0]:
                opti.set_initial(var, np.vstack([np.interp(s, lay.s_uz, row) for row in val]))
        if ph.n_p:
            opti.set_initial(p, pv.p)
        opti.set_initial(T, pv.T)
        # bounds
        for var, kind in ((X, "x"), (U, "u"), (Z, "z")):
            lo, hi = ph.bounds(kind)
            for m in range(var.shape[0]):
                if np.isfinite(lo[m]):
                    opti.subject_to(var[m, :] >= lo[m])
                if np.isfinite(hi[m]):
                    opti.subject_to(var[m, :] <= hi[m])
        for kind, col in (("x0", 0), ("xf", M - 1)):
            lo, hi = ph.bounds(kind)
            for m in range(ph.n_x):
                if np.isfinite(lo[m]) and lo[m] == hi[m]:
                    opti.subject_to(X[m, col] == lo[m])
                else:
                    if np.isfinite(lo[m]):
                        opti.subject_to(X[m, col] >= lo[m])
                    if np.isfinite(hi[m]):
                        opti.subject_to(X[m, col] <= hi[m])
        lo, hi = ph.bounds("p")
        for m in range(ph.n_p):
            if lo[m] == hi[m]:
                opti.subject_to(p[m] == lo[m])
            else:
                if np.isfinite(lo[m]):
                    opti.subject_to(p[m] >= lo[m])
                if np.isfinite(hi[m]):
                    opti.subject_to(p[m] <= hi[m])
        d0, d1 = float(ph.duration[0]), float(ph.duration[1])
        if d0 == d1:
            opti.subject_to(T == d0)
        else:
            opti.subject_to(opti.bounded(d0, T, d1))
        # dynamics (trapezoidal), path constraints and running cost, node by node
        dyn = spec.function(f"phases[{i}].dynamics")
        L = spec.function(f"phases[{i}].running_cost")
        F = [dyn(X[:, k], U[:, k], Z[:, k], p) for k in range(M)]
        Lk = [L(X[:, k], U[:, k], Z[:, k], p) for k in range(M)] if L is not None else None
        for k in range(M - 1):
            h = T * float(s[k + 1] - s[k])
            opti.subject_to(X[:, k + 1] - X[:, k] - h / 2 * (F[k] + F[k + 1]) == 0)
            if Lk is not None:
                J = J + h / 2 * (Lk[k] + Lk[k + 1])
        for ci, c in enumerate(ph.path):
            fn = spec.function(f"phases[{i}].path[{ci}].fn")
            nodes = range(M) if c.where == "all" else (M - 1,)
            for k in nodes:
                _bounded(opti, fn(X[:, k], U[:, k], Z[:, k], p), c.lb, c.ub)
        for ci, c in enumerate(ph.boundary):
            fn = spec.function(f"phases[{i}].boundary[{ci}].fn")
            _bounded(opti, fn(X[:, 0], X[:, -1], p, T), c.lb, c.ub)
        phi = spec.function(f"phases[{i}].terminal_cost")
        if phi is not None:
            J = J + phi(X[:, 0], X[:, -1], p, T)
        ends[ph.name] = (X[:, 0], X[:, -1], p)
    for j, lk in enumerate(spec.links):
        w = opti.variable(lk.n_w) if lk.n_w else ca.MX(0, 1)
        lo, hi = lk.w_bound_arrays()
        for m in range(lk.n_w):
            if np.isfinite(lo[m]):
                opti.subject_to(w[m] >= lo[m])
            if np.isfinite(hi[m]):
                opti.subject_to(w[m] <= hi[m])
        _, xfb, pb = ends[lk.before]
        x0a, _, pa = ends[lk.after]
        _bounded(opti, spec.function(f"links[{j}].fn")(xfb, pb, x0a, pa, w), lk.lb, lk.ub)
        cost = spec.function(f"links[{j}].cost")
        if cost is not None:
            J = J + cost(xfb, pb, x0a, pa, w)
    if spec.total_duration is not None:
        opti.subject_to(opti.bounded(float(spec.total_duration[0]), sum(T_all),
                                     float(spec.total_duration[1])))
    opti.minimize(J * float(spec.objective_scale))
    ip = {"linear_solver": "mumps", "print_level": 0, "sb": "yes"}
    ip.update({k: v for k, v in DEFAULT_IPOPT.items() if k in ("max_iter", "tol")})
    ip.update(ipopt or {})
    opti.solver("ipopt", {"print_time": False, "error_on_fail": False}, ip)
    t_build = time.perf_counter() - t0
    t0 = time.perf_counter()
    try:
        sol = opti.solve()
        stats = sol.stats()
        obj = float(sol.value(J))
        g_val = np.asarray(sol.value(opti.g)).ravel()
    except RuntimeError:  # pragma: no cover - error_on_fail=False keeps this rare
        stats = opti.stats()
        obj = float(opti.debug.value(J))
        g_val = np.asarray(opti.debug.value(opti.g)).ravel()
    t_solve = time.perf_counter() - t0
    lbg = np.asarray(opti.debug.value(opti.lbg)).ravel()
    ubg = np.asarray(opti.debug.value(opti.ubg)).ravel()
    with np.errstate(invalid="ignore"):
        viol = float(np.max(np.maximum(np.maximum(lbg - g_val, g_val - ubg), 0.0), initial=0.0))
    evals = {k[len("t_wall_nlp_"):]: (int(stats.get("n_call_nlp_" + k[len("t_wall_nlp_"):], 0)),
                                      float(v))
             for k, v in stats.items() if k.startswith("t_wall_nlp_")}
    t_eval = sum(t for _, t in evals.values())
    return SolveFigures(
        label="baseline", n_var=int(opti.nx), n_con=int(opti.ng), n_intervals=n_int,
        model_time_s=t_model, build_time_s=t_build,
        status=str(stats.get("return_status", "Unknown")),
        success=bool(stats.get("success", False)), iterations=int(stats.get("iter_count", 0)),
        objective=obj, solve_time_s=t_solve, eval_time_s=t_eval,
        ipopt_time_s=max(t_solve - t_eval, 0.0), evaluations=evals, max_violation=viol,
        peak_rss_mb=_peak_rss_mb(), cpu_time_s=time.process_time() - c0,
    )


def _bounded(opti: ca.Opti, expr: ca.MX, lb: Any, ub: Any) -> None:
    """Add ``lb <= expr <= ub`` element by element (equalities where ``lb == ub``)."""
    n = int(expr.numel())
    lo = np.broadcast_to(np.asarray(lb, dtype=float).ravel(), (n,)) if np.size(lb) in (1, n) \
        else np.asarray(lb, dtype=float)
    hi = np.broadcast_to(np.asarray(ub, dtype=float).ravel(), (n,)) if np.size(ub) in (1, n) \
        else np.asarray(ub, dtype=float)
    for m in range(n):
        if lo[m] == hi[m]:
            opti.subject_to(expr[m] == lo[m])
        elif np.isfinite(lo[m]) and np.isfinite(hi[m]):
            opti.subject_to(opti.bounded(lo[m], expr[m], hi[m]))
        elif np.isfinite(lo[m]):
            opti.subject_to(expr[m] >= lo[m])
        elif np.isfinite(hi[m]):
            opti.subject_to(expr[m] <= hi[m])


# ---------------------------------------------------------------------------------------------
# text output


def _row(label: str, value: str) -> str:
    return f"  {label:<34} {value}"


def _ipopt_rows(s: SolveFigures) -> list[str]:
    """Ipopt's own CPU split: linear solver (factorizations, back-solves)."""
    it = max(s.iterations, 1)
    lin_share = 100.0 * s.linear_solver_cpu_s / s.ipopt_cpu_s if s.ipopt_cpu_s > 0 \
        else float("nan")
    return [
        _row("Ipopt CPU per iteration [ms]", f"{1e3 * s.ipopt_cpu_s / it:.2f}"),
        _row("  linear solver CPU/iter [ms]",
             f"{1e3 * s.linear_solver_cpu_s / it:.2f} ({lin_share:.0f} % of Ipopt CPU)"),
        _row("  KKT factorizations/iter", f"{s.factorizations_per_iteration:.2f}"),
        _row("  CPU per factorization [ms]", f"{s.ms_per_factorization:.2f}"),
        _row("  back-solves CPU/iter [ms]", f"{1e3 * s.backsolve_cpu_s / it:.2f}"),
    ]


def _ms_per_call(evaluations: dict, name: str, none: float) -> float:
    """Mean wall time of one call of CasADi function ``name`` [ms] (``none`` if not called)."""
    calls, tot = evaluations.get(name, (0, 0.0))
    return 1e3 * tot / calls if calls else none


def format_report(rep: BenchReport) -> str:
    """The benchmark as a plain-text table (one ``label  value`` line per figure)."""
    c = rep.cold
    out = [f"catjump bench: {rep.config}" + ("  (quick)" if rep.quick else ""), "",
           "cold start"]
    out.append(_row("NLP variables", f"{c.n_var}"))
    out.append(_row("NLP constraints", f"{c.n_con}"))
    out.append(_row("collocation intervals", f"{c.n_intervals}"))
    out.append(_row("build: model + guess [s]", f"{c.model_time_s:.3f}"))
    out.append(_row("build: NLP + solver setup [s]", f"{c.build_time_s:.3f}"))
    out.append(_row("build again, same spec, cached [s]", f"{rep.cached_build_s:.3f}"))
    out.append(_row("status", c.status))
    out.append(_row("objective", f"{c.objective:.6g}"))
    out.append(_row("Ipopt iterations", f"{c.iterations}"))
    out.append(_row("solve wall time [s]", f"{c.solve_time_s:.3f}"))
    out.append(_row("time per iteration [ms]", f"{c.per_iteration_ms:.2f}"))
    share = 100.0 * c.eval_time_s / max(c.solve_time_s, 1e-12)
    out.append(_row("function evaluation [s]", f"{c.eval_time_s:.3f} ({share:.0f} %)"))
    out.append(_row("Ipopt internals [s]", f"{c.ipopt_time_s:.3f}"))
    for name in FUNCTIONS:
        calls = c.evaluations.get(name, (0, 0.0))[0]
        per = _ms_per_call(c.evaluations, name, 0.0)
        out.append(_row(f"  eval {name} [ms/call x calls]", f"{per:.3f} x {calls}"))
    out += _ipopt_rows(c)
    out.append(_row("compiled derivatives (codegen)",
                    f"{c.compiled_blocks} blocks ({rep.codegen})"))
    out.append(_row("max constraint violation", f"{c.max_violation:.2e}"))
    out.append(_row("CPU time, model+build+solve [s]", f"{c.cpu_time_s:.3f}"))
    out.append(_row("peak memory [MB]", f"{c.peak_rss_mb:.0f}"))
    if rep.warm is not None:
        w = rep.warm
        out += ["", f"warm re-solve (roof +{WARM_ROOF_SHIFT} m)"]
        out.append(_row("status", w.status))
        out.append(_row("objective", f"{w.objective:.6g}"))
        out.append(_row("Ipopt iterations", f"{w.iterations}"))
        out.append(_row("solve wall time [s]", f"{w.solve_time_s:.3f}"))
        out.append(_row("build: model + guess [s]", f"{w.model_time_s:.3f}"))
        out.append(_row("build: NLP + solver setup [s]", f"{w.build_time_s:.3f}"))
        out.append(_row("whole re-solve, build + solve [s]", f"{w.total_time_s:.3f}"))
        out.append(_row("compiled derivatives (codegen)", f"{w.compiled_blocks} blocks"))
        out.append(_row("time per iteration [ms]", f"{w.per_iteration_ms:.2f}"))
        out += _ipopt_rows(w)
        out.append(_row("CPU time, model+build+solve [s]", f"{w.cpu_time_s:.3f}"))
        out.append(_row("max constraint violation", f"{w.max_violation:.2e}"))
    if rep.scaling:
        out += ["", "mesh refinement (<1x: started from the 1x solution; coarse: "
                "[solver] coarse_start = k, the 1x mesh solved first, its time and iterations "
                "included in whole[s], cpu[s] and +coarse; cpu: process CPU time, less "
                "sensitive to other load)",
                f"  {'mesh':<9}{'intervals':>10}{'variables':>10}{'iter':>6}{'+coarse':>8}"
                f"{'solve[s]':>10}{'ms/iter':>9}{'time/1x':>9}{'whole[s]':>10}{'whole/1x':>9}"
                f"{'cpu[s]':>9}{'cpu/1x':>8}{'objective':>12}  status"]
        t1 = rep.scaling[0].solve_time_s
        w1 = rep.scaling[0].total_time_s
        c1 = rep.scaling[0].cpu_time_s
        for s in rep.scaling:
            out.append(f"  {s.label:<9}{s.n_intervals:>10}{s.n_var:>10}{s.iterations:>6}"
                       f"{s.coarse_iterations:>8}"
                       f"{s.solve_time_s:>10.3f}{s.per_iteration_ms:>9.2f}"
                       f"{s.solve_time_s / max(t1, 1e-12):>9.2f}{s.total_time_s:>10.3f}"
                       f"{s.total_time_s / max(w1, 1e-12):>9.2f}{s.cpu_time_s:>9.2f}"
                       f"{s.cpu_time_s / max(c1, 1e-12):>8.2f}{s.objective:>12.6g}  "
                       f"{s.status}")
    if rep.codegen_compare:
        out += ["", "codegen: cold start with SX (virtual machine) and compiled C derivatives",
                f"  {'deriv':<6}{'iter':>6}{'solve[s]':>10}{'ms/iter':>9}{'eval[s]':>9}"
                f"{'eval %':>8}{'hess_l ms':>10}{'jac_g ms':>9}{'lin/it ms':>10}{'objective':>12}"]
        for s in rep.codegen_compare:
            per = {name: _ms_per_call(s.evaluations, name, float("nan"))
                   for name in ("hess_l", "jac_g")}
            lin = 1e3 * s.linear_solver_cpu_s / max(s.iterations, 1)
            out.append(f"  {s.label:<6}{s.iterations:>6}{s.solve_time_s:>10.3f}"
                       f"{s.per_iteration_ms:>9.2f}{s.eval_time_s:>9.3f}"
                       f"{100 * s.eval_time_s / max(s.solve_time_s, 1e-12):>8.0f}"
                       f"{per['hess_l']:>10.2f}{per['jac_g']:>9.2f}{lin:>10.2f}"
                       f"{s.objective:>12.6g}")
    if rep.baseline is not None:
        b = rep.baseline
        out += ["", "baseline (Opti, MX, trapezoidal, CasADi derivatives, unscaled)"]
        out.append(_row("NLP variables", f"{b.n_var}"))
        out.append(_row("NLP constraints", f"{b.n_con}"))
        out.append(_row("status", b.status))
        out.append(_row("objective", f"{b.objective:.6g}"))
        out.append(_row("Ipopt iterations", f"{b.iterations}"))
        out.append(_row("build [s]", f"{b.model_time_s + b.build_time_s:.3f}"))
        out.append(_row("solve wall time [s]", f"{b.solve_time_s:.3f}"))
        out.append(_row("time per iteration [ms]", f"{b.per_iteration_ms:.2f}"))
        out.append(_row("CPU time, model+build+solve [s]", f"{b.cpu_time_s:.3f}"))
        out.append(_row("max constraint violation", f"{b.max_violation:.2e}"))
        out.append(_row("baseline / cold total time", f"{rep.baseline_ratio:.2f}"))
        out.append(_row("baseline / cold CPU time", f"{rep.baseline_cpu_ratio:.2f}"))
    if rep.whole_s:
        w = np.asarray(rep.whole_s)
        out += ["", f"whole `catjump solve {rep.config} --no-plots --quiet` (fresh processes, "
                    "after one untimed run)"]
        out.append(_row("runs", f"{w.size}"))
        out.append(_row("wall time min / median / max [s]",
                        f"{w.min():.2f} / {np.median(w):.2f} / {w.max():.2f}"))
    return "\n".join(out) + "\n"
