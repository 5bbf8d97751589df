"""Initial guesses: per-phase callables or arrays, linear interpolation, warm starts.

A guess is given per phase name as a :class:`PhaseGuess`.  Each of ``x``, ``u``, ``z`` is one of

* ``None``: the default (see below),
* a callable ``f(s) -> (n,)`` of the normalised phase time ``s`` in ``[0, 1]``,
* an array of shape ``(n,)`` (constant),
* a pair ``(s_grid (M,), values (M, n))`` interpolated linearly.

Defaults: states interpolate linearly from the midpoint of ``x0_bounds`` to the midpoint of
``xf_bounds`` where both are finite, stay at the one that is finite, otherwise sit at the
midpoint of ``x_bounds`` (or at the finite bound, or at 0); controls, algebraic variables
and parameters likewise from their bounds; the duration at the midpoint of a finite
``(min, max)`` range, else ``2 min``.  Every guess value is clipped into its bounds.

Warm start: :func:`from_result` turns a previous ``SolveResult`` into a guess.  When the new NLP
has the same mesh signature (same transcription, phases, intervals, scales and rows) the
previous decision vector and multipliers are reused and Ipopt's warm-start options are set;
otherwise the previous solution is re-gridded through its dense interpolation.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from catjump_opt.errors import ConfigError
from catjump_opt.ocp.build import NLP, PhaseLayout, PhaseValues
from catjump_opt.ocp.sensitivity import NLPBounds
from catjump_opt.ocp.spec import PhaseSpec
from catjump_opt.trajectory import Trajectory

ValueGuess = Callable[[float], Any] | np.ndarray | tuple | None


@dataclass(frozen=True)
class PhaseGuess:
    """Guess for one phase (physical units; see module docstring for the accepted forms).

    Attributes
    ----------
    x, u, z : callable, array, (s_grid, values) or None
    p : array of shape (n_p,), mapping of parameter name -> value, or None
    T : float or None
        Duration in s.
    """

    x: ValueGuess = None
    u: ValueGuess = None
    z: ValueGuess = None
    p: Any = None
    T: float | None = None


@dataclass(frozen=True)
class NLPScaling:
    """How an NLP's variables, rows and objective are scaled (for warm starts across scales).

    Attributes
    ----------
    layout : tuple
        ``NLP.layout_signature()``.
    var : ndarray, shape (n_var,)
        ``v_physical = var * v_nlp``.
    row : ndarray, shape (n_con,)
        ``row_physical = row * g_nlp`` (``NLP.row_scale()``).
    objective : float
        The NLP minimises ``objective * J``.
    """

    layout: tuple
    var: np.ndarray
    row: np.ndarray
    objective: float

    @staticmethod
    def of(nlp: NLP) -> NLPScaling:
        return NLPScaling(nlp.layout_signature(), np.asarray(nlp.scale, dtype=float).copy(),
                          nlp.row_scale(), float(nlp.problem.objective_scale))


@dataclass(frozen=True)
class WarmStart:
    """Decision vector and multipliers of a previous solve, reusable on an identical mesh.

    Attributes
    ----------
    signature : tuple
        ``NLP.mesh_signature()`` of the NLP that produced them.
    x : ndarray
        Scaled decision vector.
    lam_x, lam_g : ndarray
        Bound and constraint multipliers.
    bounds : NLPBounds or None
        The bounds of the NLP that produced them (None unless it was solved successfully);
        when the new NLP's differ, ``solve`` moves the point along the solution's tangent
        first (:mod:`catjump_opt.ocp.sensitivity`).
    scaling : NLPScaling or None
        The scaling of the NLP that produced them: on the same layout scaled otherwise (e.g.
        torques scaled by a changed torque limit) :func:`rescaled` maps them over.
    """

    signature: tuple
    x: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray
    bounds: NLPBounds | None = None
    scaling: NLPScaling | None = None


def rescaled(warm: WarmStart, nlp: NLP) -> WarmStart:
    """``warm`` in the scaling of ``nlp`` when it comes from the same layout scaled otherwise.

    The physical point and the physical multipliers are kept: with ``rv`` the old variable
    scales over the new ones, ``rr`` the same for the rows and ``ro`` the new objective scale
    over the old one, ``x -> rv x``, ``lam_x -> ro lam_x / rv``, ``lam_g -> ro lam_g / rr``, and
    the old bounds map like ``x`` and the rows (so that the predictor sees what moved in
    physical units, e.g. a torque limit).  Otherwise (same scaling, another layout, or a warm
    start without its scaling) ``warm`` is returned as it is.
    """
    old = getattr(warm, "scaling", None)  # None too for warm starts pickled before it
    if old is None or warm.signature == nlp.mesh_signature() \
            or old.layout != nlp.layout_signature():
        return warm
    new = NLPScaling.of(nlp)
    rv = old.var / new.var
    rr = old.row / new.row
    ro = new.objective / old.objective
    b = warm.bounds
    bounds = None if b is None else NLPBounds(b.lbx * rv, b.ubx * rv, b.lbg * rr, b.ubg * rr)
    return WarmStart(signature=nlp.mesh_signature(), x=np.asarray(warm.x) * rv,
                     lam_x=ro * np.asarray(warm.lam_x) / rv,
                     lam_g=ro * np.asarray(warm.lam_g) / rr, bounds=bounds, scaling=new)


@dataclass(frozen=True)
class Guess:
    """A whole-problem guess.

    Attributes
    ----------
    phases : mapping of phase name -> PhaseGuess
        Phases not named get defaults.
    links : mapping of link name -> array (n_w,)
    warm : WarmStart or None
        Used instead of ``phases``/``links`` when its signature matches the NLP.
    """

    phases: Mapping[str, PhaseGuess] = field(default_factory=dict)
    links: Mapping[str, Any] = field(default_factory=dict)
    warm: WarmStart | None = None


def linear(x0: Any, xf: Any, u: ValueGuess = None, z: ValueGuess = None, p: Any = None,
           T: float | None = None) -> PhaseGuess:
    """Phase guess whose states go linearly from ``x0`` to ``xf`` (arrays of shape (n_x,))."""
    a = np.asarray(x0, dtype=float).ravel()
    b = np.asarray(xf, dtype=float).ravel()
    if a.shape != b.shape:
        raise ConfigError("guess.xf", f"shape {b.shape} differs from x0 shape {a.shape}")
    return PhaseGuess(x=lambda s: a + (b - a) * s, u=u, z=z, p=p, T=T)


def _default_value(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    v = np.zeros(lo.shape)
    both = np.isfinite(lo) & np.isfinite(hi)
    v[both] = 0.5 * (lo[both] + hi[both])
    only_lo = np.isfinite(lo) & ~np.isfinite(hi)
    only_hi = ~np.isfinite(lo) & np.isfinite(hi)
    v[only_lo] = lo[only_lo]
    v[only_hi] = hi[only_hi]
    return v


def _evaluate(g: ValueGuess, s: np.ndarray, n: int, default: Callable[[np.ndarray], np.ndarray],
              path: str) -> np.ndarray:
    """Values of a guess at normalised times ``s`` (M,), shape (n, M)."""
    if g is None:
        out = default(s)
    elif callable(g):
        try:
            out = np.column_stack([np.asarray(g(float(si)), dtype=float).ravel() for si in s]) \
                if s.size else np.zeros((n, 0))
        except Exception as exc:  # noqa: BLE001 - user callable
            raise ConfigError(path, f"calling the guess failed: {exc}") from exc
    elif isinstance(g, tuple) and len(g) == 2:
        grid = np.asarray(g[0], dtype=float).ravel()
        vals = np.asarray(g[1], dtype=float).reshape(grid.size, -1)
        if vals.shape[1] != n:
            raise ConfigError(path, f"expected {n} columns, got {vals.shape[1]}")
        out = np.vstack([np.interp(s, grid, vals[:, j]) for j in range(n)]) if n else \
            np.zeros((0, s.size))
    else:
        a = np.asarray(g, dtype=float).ravel()
        if a.size != n:
            raise ConfigError(path, f"expected {n} values, got {a.size}")
        out = np.repeat(a[:, None], s.size, axis=1)
    out = np.asarray(out, dtype=float)
    if out.shape != (n, s.size):
        raise ConfigError(path, f"expected {n} values per point, got shape {out.shape}")
    return out


def phase_values(ph: PhaseSpec, lay: PhaseLayout, g: PhaseGuess | None) -> PhaseValues:
    """Physical values of one phase's decision variables from a guess (clipped to bounds)."""
    g = g or PhaseGuess()
    lo_x, hi_x = ph.bounds("x")
    mid_x = _default_value(lo_x, hi_x)
    a0 = _default_value(*ph.bounds("x0"))
    af = _default_value(*ph.bounds("xf"))
    fin0 = np.all(np.isfinite(ph.bounds("x0")), axis=0)
    finf = np.all(np.isfinite(ph.bounds("xf")), axis=0)
    # linear between finite end values; constant at the one finite end; else from x_bounds
    start = np.where(fin0, a0, np.where(finf, af, mid_x))
    end = np.where(finf, af, start)

    def x_default(s: np.ndarray) -> np.ndarray:
        return start[:, None] + (end - start)[:, None] * s[None, :]

    def const(lo: np.ndarray, hi: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
        v = _default_value(lo, hi)
        return lambda s: np.repeat(v[:, None], s.size, axis=1)

    X = _evaluate(g.x, lay.s_x, ph.n_x, x_default, f"guess.{ph.name}.x")
    U = _evaluate(g.u, lay.s_uz, ph.n_u, const(*ph.bounds("u")), f"guess.{ph.name}.u")
    Z = _evaluate(g.z, lay.s_uz, ph.n_z, const(*ph.bounds("z")), f"guess.{ph.name}.z")
    X = np.clip(X, lo_x[:, None], hi_x[:, None])
    for kind, col in (("x0", 0), ("xf", -1)):
        lo, hi = ph.bounds(kind)
        X[:, col] = np.clip(X[:, col], lo, hi)
    U = np.clip(U, *[b[:, None] for b in ph.bounds("u")])
    Z = np.clip(Z, *[b[:, None] for b in ph.bounds("z")])
    lo_p, hi_p = ph.bounds("p")
    p = _default_value(lo_p, hi_p)
    if isinstance(g.p, Mapping):
        for k, v in g.p.items():
            if k in ph.p_names:
                p[ph.p_names.index(k)] = float(v)
    elif g.p is not None:
        p = np.asarray(g.p, dtype=float).ravel()
    if p.size != ph.n_p:
        raise ConfigError(f"guess.{ph.name}.p", f"expected {ph.n_p} values, got {p.size}")
    p = np.clip(p, lo_p, hi_p)
    dmin, dmax = float(ph.duration[0]), float(ph.duration[1])
    if g.T is not None:
        T = float(g.T)
    elif np.isfinite(dmax):
        T = 0.5 * (dmin + dmax)
    else:
        T = 2.0 * dmin
    T = float(np.clip(T, dmin, dmax))
    return PhaseValues(X=X, U=U, Z=Z, p=p, T=T)


def initial_point(nlp: NLP, guess: Guess | None
                  ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Scaled initial decision vector and, for a matching warm start, the multipliers.

    Returns
    -------
    x0 : ndarray, shape (n_var,)
    lam_x0, lam_g0 : ndarray or None
        Multipliers to pass to Ipopt (None unless the warm start's mesh matches).
    """
    guess = guess or Guess()
    if isinstance(guess, Mapping) and all(isinstance(v, PhaseGuess) for v in guess.values()):
        guess = Guess(phases=dict(guess))
    if not isinstance(guess, Guess):
        raise ConfigError("guess", f"expected a Guess, got {type(guess).__name__}")
    if guess.warm is not None and guess.warm.signature == nlp.mesh_signature():
        w = guess.warm
        return np.asarray(w.x, dtype=float).copy(), np.asarray(w.lam_x).copy(), \
            np.asarray(w.lam_g).copy()
    names = set(nlp.layouts)
    for k in guess.phases:
        if k not in names:
            raise ConfigError(f"guess.{k}", f"no phase named {k!r}")
    vals = {ph.name: phase_values(ph, nlp.layouts[ph.name], guess.phases.get(ph.name))
            for ph in nlp.problem.phases}
    links = {}
    for lk in nlp.problem.links:
        lo, hi = lk.w_bound_arrays()
        w = guess.links.get(lk.name)
        w = _default_value(lo, hi) if w is None else np.asarray(w, dtype=float).ravel()
        if w.size != lk.n_w:
            raise ConfigError(f"guess.links.{lk.name}", f"expected {lk.n_w} values, got {w.size}")
        links[lk.name] = np.clip(w, lo, hi)
    for k in guess.links:
        if k not in nlp.link_slices:
            raise ConfigError(f"guess.links.{k}", f"no link named {k!r}")
    return nlp.pack(vals, links), None, None


def from_trajectory(traj: Trajectory, links: Mapping[str, Any] | None = None) -> Guess:
    """Guess from any :class:`~catjump_opt.trajectory.Trajectory` (e.g. a simulation).

    Each segment seeds the phase of the same name: its rows are interpolated linearly in
    normalised phase time, its duration and ``params`` (by parameter name, where the phase
    has them) are used.  Phases without a segment keep their defaults.
    """
    phases = {}
    for seg in traj.segments:
        T = seg.tf - seg.t0
        s = (seg.t - seg.t0) / T if T > 0 else np.zeros_like(seg.t)
        s, idx = np.unique(s, return_index=True)
        phases[seg.name] = PhaseGuess(
            x=(s, seg.x[idx]), u=(s, seg.u[idx]) if seg.u.shape[1] else None,
            z=(s, seg.z[idx]) if seg.z.shape[1] else None,
            p=dict(seg.params) if seg.params else None, T=T if T > 0 else None)
    return Guess(phases=phases, links=dict(links or {}))


def from_result(result: Any, n_per_interval: int = 8) -> Guess:
    """Warm-start guess from a previous ``SolveResult``.

    On an identical mesh the decision vector and multipliers are reused as they are; otherwise
    each phase of the same name is re-gridded from the previous solution's dense output
    (``n_per_interval`` interpolated points per interval, then linear interpolation in
    normalised phase time), with its duration, parameters and link variables.
    """
    dense = result.dense(n_per_interval)
    phases = {}
    for seg in dense.segments:
        T = seg.tf - seg.t0
        s = (seg.t - seg.t0) / T if T > 0 else np.zeros_like(seg.t)
        s, idx = np.unique(s, return_index=True)
        phases[seg.name] = PhaseGuess(
            x=(s, seg.x[idx]), u=(s, seg.u[idx]), z=(s, seg.z[idx]),
            p=np.array([result.params[seg.name][k] for k in result.p_names[seg.name]]),
            T=T)
    # the bounds (for the predictor of a later solve) only of an optimum: the tangent of a
    # failed solve's last iterate means nothing
    warm = WarmStart(signature=result.signature, x=result.x_nlp, lam_x=result.lam_x,
                     lam_g=result.lam_g,
                     bounds=getattr(result, "bounds", None) if result.success else None,
                     scaling=getattr(result, "scaling", None))
    return Guess(phases=phases, links=dict(result.w), warm=warm)
