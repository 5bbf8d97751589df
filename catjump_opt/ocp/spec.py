"""Plain, validated description of a multi-phase optimal control problem.

Nothing here builds an NLP: these frozen dataclasses only describe phases (states, controls,
algebraic variables, parameters, dynamics, bounds, constraints, costs) and the links between
consecutive phases.  :mod:`catjump_opt.ocp.build` turns them into an NLP.

Functions (``dynamics``, constraint and cost functions) are either ``casadi.Function`` objects
or plain Python callables that accept CasADi symbols (``SX`` column vectors) and return CasADi
expressions.  Every vector argument is a column; a phase with no ``z`` or ``p`` still receives
a ``(0, 1)`` argument.

Phases and links are referred to by name everywhere in the public API.  Validation errors are
:class:`~catjump_opt.errors.ConfigError` with a key path such as ``phases[2].duration.max`` or
``links[0].after``.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from catjump_opt.errors import ConfigError

FunctionLike = ca.Function | Callable[..., Any]
Bounds = tuple[Sequence[float], Sequence[float]]

_WHERE = ("all", "final", "interior")


@dataclass(frozen=True)
class PathConstraint:
    """``lb <= fn(x, u, z, p) <= ub`` along a phase.

    Parameters
    ----------
    name : str
        Name used in the constraint table and in violation reports.
    fn : casadi.Function or callable
        ``fn(x (n_x,1), u (n_u,1), z (n_z,1), p (n_p,1)) -> g (n_g,1)``.
    lb, ub : sequence of float or float
        Bounds of shape ``(n_g,)`` (a scalar is broadcast); ``±inf`` allowed.
        ``lb == ub`` makes an equality (e.g. the algebraic equations of a DAE).
    where : {"all", "final", "interior"}
        ``"all"``: enforced at every point of the phase that carries ``u`` and ``z``
        (see the transcription); ``"final"``: only at the phase's final point;
        ``"interior"``: at every such point except the phase's final point (e.g. a margin
        that must give way to an end condition there).
    """

    name: str
    fn: FunctionLike
    lb: Any
    ub: Any
    where: str = "all"


@dataclass(frozen=True)
class BoundaryConstraint:
    """``lb <= fn(x0, xf, p, T) <= ub`` on a phase's end points.

    Parameters
    ----------
    name : str
        Name used in the constraint table.
    fn : casadi.Function or callable
        ``fn(x0 (n_x,1), xf (n_x,1), p (n_p,1), T (1,1)) -> g (n_g,1)``; ``T`` is the phase
        duration in s.
    lb, ub : sequence of float or float
        Bounds of shape ``(n_g,)``.
    """

    name: str
    fn: FunctionLike
    lb: Any
    ub: Any


@dataclass(frozen=True, kw_only=True)
class PhaseSpec:
    """One phase: a semi-explicit DAE on a time interval of (possibly free) duration.

    All fields are keyword-only.

    Parameters
    ----------
    name : str
        Unique phase name.
    x_names, u_names, z_names, p_names : tuple of str
        Names of the differential states, controls, algebraic variables (e.g. accelerations
        and constraint forces) and constant phase parameters.
    dynamics : casadi.Function or callable
        ``dynamics(x, u, z, p) -> xdot (n_x,1)``; explicit in the states, possibly depending
        on the algebraic variables ``z`` that equality path constraints tie down.
    n_intervals : int
        Number of mesh intervals (uniform mesh) of the transcription.
    duration : (float, float)
        ``(min, max)`` of the duration in s; fixed when ``min == max``.
    x_bounds, u_bounds, z_bounds, p_bounds : (array, array) or None
        ``(lb, ub)`` of shape ``(n,)`` each, ``±inf`` allowed; ``None`` is unbounded.
        ``x_bounds`` applies at every state point.
    path : tuple of PathConstraint
    boundary : tuple of BoundaryConstraint
    running_cost : casadi.Function or callable or None
        ``L(x, u, z, p)`` scalar, integrated over the phase with the transcription's
        quadrature.
    terminal_cost : casadi.Function or callable or None
        ``Phi(x0, xf, p, T)`` scalar.
    x_scale, u_scale, z_scale : array or None
        Positive scales of shape ``(n,)``: the NLP sees ``v / scale``.  State scales also
        scale the dynamics defects.
    x0_bounds, xf_bounds : (array, array) or None
        Extra simple bounds on the initial and final state (a fixed initial state becomes
        fixed NLP variables rather than equality constraints).
    mesh : sequence of float or None
        Relative lengths of the ``n_intervals`` intervals (positive, normalised to sum 1);
        ``None`` is the uniform mesh.
    """

    name: str
    x_names: tuple[str, ...]
    u_names: tuple[str, ...]
    dynamics: FunctionLike
    n_intervals: int
    duration: tuple[float, float]
    z_names: tuple[str, ...] = ()
    p_names: tuple[str, ...] = ()
    x_bounds: Bounds | None = None
    u_bounds: Bounds | None = None
    z_bounds: Bounds | None = None
    p_bounds: Bounds | None = None
    path: tuple[PathConstraint, ...] = ()
    boundary: tuple[BoundaryConstraint, ...] = ()
    running_cost: FunctionLike | None = None
    terminal_cost: FunctionLike | None = None
    x_scale: Sequence[float] | None = None
    u_scale: Sequence[float] | None = None
    z_scale: Sequence[float] | None = None
    x0_bounds: Bounds | None = None
    xf_bounds: Bounds | None = None
    mesh: Sequence[float] | None = None

    @property
    def n_x(self) -> int:
        """Number of states."""
        return len(self.x_names)

    @property
    def n_u(self) -> int:
        """Number of controls."""
        return len(self.u_names)

    @property
    def n_z(self) -> int:
        """Number of algebraic variables."""
        return len(self.z_names)

    @property
    def n_p(self) -> int:
        """Number of phase parameters."""
        return len(self.p_names)

    def bounds(self, kind: str) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of one variable kind as float arrays.

        Parameters
        ----------
        kind : {"x", "u", "z", "p", "x0", "xf"}

        Returns
        -------
        lb, ub : ndarray, shape (n,)
        """
        n = {"x": self.n_x, "u": self.n_u, "z": self.n_z, "p": self.n_p,
             "x0": self.n_x, "xf": self.n_x}[kind]
        b = getattr(self, f"{kind}_bounds")
        if b is None:
            return np.full(n, -np.inf), np.full(n, np.inf)
        return _vec(b[0], n), _vec(b[1], n)

    def mesh_fractions(self) -> np.ndarray:
        """Interval lengths as fractions of the duration, shape (n_intervals,), sum 1."""
        if self.mesh is None:
            return np.full(self.n_intervals, 1.0 / self.n_intervals)
        m = np.asarray(self.mesh, dtype=float).ravel()
        return m / m.sum()

    def scale(self, kind: str) -> np.ndarray:
        """Scale of one variable kind (``"x"``, ``"u"``, ``"z"``), ones by default."""
        n = {"x": self.n_x, "u": self.n_u, "z": self.n_z}[kind]
        s = getattr(self, f"{kind}_scale")
        return np.ones(n) if s is None else _vec(s, n)

    def signature(self, kind: str) -> tuple[int, ...]:
        """Input sizes of the functions of this phase: ``"path"`` or ``"boundary"``."""
        if kind == "path":
            return (self.n_x, self.n_u, self.n_z, self.n_p)
        return (self.n_x, self.n_x, self.n_p, 1)


