"""Structured first and second derivatives of a transcribed NLP.

CasADi's default for an MX NLP is to differentiate the whole MX graph: the Jacobian and the
Hessian of the Lagrangian are then obtained by many directional sweeps through the mapped
per-interval calls (one per colour of the sparsity pattern).  Here every phase's per-interval
Function is differentiated *once*, symbolically in SX, on its own local inputs
``y = [vec X, vec U, vec Z, p, T]`` (scaled NLP variables):

* ``jac(y) -> nonzeros of d[defects; path]/dy``,
* ``hess(y, lam, sigma) -> nonzeros of triu d2(sigma cost + lam . g)/dy2``,
* ``grad(y) -> nonzeros of d cost/dy``,

and those small Functions are ``map``-ped over the intervals.  The global matrices are
assembled from the mapped nonzeros by one constant gather (Jacobian: every row belongs to
exactly one interval, so no two local entries share a global position) or one constant sparse
sum (Hessian and gradient: neighbouring intervals share their knot, ``p`` and ``T``).  The
remaining rows (final-point, boundary, link, total-duration) form one small Function of the
whole decision vector, expanded to SX when possible and differentiated directly.

The result is three Functions with the signatures ``nlpsol``'s Ipopt plugin expects for its
``grad_f``, ``jac_g`` and ``hess_lag`` options.

C code generation (``codegen``)
-------------------------------
The per-interval ``jac``/``hess``/``grad`` Functions of a phase (and those of the rest block,
when it is SX) can be generated as C, compiled to a shared library and loaded with
``casadi.external`` (about 3x faster than CasADi's SX virtual machine, bit-identical results
in every check).  The libraries are cached on disk in :func:`cache_dir`
(``$CATJUMP_CACHE_DIR``, else ``$XDG_CACHE_HOME/catjump_opt``, else ``~/.cache/catjump_opt``),
one per phase, named by the SHA-256 of the generated C source, the compiler, its flags,
CasADi's version and the platform: phases with the same equations share one library, a
changed equation is a new file.  A small index (``index/<fingerprint>``: a SHA-256 of the
serialized interval Function, its scales, the objective scale, the same versions and this
module's differentiation code, holding the source key and the derivatives' sparsity patterns)
lets a lookup skip generating the source and differentiating symbolically.

* ``"off"``: never.
* ``"auto"`` (default, or ``$CATJUMP_CODEGEN``): use a compiled library for the blocks the
  cache already holds (a warm cache); never compile, never write.  A lookup costs a few
  milliseconds.
* ``"on"``: generate and compile what is missing (``cc -O1``, about 40 s for the wall jump's
  six libraries on two cores, compiled in parallel; ``$CATJUMP_CC_OPT=-O0`` compiles 4x
  faster and evaluates about 2x slower), record it, load.  Without a C compiler:
  ``CatjumpError``.
"""

from __future__ import annotations

import functools
import hashlib
import inspect
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from catjump_opt.errors import CatjumpError
from catjump_opt.ocp.build import NLP, IntervalBlock

_MAP_MODES = ("serial", "thread")
#: Values of ``codegen`` (and of ``$CATJUMP_CODEGEN``).
CODEGEN_MODES = ("off", "auto", "on")
#: Environment variable overriding the cache directory.
CACHE_ENV = "CATJUMP_CACHE_DIR"
#: Environment variable giving the default ``codegen`` mode.
CODEGEN_ENV = "CATJUMP_CODEGEN"
#: Environment variable choosing gcc's optimisation level (part of the cache key).
CC_OPT_ENV = "CATJUMP_CC_OPT"
#: Optimisation levels accepted in ``$CATJUMP_CC_OPT``.
CC_OPT_LEVELS = ("-O0", "-O1", "-O2", "-O3", "-Os")
#: The default level.  Measured on the wall jump's libraries (merged subexpressions): -O1
#: evaluates the Jacobian 2.3x and the Hessian 2.1x faster than -O0 (0.80 / 1.44 ms against
#: 1.80 / 3.04 ms per call) and compiles in 42 s instead of 10 s, once per model.
CC_OPT_DEFAULT = "-O1"
#: Flags besides the optimisation level.
CC_FLAGS = ("-fPIC", "-shared")
#: Names of the generated per-interval functions inside every library.
_CG_NAMES = {"jac": "cj_interval_jac", "hess": "cj_interval_hess", "grad": "cj_interval_grad",
             "val": "cj_interval_val"}


@dataclass(frozen=True)
class Derivatives:
    """Structured derivative Functions of an :class:`~catjump_opt.ocp.build.NLP`.

    Attributes
    ----------
    grad_f : casadi.Function
        ``(x, p) -> (f, grad_f_x)``; ``grad_f_x`` dense, shape (n_var, 1).
    g : casadi.Function
        ``x -> g``, shape (n_con, 1): the constraint rows from the same mapped per-interval
        value Functions (compiled with the derivatives when they are), in the rows' order.
        ``ocp.solve`` hands ``g(x)`` to ``nlpsol`` instead of the MX graph ``NLP.g`` (equal
        to rounding, ~1e-14), so that ``nlp_g`` runs compiled too.
    jac_g : casadi.Function
        ``(x, p) -> (g, jac_g_x)``; ``jac_g_x`` sparse, shape (n_con, n_var).
    hess_lag : casadi.Function
        ``(x, p, lam_f, lam_g) -> triu_hess_gamma_x_x``; upper triangle of
        ``d2(lam_f f + lam_g . g)/dx2``, sparse, shape (n_var, n_var).
    local : dict of str -> casadi.Function
        The per-interval ``jac``/``hess``/``grad`` Functions by ``"<phase>.<kind>"``: SX, or
        the compiled ones for the phases whose libraries came from the cache (those phases
        are not differentiated symbolically at all).
    compiled : dict of str -> str
        Phase name (``"<rest>"`` for the final-point/boundary/link rows) -> path of the
        compiled library used for it (those evaluated by the SX virtual machine are absent).
    """

    grad_f: ca.Function
    g: ca.Function
    jac_g: ca.Function
    hess_lag: ca.Function
    local: dict
    compiled: dict = field(default_factory=dict)

    def options(self, exact_hessian: bool = True) -> dict:
        """The ``nlpsol`` options that install these Functions."""
        out = {"grad_f": self.grad_f, "jac_g": self.jac_g}
        if exact_hessian:
            out["hess_lag"] = self.hess_lag
        return out


@dataclass(frozen=True)
class _Local:
    """Symbolic derivatives of one block on its local inputs."""

    grad: ca.Function
    jac: ca.Function
    hess: ca.Function
    val: ca.Function
    grad_sp: ca.Sparsity
    jac_sp: ca.Sparsity
    hess_sp: ca.Sparsity


def _nz(expr: ca.SX) -> ca.SX:
    """The structural nonzeros of ``expr`` as a column."""
    return ca.sparsity_cast(expr, ca.Sparsity.dense(expr.nnz(), 1))