@dataclass(frozen=True)
class LinkSpec:
    """Transition between two consecutive phases ``before`` -> ``after``.

    Parameters
    ----------
    name : str
        Unique link name.
    before, after : str
        Names of the phases; ``after`` must immediately follow ``before``.
    fn : casadi.Function or callable
        ``fn(xf_before, p_before, x0_after, p_after, w) -> g (n_g,1)``.
    lb, ub : sequence of float or float
        Bounds of shape ``(n_g,)``.
    w_names : tuple of str
        Names of extra decision variables of the link (e.g. impact impulses).
    w_bounds : (array, array) or None
        Bounds of ``w``, e.g. a normal impulse ``>= 0``.
    cost : casadi.Function or callable or None
        Optional scalar ``cost(xf_before, p_before, x0_after, p_after, w)`` added to the
        objective (e.g. a penalty on impact impulses).
    """

    name: str
    before: str
    after: str
    fn: FunctionLike
    lb: Any
    ub: Any
    w_names: tuple[str, ...] = ()
    w_bounds: Bounds | None = None
    cost: FunctionLike | None = None

    @property
    def n_w(self) -> int:
        """Number of link variables."""
        return len(self.w_names)

    def w_bound_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of ``w`` as arrays of shape (n_w,)."""
        if self.w_bounds is None:
            return np.full(self.n_w, -np.inf), np.full(self.n_w, np.inf)
        return _vec(self.w_bounds[0], self.n_w), _vec(self.w_bounds[1], self.n_w)


def continuity(before: str, after: str, n_x: int, name: str | None = None) -> LinkSpec:
    """Plain state continuity ``x0_after = xf_before`` between two phases.

    Parameters
    ----------
    before, after : str
        Phase names.
    n_x : int
        Number of states (the same in both phases).
    name : str, optional
        Link name, ``"<before>-><after>"`` by default.
    """
    return LinkSpec(
        name=name or f"{before}->{after}",
        before=before,
        after=after,
        fn=lambda xf, pb, x0, pa, w: x0 - xf,
        lb=np.zeros(n_x),
        ub=np.zeros(n_x),
    )


@dataclass(frozen=True)
class ProblemSpec:
    """A multi-phase problem: phases in time order and the links between them.

    Parameters
    ----------
    phases : tuple of PhaseSpec
        In time order; phase k starts when phase k-1 ends, the first starts at t = 0.
    links : tuple of LinkSpec
    objective_scale : float
        The NLP minimises ``objective_scale * J``; reported objectives are unscaled ``J``.
    total_duration : (float, float) or None
        Optional bounds on the sum of all phase durations in s (the final time).

    Raises
    ------
    ConfigError
        On construction, for any inconsistency, with the key path of the offending value.
    """

    phases: tuple[PhaseSpec, ...]
    links: tuple[LinkSpec, ...] = ()
    objective_scale: float = 1.0
    total_duration: tuple[float, float] | None = None
    _fns: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "phases", tuple(self.phases))
        object.__setattr__(self, "links", tuple(self.links))
        _validate_problem(self)

    def phase(self, name: str) -> PhaseSpec:
        """The phase called ``name``."""
        for ph in self.phases:
            if ph.name == name:
                return ph
        raise ConfigError("phases", f"no phase named {name!r}")

    def phase_names(self) -> tuple[str, ...]:
        """Names of the phases in time order."""
        return tuple(ph.name for ph in self.phases)

    def function(self, key: str) -> ca.Function | None:
        """The validated ``casadi.Function`` stored under ``key`` (e.g. ``phases[0].dynamics``).

        Python callables given in the spec are wrapped into SX Functions once, at validation.
        """
        return self._fns.get(key)


# ---------------------------------------------------------------------------------------------
# validation helpers


def _vec(v: Any, n: int) -> np.ndarray:
    a = np.atleast_1d(np.asarray(v, dtype=float)).ravel()
    if a.size == 1 and n != 1:
        a = np.full(n, float(a[0]))
    return a


def _check_vec(v: Any, n: int, path: str, positive: bool = False) -> np.ndarray:
    try:
        a = np.atleast_1d(np.asarray(v, dtype=float)).ravel()
    except (TypeError, ValueError) as exc:
        raise ConfigError(path, f"expected numbers, got {v!r}") from exc
    if a.size == 1 and n != 1:
        a = np.full(n, float(a[0]))
    if a.size != n:
        raise ConfigError(path, f"expected {n} values, got {a.size}")
    if np.any(np.isnan(a)):
        raise ConfigError(path, "NaN is not allowed")
    if positive and not np.all((a > 0) & np.isfinite(a)):
        raise ConfigError(path, f"scales must be positive and finite, got {a.tolist()}")
    return a


def _check_bounds(b: Any, n: int, path: str) -> None:
    if b is None:
        return
    if not isinstance(b, (tuple, list)) or len(b) != 2:
        raise ConfigError(path, "expected a pair (lb, ub)")
    lb = _check_vec(b[0], n, f"{path}.lb")
    ub = _check_vec(b[1], n, f"{path}.ub")
    bad = np.nonzero(lb > ub)[0]
    if bad.size:
        raise ConfigError(f"{path}.lb[{bad[0]}]", f"lb {lb[bad[0]]} > ub {ub[bad[0]]}")


def _check_names(names: Any, path: str) -> None:
    if isinstance(names, str) or not all(isinstance(s, str) for s in names):
        raise ConfigError(path, "expected a tuple of strings")
    seen = set()
    for i, s in enumerate(names):
        if s in seen:
            raise ConfigError(f"{path}[{i}]", f"duplicate name {s!r}")
        seen.add(s)


def function_name(name: str) -> str:
    """A valid CasADi Function name derived from any user-given name."""
    ident = re.sub(r"_+", "_", re.sub(r"[^A-Za-z0-9]", "_", str(name))).strip("_")
    if not re.match(r"[A-Za-z]", ident) or ident in ("null", "jac", "hess"):
        ident = f"f_{ident}".rstrip("_")
    return ident


def as_function(fn: Any, name: str, sizes: Sequence[int], n_out: int | None,
                path: str) -> ca.Function:
    """Wrap ``fn`` into a ``casadi.Function`` with column inputs of the given sizes.

    Parameters
    ----------
    fn : casadi.Function or callable
    name : str
        Name of the resulting Function.
    sizes : sequence of int
        Lengths of the column inputs.
    n_out : int or None
        Required number of output elements (``None``: any).
    path : str
        Key path for error messages.

    Returns
    -------
    casadi.Function
        One column output of ``n_out`` (or the produced number of) elements.

    Raises
    ------
    ConfigError
        If ``fn`` has the wrong arity, input shapes or output size, or raises.
    """
    name = function_name(name)
    args = [ca.SX.sym(f"a{i}", n) for i, n in enumerate(sizes)]
    if isinstance(fn, ca.Function):
        if fn.n_in() != len(sizes):
            raise ConfigError(path, f"expected {len(sizes)} inputs, Function has {fn.n_in()}")
        for i, n in enumerate(sizes):
            sp = fn.sparsity_in(i)
            if sp.numel() != n or (n > 0 and not sp.is_column() and not sp.is_row()):
                raise ConfigError(path, f"input {i} must have {n} elements, has shape "
                                        f"{sp.size1()}x{sp.size2()}")
        if fn.n_out() < 1:
            raise ConfigError(path, "Function has no output")
        try:
            out = fn.call([ca.reshape(a, fn.size1_in(i), fn.size2_in(i))
                           for i, a in enumerate(args)])[0]
        except RuntimeError:
            margs = [ca.MX.sym(f"a{i}", fn.size1_in(i), fn.size2_in(i)) for i in range(len(sizes))]
            out = ca.vec(fn.call(margs)[0])
            if n_out is not None and out.numel() != n_out:
                raise ConfigError(path, f"output must have {n_out} elements, has "
                                        f"{out.numel()}") from None
            return ca.Function(name, [ca.vec(a) for a in margs], [out])
    elif callable(fn):
        try:
            out = fn(*args)
        except Exception as exc:  # noqa: BLE001 - any user error becomes a ConfigError
            raise ConfigError(path, f"calling the function failed: {exc}") from exc
    else:
        raise ConfigError(path, f"expected a casadi.Function or a callable, got {type(fn)}")
    try:
        out = ca.vec(ca.SX(out))
    except Exception as exc:  # noqa: BLE001
        raise ConfigError(path, f"output is not a CasADi expression: {exc}") from exc
    if n_out is not None and out.numel() != n_out:
        raise ConfigError(path, f"output must have {n_out} elements, has {out.numel()}")
    return ca.Function(name, args, [out])


def _check_constraint(c: Any, cls: type, sizes: Sequence[int], path: str,
                      fns: dict, where_ok: bool) -> None:
    if not isinstance(c, cls):
        raise ConfigError(path, f"expected a {cls.__name__}, got {type(c).__name__}")
    if not isinstance(c.name, str) or not c.name:
        raise ConfigError(f"{path}.name", "expected a non-empty string")
    f = as_function(c.fn, c.name, sizes, None, f"{path}.fn")
    n = f.numel_out(0)
    lb = _check_vec(c.lb, n, f"{path}.lb")
    ub = _check_vec(c.ub, n, f"{path}.ub")
    bad = np.nonzero(lb > ub)[0]
    if bad.size:
        raise ConfigError(f"{path}.lb[{bad[0]}]", f"lb {lb[bad[0]]} > ub {ub[bad[0]]}")
    if where_ok and c.where not in _WHERE:
        raise ConfigError(f"{path}.where", f"expected one of {_WHERE}, got {c.where!r}")
    fns[f"{path}.fn"] = f


def _validate_phase(ph: Any, path: str, fns: dict) -> None:
    if not isinstance(ph, PhaseSpec):
        raise ConfigError(path, f"expected a PhaseSpec, got {type(ph).__name__}")
    if not isinstance(ph.name, str) or not ph.name:
        raise ConfigError(f"{path}.name", "expected a non-empty string")
    for k in ("x_names", "u_names", "z_names", "p_names"):
        _check_names(getattr(ph, k), f"{path}.{k}")
    if ph.n_x == 0:
        raise ConfigError(f"{path}.x_names", "a phase needs at least one state")
    if not isinstance(ph.n_intervals, int) or isinstance(ph.n_intervals, bool) \
            or ph.n_intervals < 1:
        raise ConfigError(f"{path}.n_intervals", f"expected an integer >= 1, got "
                                                 f"{ph.n_intervals!r}")
    if ph.mesh is not None:
        _check_vec(ph.mesh, ph.n_intervals, f"{path}.mesh", positive=True)
        if np.size(ph.mesh) != ph.n_intervals:
            raise ConfigError(f"{path}.mesh", f"expected {ph.n_intervals} interval lengths")
    d = ph.duration
    if not isinstance(d, (tuple, list)) or len(d) != 2:
        raise ConfigError(f"{path}.duration", "expected a pair (min, max)")
    for i, k in enumerate(("min", "max")):
        try:
            v = float(d[i])
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"{path}.duration.{k}", f"expected a number, got {d[i]!r}") \
                from exc
        if math.isnan(v) or v <= 0 or (k == "min" and not math.isfinite(v)):
            raise ConfigError(f"{path}.duration.{k}", f"must be positive, got {d[i]!r}")
    if float(d[0]) > float(d[1]):
        raise ConfigError(f"{path}.duration.max", f"max {d[1]} < min {d[0]}")
    for k, n in (("x", ph.n_x), ("u", ph.n_u), ("z", ph.n_z), ("p", ph.n_p),
                 ("x0", ph.n_x), ("xf", ph.n_x)):
        _check_bounds(getattr(ph, f"{k}_bounds"), n, f"{path}.{k}_bounds")
    for k, n in (("x", ph.n_x), ("u", ph.n_u), ("z", ph.n_z)):
        s = getattr(ph, f"{k}_scale")
        if s is not None:
            _check_vec(s, n, f"{path}.{k}_scale", positive=True)
    psz = ph.signature("path")
    bsz = ph.signature("boundary")
    fns[f"{path}.dynamics"] = as_function(ph.dynamics, f"{ph.name}_dynamics", psz, ph.n_x,
                                          f"{path}.dynamics")
    if ph.running_cost is not None:
        fns[f"{path}.running_cost"] = as_function(ph.running_cost, f"{ph.name}_L", psz, 1,
                                                  f"{path}.running_cost")
    if ph.terminal_cost is not None:
        fns[f"{path}.terminal_cost"] = as_function(ph.terminal_cost, f"{ph.name}_Phi", bsz, 1,
                                                   f"{path}.terminal_cost")
    names: set[str] = set()
    for i, c in enumerate(ph.path):
        _check_constraint(c, PathConstraint, psz, f"{path}.path[{i}]", fns, True)
        if c.name in names:
            raise ConfigError(f"{path}.path[{i}].name", f"duplicate constraint name {c.name!r}")
        names.add(c.name)
    for i, c in enumerate(ph.boundary):
        _check_constraint(c, BoundaryConstraint, bsz, f"{path}.boundary[{i}]", fns, False)
        if c.name in names:
            raise ConfigError(f"{path}.boundary[{i}].name",
                              f"duplicate constraint name {c.name!r}")
        names.add(c.name)


def _validate_problem(pb: ProblemSpec) -> None:
    fns = pb._fns
    if len(pb.phases) == 0:
        raise ConfigError("phases", "at least one phase is needed")
    index: dict[str, int] = {}
    for i, ph in enumerate(pb.phases):
        _validate_phase(ph, f"phases[{i}]", fns)
        if ph.name in index:
            raise ConfigError(f"phases[{i}].name", f"duplicate phase name {ph.name!r}")
        index[ph.name] = i
    lnames: set[str] = set()
    for j, lk in enumerate(pb.links):
        path = f"links[{j}]"
        if not isinstance(lk, LinkSpec):
            raise ConfigError(path, f"expected a LinkSpec, got {type(lk).__name__}")
        if lk.name in lnames or lk.name in index:
            raise ConfigError(f"{path}.name", f"duplicate name {lk.name!r}")
        lnames.add(lk.name)
        if lk.before not in index:
            raise ConfigError(f"{path}.before", f"no phase named {lk.before!r}")
        if lk.after not in index:
            raise ConfigError(f"{path}.after", f"no phase named {lk.after!r}")
        if index[lk.after] != index[lk.before] + 1:
            raise ConfigError(f"{path}.after", f"phase {lk.after!r} does not immediately "
                                               f"follow phase {lk.before!r}")
        _check_names(lk.w_names, f"{path}.w_names")
        _check_bounds(lk.w_bounds, lk.n_w, f"{path}.w_bounds")
        b = pb.phases[index[lk.before]]
        a = pb.phases[index[lk.after]]
        lsz = (b.n_x, b.n_p, a.n_x, a.n_p, lk.n_w)
        f = as_function(lk.fn, f"link_{j}", lsz, None, f"{path}.fn")
        if lk.cost is not None:
            fns[f"{path}.cost"] = as_function(lk.cost, f"link_{j}_cost", lsz, 1, f"{path}.cost")
        n = f.numel_out(0)
        lb = _check_vec(lk.lb, n, f"{path}.lb")
        ub = _check_vec(lk.ub, n, f"{path}.ub")
        bad = np.nonzero(lb > ub)[0]
        if bad.size:
            raise ConfigError(f"{path}.lb[{bad[0]}]", f"lb {lb[bad[0]]} > ub {ub[bad[0]]}")
        fns[f"{path}.fn"] = f
    try:
        s = float(pb.objective_scale)
    except (TypeError, ValueError) as exc:
        raise ConfigError("objective_scale", "expected a number") from exc
    if not (s > 0 and math.isfinite(s)):
        raise ConfigError("objective_scale", f"must be positive, got {pb.objective_scale!r}")
    if pb.total_duration is not None:
        td = pb.total_duration
        if not isinstance(td, (tuple, list)) or len(td) != 2:
            raise ConfigError("total_duration", "expected a pair (min, max)")
        if float(td[0]) > float(td[1]):
            raise ConfigError("total_duration.max", f"max {td[1]} < min {td[0]}")