def _local_derivatives(blk: IntervalBlock, obj_scale: float) -> _Local:
    """Differentiate one phase's interval Function on its scaled local inputs."""
    n_y = blk.var_index.shape[0]
    y = ca.SX.sym("y", n_y)
    frac = ca.SX.sym("frac")
    phys = y * ca.DM(blk.var_scale)
    args = []
    o = 0
    for r, c in blk.shapes:
        args.append(ca.reshape(phys[o:o + r * c], r, c))
        o += r * c
    T = phys[o]
    defects, path, cost = blk.function(*args, T * frac)
    g = ca.vertcat(defects, path)
    cost = cost * obj_scale
    lam = ca.SX.sym("lam", g.numel())
    sigma = ca.SX.sym("sigma")
    jac = ca.jacobian(g, y)
    grad = ca.jacobian(cost, y)
    hess = ca.triu(ca.hessian(sigma * cost + ca.dot(lam, g), y)[0])
    name = blk.function.name()
    # No {"cse": True} for these SX Functions (the virtual machine's): merging common
    # subexpressions costs ~3 s of symbolic work for the jump.  The generated C merges them
    # (_renamed), which cache hits need not redo.  (On the former Hermite-Simpson default the
    # rounding changes once moved vertical_jump to a worse optimum, 4.59 instead of 2.73.)
    return _Local(
        grad=ca.Function(f"{name}_grad", [y, frac], [_nz(grad)], ["y", "frac"], ["grad"]),
        jac=ca.Function(f"{name}_jac", [y, frac], [_nz(jac)], ["y", "frac"], ["jac"]),
        hess=ca.Function(f"{name}_hess", [y, frac, lam, sigma], [_nz(hess)],
                         ["y", "frac", "lam", "sigma"], ["hess"]),
        val=ca.Function(f"{name}_val", [y, frac], [g], ["y", "frac"], ["g"]),
        grad_sp=grad.sparsity(), jac_sp=jac.sparsity(), hess_sp=hess.sparsity(),
    )


def _rest_expanded(nlp: NLP) -> ca.Function | None:
    """The rest block's Function expanded to SX (then its derivatives can be generated as C),
    or None when it holds MX-only operations."""
    try:
        return nlp.rest.function.expand()
    except RuntimeError:
        return None


def _rest_derivatives(nlp: NLP) -> _Local:
    """Derivatives of the rest block on the whole decision vector (``frac`` unused)."""
    fn = _rest_expanded(nlp)
    sym = ca.SX if fn is not None else ca.MX
    fn = fn if fn is not None else nlp.rest.function
    v = sym.sym("v", nlp.n_var)
    frac = sym.sym("frac", 0, 1)
    lam = sym.sym("lam", fn.numel_out(1))
    sigma = sym.sym("sigma")
    cost, g = fn(v)
    grad = ca.jacobian(cost, v)
    jac = ca.jacobian(g, v)
    hess = ca.triu(ca.hessian(sigma * cost + ca.dot(lam, g), v)[0])
    return _Local(
        grad=ca.Function("nlp_rest_grad", [v, frac], [_nz(grad)]),
        jac=ca.Function("nlp_rest_jac", [v, frac], [_nz(jac)]),
        hess=ca.Function("nlp_rest_hess", [v, frac, lam, sigma], [_nz(hess)]),
        val=ca.Function("nlp_rest_val", [v, frac], [g]),
        grad_sp=grad.sparsity(), jac_sp=jac.sparsity(), hess_sp=hess.sparsity(),
    )


def _triplets(sp: ca.Sparsity) -> tuple[np.ndarray, np.ndarray]:
    r, c = sp.get_triplet()
    return np.asarray(r, dtype=np.int64), np.asarray(c, dtype=np.int64)


def _sum_matrix(n_out: int, targets: np.ndarray) -> ca.DM:
    """Constant sparse ``A (n_out, M)`` with ``A[targets[m], m] = 1``."""
    m = targets.size
    sp = ca.Sparsity.triplet(n_out, m, targets.tolist(), list(range(m)))
    return ca.DM(sp, 1.0)



# ---------------------------------------------------------------------------------------------
# C code generation with an on-disk cache


def cache_dir() -> Path:
    """Directory of the compiled-derivative cache (not created here)."""
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "catjump_opt"


def compiler() -> str | None:
    """The C compiler used for code generation (``$CC``, else ``cc``/``gcc``), or None."""
    for name in (os.environ.get("CC"), "cc", "gcc"):
        if name:
            path = shutil.which(name)
            if path:
                return path
    return None


def cc_flags() -> tuple[str, ...]:
    """Compiler flags: ``$CATJUMP_CC_OPT`` (default :data:`CC_OPT_DEFAULT`), then
    :data:`CC_FLAGS`."""
    opt = os.environ.get(CC_OPT_ENV, "").strip() or CC_OPT_DEFAULT
    if opt not in CC_OPT_LEVELS:
        raise CatjumpError(f"{CC_OPT_ENV}: expected one of {CC_OPT_LEVELS}, got {opt!r}")
    return (opt, *CC_FLAGS)


def default_codegen() -> str:
    """``$CATJUMP_CODEGEN`` if set, else ``"auto"``."""
    mode = os.environ.get(CODEGEN_ENV, "auto").strip().lower() or "auto"
    if mode not in CODEGEN_MODES:
        raise CatjumpError(f"{CODEGEN_ENV}: expected one of {CODEGEN_MODES}, got {mode!r}")
    return mode


def _renamed(f: ca.Function, name: str) -> ca.Function:
    """``f`` (SX) under another name, so that equal phases generate equal sources, with
    common subexpressions merged (CasADi's ``cse``).

    The merge is for the generated C only: it removes 30-35 % of the instructions (a stance
    interval's Hessian 58k -> 41k) and as much of the compiled evaluation time, but costs
    about 3 s of symbolic work for the jump's phases, which the libraries found in the cache
    need not pay.  The compiled values then differ from the SX virtual machine's by rounding
    (the tests ask 1e-12); measured on six cold solves of ``wall_roof_jump.toml`` (roof and
    wall moved), the iterations and optima were the same with and without it.
    """
    args = f.sx_in()
    return ca.Function(name, args, f.call(args), f.name_in(), f.name_out(), {"cse": True})


def _source(loc: _Local) -> str:
    """C source of one phase's four per-interval Functions (names of :data:`_CG_NAMES`)."""
    cg = ca.CodeGenerator("catjump_interval.c")
    for kind in ("jac", "hess", "grad", "val"):
        cg.add(_renamed(getattr(loc, kind), _CG_NAMES[kind]))
    return cg.dump()


def _platform() -> str:
    """Machine and OS: a library built elsewhere (a shared home directory) is another key."""
    return f"{sys.platform}-{platform.machine()}"


def _key(source: str, cc: str) -> str:
    """SHA-256 of the C source, compiler, flags, CasADi version and platform."""
    h = hashlib.sha256()
    for part in (source, os.path.basename(cc), " ".join(cc_flags()), ca.__version__,
                 _platform()):
        h.update(part.encode())
        h.update(b"\0")
    return h.hexdigest()


def _compile_all(jobs: dict[str, str], cc: str, folder: Path) -> None:
    """Compile ``{key: source}`` into ``folder/<key>.so`` (in parallel, atomic renames)."""
    folder.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix="build-", dir=folder))
    try:
        running = []
        for key, src in jobs.items():
            c_file = tmp / f"{key}.c"
            c_file.write_text(src)
            so_tmp = tmp / f"{key}.so"
            cmd = [cc, *cc_flags(), str(c_file), "-o", str(so_tmp), "-lm"]
            running.append((key, so_tmp, subprocess.Popen(
                cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)))
            active = [r[2] for r in running if r[2].poll() is None]
            if len(active) >= (os.cpu_count() or 1):
                active[0].wait()
        errors = []
        for key, so_tmp, proc in running:
            _, err = proc.communicate()
            if proc.returncode != 0:
                errors.append(err.strip()[-500:])
                continue
            os.replace(so_tmp, folder / f"{key}.so")
        if errors:
            raise CatjumpError(f"compiling the generated derivatives failed: {errors[0]}")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


#: Name of the rest block (final-point, boundary, link rows) among the compiled items.
REST = "<rest>"


def _describe(blk: IntervalBlock, obj_scale: float) -> list[str]:
    """What the derivative Functions of ``blk`` are made of (for :func:`_fingerprint`)."""
    return [blk.function.serialize(), repr(blk.shapes), repr(obj_scale),
            np.asarray(blk.var_scale, dtype=float).tobytes().hex()]


@functools.lru_cache(maxsize=1)
def _generator_code() -> str:
    """The source of this module's functions that differentiate and generate (part of every
    index fingerprint: a change of them is a cache miss).  Read once per process."""
    try:
        return "".join(inspect.getsource(f) for f in (_local_derivatives, _rest_derivatives,
                                                      _rest_expanded, _source, _renamed))
    except (OSError, TypeError):  # pragma: no cover - no source files: no index hits
        return f"no-source-{os.getpid()}-{id(_local_derivatives)}"


def _fingerprint(parts: list[str], cc: str) -> str:
    """Cheap key of what a generated source depends on (the index of the cache).

    ``parts`` (the serialized Function and its scales, see :func:`_describe`), CasADi's
    version, the compiler and flags, and the code of this module that differentiates and
    generates: computing it costs milliseconds, generating the source about 0.2 s a phase.
    """
    h = hashlib.sha256()
    for part in (*parts, ca.__version__, os.path.basename(cc), " ".join(cc_flags()), _platform(),
                 _generator_code()):
        h.update(part.encode())
        h.update(b"\0")
    return h.hexdigest()


def _index_entry(path: Path) -> tuple[str, dict[str, ca.Sparsity]] | None:
    """``(source key, sparsities)`` of an index entry, or None (absent, old or unreadable)."""
    try:
        data = json.loads(path.read_text())
        sps = {k: ca.Sparsity.deserialize(v) for k, v in data["sparsity"].items()}
        return str(data["key"]), sps
    except (OSError, ValueError, KeyError, TypeError, RuntimeError):
        return None


def _checked_mode(codegen: str | None) -> str:
    """``codegen`` (default :func:`default_codegen`), checked; unless ``off``, also
    ``$CATJUMP_CC_OPT`` (a bad level is an error even when the cache has nothing yet)."""
    mode = default_codegen() if codegen is None else codegen
    if mode not in CODEGEN_MODES:
        raise CatjumpError(f"codegen: expected one of {CODEGEN_MODES}, got {mode!r}")
    if mode != "off":
        cc_flags()
    return mode


def _cache_folder(mode: str) -> tuple[str, Path] | None:
    """``(compiler, cache folder)`` when ``mode`` may use the cache, else None (``off``; no
    compiler under ``auto``; ``auto`` with no index yet).  ``on`` without a compiler raises."""
    if mode == "off":
        return None
    cc = compiler()
    if cc is None:
        if mode == "on":
            raise CatjumpError("codegen='on' needs a C compiler (set $CC)")
        return None
    folder = cache_dir()
    if mode == "auto" and not (folder / "index").is_dir():
        return None
    return cc, folder


def _libraries(prints: dict[str, str], generate: Callable[[str], tuple[str, dict]], mode: str,
               cc: str, folder: Path) -> dict[str, tuple[Path, dict[str, ca.Sparsity]]]:
    """Name -> (library, sparsity patterns) of the items found in the index or, with ``on``,
    generated (``generate(name) -> (C source, patterns)``), compiled when the library is not
    in the cache yet, and recorded in the index (``index/<fingerprint>``: source key and
    patterns)."""
    index = folder / "index"
    found: dict[str, tuple[Path, dict[str, ca.Sparsity]]] = {}
    missing: dict[str, str] = {}
    new_entries: dict[str, str] = {}
    for name, fp in prints.items():
        entry = _index_entry(index / fp)
        if entry is not None and (folder / f"{entry[0]}.so").is_file():
            found[name] = (folder / f"{entry[0]}.so", entry[1])
        elif mode == "on":
            src, sps = generate(name)
            key = _key(src, cc)
            found[name] = (folder / f"{key}.so", sps)
            new_entries[name] = json.dumps(
                {"key": key, "sparsity": {k: sp.serialize() for k, sp in sps.items()}})
            if not found[name][0].is_file():
                missing[key] = src
    if missing:
        _compile_all(missing, cc, folder)
    if new_entries:
        index.mkdir(parents=True, exist_ok=True)
        for name, text in new_entries.items():
            _write_atomic(index / prints[name], text)
    return found


def _compiled_locals(makers: dict[str, Callable[[], _Local]], parts: dict[str, list[str]],
                     mode: str) -> dict[str, tuple[_Local, str]]:
    """Name -> (compiled local Functions, library path) for the items that get them.

    ``makers`` build the SX local Functions by phase name (and :data:`REST`), ``parts`` are
    their descriptions (:func:`_describe`).

    ``auto`` looks the phases up in the index (``index/<fingerprint>``: the source key and
    the sparsity patterns of the derivatives, so that a hit needs no symbolic work) and takes
    only the hits; ``on`` generates the source of every phase the index lacks, compiles the
    libraries not in the cache and records the index entries.
    """
    where = _cache_folder(mode) if makers else None
    if where is None:
        return {}
    cc, folder = where

    def generate(phase: str) -> tuple[str, dict]:
        loc = makers[phase]()
        return _source(loc), {"grad": loc.grad_sp, "jac": loc.jac_sp, "hess": loc.hess_sp}

    prints = {name: _fingerprint(parts[name], cc) for name in makers}
    out = {}
    for phase, (lib, sps) in _libraries(prints, generate, mode, cc, folder).items():
        ext = {kind: ca.external(name, str(lib)) for kind, name in _CG_NAMES.items()}
        out[phase] = (_Local(grad=ext["grad"], jac=ext["jac"], hess=ext["hess"],
                             val=ext["val"], grad_sp=sps["grad"], jac_sp=sps["jac"],
                             hess_sp=sps["hess"]),
                      str(lib))
    return out


#: Name of the one function inside a library of :func:`compiled_functions`.
_CG_SINGLE = "cj_function"


def compiled_functions(makers: dict[str, Callable[[], ca.Function]],
                       parts: dict[str, list[str]], mode: str | None = None
                       ) -> dict[str, ca.Function]:
    """Compiled SX Functions from the same on-disk cache as the derivatives.

    For numerical helpers evaluated many times outside the NLP (the resolution check's
    dynamics).  ``makers[name]()`` builds the SX Function, ``parts[name]`` describes
    everything it depends on (strings: serialized model Functions, the code that builds it):
    the index (``index/<fingerprint>`` of the parts, the compiler, flags and versions) then
    finds a library without building the expression.  The generated source is the Function
    renamed (equal expressions share one library) with common subexpressions merged, keyed by
    :func:`_key`.  ``mode`` as for :func:`structured_derivatives` (default
    :func:`default_codegen`): ``"auto"`` takes only what the cache holds, ``"on"`` compiles
    what it lacks (in parallel), ``"off"`` nothing.

    Returns
    -------
    dict of str -> casadi.Function
        The compiled Functions (``casadi.external``) of the names that have a library; the
        others are absent.

    Raises
    ------
    CatjumpError
        ``mode="on"`` without a C compiler or with a failed compilation; a bad mode or
        ``$CATJUMP_CC_OPT``.
    """
    mode = _checked_mode(mode)
    where = _cache_folder(mode) if makers else None
    if where is None:
        return {}
    cc, folder = where

    def generate(name: str) -> tuple[str, dict]:
        cg = ca.CodeGenerator("catjump_function.c")
        cg.add(_renamed(makers[name](), _CG_SINGLE))
        return cg.dump(), {}

    prints = {name: _fingerprint(["single", *parts[name]], cc) for name in makers}
    return {name: ca.external(_CG_SINGLE, str(lib))
            for name, (lib, _) in _libraries(prints, generate, mode, cc, folder).items()}


def _write_atomic(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", dir=path.parent)
    with os.fdopen(fd, "w") as fh:
        fh.write(text)
    os.replace(tmp, path)


def structured_derivatives(nlp: NLP, parallel: str = "serial",
                           codegen: str | None = None) -> Derivatives:
    """Build the structured ``grad_f``, ``jac_g`` and ``hess_lag`` of ``nlp``.

    Parameters
    ----------
    nlp : NLP
        A problem transcribed by :func:`catjump_opt.ocp.build.build`.
    parallel : {"serial", "thread"}
        Evaluation of the mapped local derivatives.
    codegen : {"off", "auto", "on"}, optional
        Compiled C per-interval derivatives (see the module docstring); default
        :func:`default_codegen` (``$CATJUMP_CODEGEN``, else ``"auto"``: warm cache only).

    Returns
    -------
    Derivatives

    Raises
    ------
    CatjumpError
        If a phase's interval Function could not be built in SX (MX-only user functions):
        use CasADi's own derivatives then.  With ``codegen="on"``, if there is no compiler
        or the compilation failed.
    """
    if parallel not in _MAP_MODES:
        raise CatjumpError(f"parallel: expected one of {_MAP_MODES}, got {parallel!r}")
    mode = _checked_mode(codegen)
    if nlp.rest is None or any(not b.is_sx for b in nlp.blocks):
        raise CatjumpError("structured derivatives need SX per-interval functions")
    n_var, n_con = nlp.n_var, nlp.n_con
    obj_scale = float(nlp.problem.objective_scale)
    x = nlp.x
    p = ca.MX.sym("p", 0, 1)
    lam_f = ca.MX.sym("lam_f")
    lam_g = ca.MX.sym("lam_g", n_con)

    grad_parts, jac_parts, hess_parts, val_parts, val_rows = [], [], [], [], []
    g_tr = ([], [])  # gradient: (target index,)
    j_tr = ([], [])  # jacobian: (row, col)
    h_tr = ([], [])  # hessian: (row, col), row <= col
    local_fns: dict[str, ca.Function] = {}
    makers: dict[str, Callable[[], _Local]] = {
        blk.phase: functools.partial(_local_derivatives, blk, obj_scale) for blk in nlp.blocks}
    parts = {blk.phase: _describe(blk, obj_scale) for blk in nlp.blocks}
    if _rest_expanded(nlp) is not None:  # expanded: can be generated too
        makers[REST] = functools.partial(_rest_derivatives, nlp)
        parts[REST] = ["rest", nlp.rest.function.serialize(), str(nlp.n_var)]
    # the compiled libraries found in the cache come with their sparsity patterns: only the
    # other blocks are differentiated symbolically (~0.35 s for the jump's phases)
    compiled = _compiled_locals(makers, parts, mode)
    locs = {name: compiled[name][0] if name in compiled else make()
            for name, make in makers.items()}
    for blk in nlp.blocks:
        loc = locs[blk.phase]
        N = blk.var_index.shape[1]
        n_y = blk.var_index.shape[0]
        n_r = blk.row_index.shape[0]
        local_fns.update({f"{blk.phase}.grad": loc.grad, f"{blk.phase}.jac": loc.jac,
                          f"{blk.phase}.hess": loc.hess})

        def mapped(f: ca.Function, N: int = N) -> ca.Function:
            if parallel == "thread" and N > 1:
                return f.map(N, "thread", 2)
            return f.map(N, "serial")

        Y = ca.reshape(x[blk.var_index.ravel(order="F").tolist()], n_y, N)
        FR = ca.DM(blk.fractions).T
        LAM = ca.reshape(lam_g[blk.row_index.ravel(order="F").tolist()], n_r, N)
        grad_parts.append(ca.vec(mapped(loc.grad)(Y, FR)))
        jac_parts.append(ca.vec(mapped(loc.jac)(Y, FR)))
        hess_parts.append(ca.vec(mapped(loc.hess)(Y, FR, LAM, lam_f)))
        val_parts.append(ca.vec(mapped(loc.val)(Y, FR)))
        val_rows.append(blk.row_index.T.ravel())
        # global positions, interval after interval (matching vec of the mapped outputs)
        _, gc = _triplets(loc.grad_sp)
        jr, jc = _triplets(loc.jac_sp)
        hr, hc = _triplets(loc.hess_sp)
        g_tr[1].append(blk.var_index[gc, :].T.ravel())
        j_tr[0].append(blk.row_index[jr, :].T.ravel())
        j_tr[1].append(blk.var_index[jc, :].T.ravel())
        a, b = blk.var_index[hr, :].T.ravel(), blk.var_index[hc, :].T.ravel()
        h_tr[0].append(np.minimum(a, b))
        h_tr[1].append(np.maximum(a, b))

    rest = locs[REST] if REST in locs else _rest_derivatives(nlp)
    rows = nlp.rest.row_index
    none = ca.MX(0, 1)
    grad_parts.append(rest.grad(x, none))
    jac_parts.append(rest.jac(x, none))
    hess_parts.append(rest.hess(x, none, lam_g[rows.tolist()] if rows.size else none, lam_f))
    val_parts.append(rest.val(x, none))
    val_rows.append(rows)
    _, gc = _triplets(rest.grad_sp)
    jr, jc = _triplets(rest.jac_sp)
    hr, hc = _triplets(rest.hess_sp)
    g_tr[1].append(gc)
    j_tr[0].append(rows[jr])
    j_tr[1].append(jc)
    h_tr[0].append(np.minimum(hr, hc))
    h_tr[1].append(np.maximum(hr, hc))

    # ---- gradient: dense, summed
    g_tgt = np.concatenate(g_tr[1])
    grad_nz = ca.vertcat(*grad_parts)
    grad = ca.mtimes(_sum_matrix(n_var, g_tgt), grad_nz) if g_tgt.size else ca.MX.zeros(n_var)
    grad = ca.densify(grad)
    # ---- constraint values: every row belongs to exactly one block
    v_rows = np.concatenate(val_rows).astype(np.int64)
    if not np.array_equal(np.sort(v_rows), np.arange(n_con)):
        raise CatjumpError("internal error: the blocks do not cover every constraint row once")
    v_perm = np.empty(n_con, dtype=np.int64)
    v_perm[v_rows] = np.arange(n_con)
    g_val = ca.vertcat(*val_parts)[v_perm.tolist()] if n_con else ca.MX(0, 1)
    # ---- Jacobian: unique positions, one permutation
    jr_all, jc_all = np.concatenate(j_tr[0]), np.concatenate(j_tr[1])
    jsp, mapping = ca.Sparsity.triplet(n_con, n_var, jr_all.tolist(), jc_all.tolist(), True)
    mapping_a = np.asarray(mapping, dtype=np.int64)
    if jsp.nnz() != jr_all.size:
        raise CatjumpError("internal error: two Jacobian entries share a position")
    perm = np.empty(jr_all.size, dtype=np.int64)
    perm[mapping_a] = np.arange(jr_all.size)
    jac_nz = ca.vertcat(*jac_parts)
    jac = ca.sparsity_cast(jac_nz[perm.tolist()], jsp) if jr_all.size else ca.MX(n_con, n_var)
    # ---- Hessian: duplicates summed
    hr_all, hc_all = np.concatenate(h_tr[0]), np.concatenate(h_tr[1])
    hsp, mapping = ca.Sparsity.triplet(n_var, n_var, hr_all.tolist(), hc_all.tolist(), True)
    hess_nz = ca.vertcat(*hess_parts)
    if hr_all.size:
        hess = ca.sparsity_cast(
            ca.mtimes(_sum_matrix(hsp.nnz(), np.asarray(mapping, dtype=np.int64)), hess_nz),
            hsp)
    else:
        hess = ca.MX(n_var, n_var)

    return Derivatives(
        grad_f=ca.Function("nlp_grad_f", [x, p], [nlp.f, grad],
                           ["x", "p"], ["f", "grad_f_x"]),
        g=ca.Function("nlp_g_structured", [x], [g_val], ["x"], ["g"]),
        jac_g=ca.Function("nlp_jac_g", [x, p], [g_val, jac],
                          ["x", "p"], ["g", "jac_g_x"]),
        hess_lag=ca.Function("nlp_hess_l", [x, p, lam_f, lam_g], [hess],
                             ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"]),
        local=local_fns,
        compiled={ph: lib for ph, (_, lib) in compiled.items()},
    )
