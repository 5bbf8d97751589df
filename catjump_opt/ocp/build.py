"""Transcribe a :class:`~catjump_opt.ocp.spec.ProblemSpec` into an Ipopt-ready NLP.

Per phase ONE small per-interval CasADi Function (dynamics defects, path constraints and the
interval's cost contribution, built in SX when the user functions allow it) is ``map``-ped over
the phase's intervals; the NLP itself is a thin MX graph of those mapped calls, so setting up
even large problems takes seconds.

Decision vector (scaled: the NLP sees ``v / scale``), phase by phase in time order::

    [ X (n_x * n_xpts) | U (n_u * n_uzpts) | Z (n_z * n_uzpts) | p (n_p) | T (1) ]

with ``X`` stored point after point (all states of point 0, then point 1, ...), followed by
the link variables ``w`` of every link.  Constraint rows, phase by phase: defects (interval
after interval), path constraints (``u``/``z`` point after point), the extra final point's
path constraints (Hermite–Simpson), ``where="final"`` constraints, boundary constraints; then
link rows and the optional total-duration row.  Every row and every variable is named in
:attr:`NLP.rows` / :attr:`NLP.variables`.
"""

from __future__ import annotations

import hashlib
import os
import time
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from catjump_opt.errors import ConfigError
from catjump_opt.ocp.spec import PhaseSpec, ProblemSpec, function_name
from catjump_opt.ocp.transcription import Transcription

_PARALLEL = ("serial", "thread")


@dataclass(frozen=True)
class RowInfo:
    """Name of one constraint row.

    Attributes
    ----------
    owner : str
        Phase name, link name, or ``"problem"`` for the total-duration row.
    node : int or None
        Interval index for defects, ``u``/``z`` point index for path and final
        constraints, ``None`` for boundary, link and problem rows.
    name : str
        ``"defect.<kind>"`` (kind: ``simpson``, ``hermite``, ``collocation[j]``), a path or
        boundary constraint name, a link name or ``"total_duration"``.
    component : int
        Component of the constraint's output (for defects: the state index).
    label : str
        Human-readable component (state name for defects, else ``str(component)``).
    """

    owner: str
    node: int | None
    name: str
    component: int
    label: str


@dataclass(frozen=True)
class VarInfo:
    """Name of one decision variable: ``(owner, node, kind, name)``.

    ``kind`` is ``"x"``, ``"u"``, ``"z"`` (``node`` = point index), ``"p"``, ``"T"`` or
    ``"w"`` (``node`` = None); ``owner`` a phase or link name.
    """

    owner: str
    node: int | None
    kind: str
    name: str


@dataclass(frozen=True)
class PhaseLayout:
    """Where one phase lives in the decision vector, and its mesh.

    Attributes
    ----------
    name : str
    offset : int
        First index of the phase's block in the decision vector.
    n_x, n_u, n_z, n_p, n_intervals : int
    n_xpts, n_uzpts : int
        Number of state points and of ``u``/``z`` points in the phase.
    s_x, s_uz : ndarray, shape (n_xpts,), (n_uzpts,)
        Normalised times (0 = phase start, 1 = phase end) of those points.
    x_cols, uz_cols : ndarray of int, shape (n_intervals, n)
        Columns of the phase's ``X`` / ``U, Z`` matrices seen by each interval.
    fractions : ndarray, shape (n_intervals,)
        Interval lengths as fractions of the phase duration (sum 1).
    starts : ndarray, shape (n_intervals,)
        Normalised start time of each interval.
    """

    name: str
    offset: int
    n_x: int
    n_u: int
    n_z: int
    n_p: int
    n_intervals: int
    n_xpts: int
    n_uzpts: int
    s_x: np.ndarray
    s_uz: np.ndarray
    x_cols: np.ndarray
    uz_cols: np.ndarray
    fractions: np.ndarray
    starts: np.ndarray

    @property
    def size(self) -> int:
        """Number of decision variables of the phase."""
        return self.n_x * self.n_xpts + (self.n_u + self.n_z) * self.n_uzpts + self.n_p + 1

    def blocks(self) -> dict[str, slice]:
        """Slices of ``X``, ``U``, ``Z``, ``p``, ``T`` in the decision vector."""
        o = self.offset
        out = {}
        for k, n in (("x", self.n_x * self.n_xpts), ("u", self.n_u * self.n_uzpts),
                     ("z", self.n_z * self.n_uzpts), ("p", self.n_p), ("T", 1)):
            out[k] = slice(o, o + n)
            o += n
        return out


@dataclass(frozen=True)
class PhaseValues:
    """Numerical values of one phase's decision variables (physical units).

    Attributes
    ----------
    X : ndarray, shape (n_x, n_xpts)
    U : ndarray, shape (n_u, n_uzpts)
    Z : ndarray, shape (n_z, n_uzpts)
    p : ndarray, shape (n_p,)
    T : float
        Duration in s.
    """

    X: np.ndarray
    U: np.ndarray
    Z: np.ndarray
    p: np.ndarray
    T: float


@dataclass(frozen=True)
class IntervalBlock:
    """One phase's per-interval Function and where its inputs and rows live in the NLP.

    The structured derivatives (:mod:`catjump_opt.ocp.assembly`) differentiate ``function``
    once, symbolically, and map the result over the intervals.

    Attributes
    ----------
    phase : str
    function : casadi.Function
        ``(X, U, Z, p, h) -> (defects, path, cost)`` in physical units (SX when possible).
    is_sx : bool
        Whether ``function`` is an SX Function (structured derivatives need it).
    var_index : ndarray of int, shape (n_y, n_intervals)
        Decision-vector index of every local input ``y = [vec X, vec U, vec Z, p, T]``.
    var_scale : ndarray, shape (n_y,)
        ``y_physical = var_scale * v_nlp[var_index[:, k]]`` (the same for every interval).
    fractions : ndarray, shape (n_intervals,)
        ``h_k = T * fractions[k]``.
    row_index : ndarray of int, shape (n_rows_local, n_intervals)
        Constraint row of each local output ``[defects; path]``.
    shapes : tuple of (int, int)
        Shapes of the ``X, U, Z`` inputs, then ``(n_p, 1)``.
    """

    phase: str
    function: ca.Function
    is_sx: bool
    var_index: np.ndarray
    var_scale: np.ndarray
    fractions: np.ndarray
    row_index: np.ndarray
    shapes: tuple[tuple[int, int], ...]


@dataclass(frozen=True)
class RestBlock:
    """Everything that is not per interval: final-point, boundary and link rows, total duration,
    terminal and link costs.

    Attributes
    ----------
    function : casadi.Function
        ``v_nlp -> (cost, g_rest)`` (MX; ``cost`` includes ``objective_scale``).
    row_index : ndarray of int, shape (n_rest,)
        Constraint row of each element of ``g_rest``.
    """

    function: ca.Function
    row_index: np.ndarray


@dataclass(frozen=True)
class NLP:
    """A transcribed problem, ready for ``nlpsol``.

    Attributes
    ----------
    problem : ProblemSpec
    transcription : Transcription
    x, f, g : casadi.MX
        Scaled decision vector, objective (``objective_scale * J``), constraints.
    lbx, ubx : ndarray
        Bounds of the scaled decision vector.
    lbg, ubg : ndarray
        Constraint bounds.
    scale : ndarray
        ``v_physical = scale * v_nlp``.
    rows : tuple of RowInfo
    variables : tuple of VarInfo
    layouts : dict of str -> PhaseLayout
    link_slices : dict of str -> slice
        Where each link's ``w`` lives in the decision vector.
    dynamics : dict of str -> casadi.Function
        Each phase's ``dynamics(x, u, z, p)`` (for dense output).
    build_time_s : float
        Wall time spent building.
    blocks : tuple of IntervalBlock
        Per-phase interval Functions (for the structured derivatives).
    rest : RestBlock or None
        The remaining rows and costs.
    """

    problem: ProblemSpec
    transcription: Any
    x: ca.MX
    f: ca.MX
    g: ca.MX
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    scale: np.ndarray
    rows: tuple[RowInfo, ...]
    variables: tuple[VarInfo, ...]
    layouts: dict[str, PhaseLayout]
    link_slices: dict[str, slice]
    dynamics: dict[str, ca.Function]
    build_time_s: float
    blocks: tuple[IntervalBlock, ...] = ()
    rest: RestBlock | None = None

    @property
    def n_var(self) -> int:
        """Number of decision variables."""
        return int(self.x.numel())

    @property
    def n_con(self) -> int:
        """Number of constraint rows."""
        return int(self.g.numel())

    def pack(self, phases: dict[str, PhaseValues],
             links: dict[str, np.ndarray] | None = None) -> np.ndarray:
        """Scaled decision vector from physical values by phase (and link) name.

        Missing links get zeros.  Raises :class:`ConfigError` for unknown names or shapes.
        """
        v = np.zeros(self.n_var)
        for name, lay in self.layouts.items():
            if name not in phases:
                raise ConfigError(f"guess.{name}", "no values for this phase")
            pv = phases[name]
            b = lay.blocks()
            for k, arr, shape in (("x", pv.X, (lay.n_x, lay.n_xpts)),
                                  ("u", pv.U, (lay.n_u, lay.n_uzpts)),
                                  ("z", pv.Z, (lay.n_z, lay.n_uzpts))):
                a = np.asarray(arr, dtype=float)
                if a.shape != shape:
                    raise ConfigError(f"guess.{name}.{k}", f"expected shape {shape}, got "
                                                           f"{a.shape}")
                v[b[k]] = a.ravel(order="F")
            v[b["p"]] = np.asarray(pv.p, dtype=float).ravel()
            v[b["T"]] = float(pv.T)
        for name, w in (links or {}).items():
            if name not in self.link_slices:
                raise ConfigError(f"guess.links.{name}", "no link of this name")
            v[self.link_slices[name]] = np.asarray(w, dtype=float).ravel()
        return v / self.scale

    def unpack(self, v_nlp: np.ndarray) -> tuple[dict[str, PhaseValues], dict[str, np.ndarray]]:
        """Physical values by phase name and link variables by link name."""
        v = np.asarray(v_nlp, dtype=float).ravel() * self.scale
        phases = {}
        for name, lay in self.layouts.items():
            b = lay.blocks()
            phases[name] = PhaseValues(
                X=v[b["x"]].reshape((lay.n_x, lay.n_xpts), order="F"),
                U=v[b["u"]].reshape((lay.n_u, lay.n_uzpts), order="F"),
                Z=v[b["z"]].reshape((lay.n_z, lay.n_uzpts), order="F"),
                p=v[b["p"]].copy(),
                T=float(v[b["T"]][0]),
            )
        links = {name: v[s].copy() for name, s in self.link_slices.items()}
        return phases, links

    def layout_signature(self) -> tuple:
        """Hashable description of the mesh and the variable/row layout, without the scales:
        equal for two NLPs with the same variables and rows scaled differently."""
        return (repr(self.transcription), self.n_var, self.n_con,
                tuple((n, lay.n_intervals, tuple(np.round(lay.fractions, 14)))
                      for n, lay in self.layouts.items()),
                tuple(self.link_slices))

    def mesh_signature(self) -> tuple:
        """Hashable description of the mesh, the variable/row layout and the variable scales
        (a warm start is reused as it is when it matches)."""
        return (*self.layout_signature(), hashlib.sha1(self.scale.tobytes()).hexdigest())

    def row_scale(self) -> np.ndarray:
        """``row_physical = row_scale * g_nlp`` (n_con,): a defect row is divided by its
        state's scale, every other row is not scaled."""
        xs = {ph.name: ph.scale("x") for ph in self.problem.phases}
        return np.array([xs[r.owner][r.component] if r.name.startswith("defect.") else 1.0
                         for r in self.rows], dtype=float)


def phase_layout(ph: PhaseSpec, tr: Transcription, offset: int) -> PhaseLayout:
    """Mesh and decision-vector layout of one phase."""
    N = ph.n_intervals
    xt = np.asarray(tr.x_tau, dtype=float)
    ut = np.asarray(tr.uz_tau, dtype=float)
    n_xo, n_uo = xt.size, ut.size
    share = 1 if tr.shares_end_uz else 0
    k = np.arange(N)[:, None]
    frac = ph.mesh_fractions()
    starts = np.concatenate([[0.0], np.cumsum(frac)[:-1]])
    s_x = np.concatenate([(starts[:, None] + frac[:, None] * xt[None, :]).ravel(), [1.0]])
    s_uz = (starts[:, None] + frac[:, None] * ut[None, :]).ravel()
    if share:
        s_uz = np.concatenate([s_uz, [1.0]])
    x_cols = k * n_xo + np.arange(n_xo + 1)[None, :]
    uz_cols = k * n_uo + np.arange(n_uo + share)[None, :]
    return PhaseLayout(
        name=ph.name, offset=offset, n_x=ph.n_x, n_u=ph.n_u, n_z=ph.n_z, n_p=ph.n_p,
        n_intervals=N, n_xpts=N * n_xo + 1, n_uzpts=N * n_uo + share, s_x=s_x, s_uz=s_uz,
        x_cols=x_cols, uz_cols=uz_cols, fractions=frac, starts=starts,
    )


def _interval_function(pb: ProblemSpec, i: int, ph: PhaseSpec, tr: Transcription,
                       sym: type) -> tuple[ca.Function, ca.Function, list[tuple[str, int]]]:
    """The per-interval Functions ``(X, U, Z, p, h) -> (defects, path, cost)`` and ``-> cost``.

    The cost-only Function makes the NLP objective (and ``grad_f``, which also returns it)
    cheap: it does not evaluate the dynamics and path constraints.
    """
    nxc = len(tr.x_tau) + 1
    nuc = len(tr.uz_tau) + (1 if tr.shares_end_uz else 0)
    X = sym.sym("X", ph.n_x, nxc)
    U = sym.sym("U", ph.n_u, nuc)
    Z = sym.sym("Z", ph.n_z, nuc)
    p = sym.sym("p", ph.n_p)
    h = sym.sym("h")
    dyn = pb.function(f"phases[{i}].dynamics")
    L = pb.function(f"phases[{i}].running_cost")
    cols = [(X[:, tr.uz_x_col[j]], U[:, j], Z[:, j]) for j in range(nuc)]
    F = ca.horzcat(*[dyn(x, u, z, p) for x, u, z in cols])
    xs = ph.scale("x")
    n_def = len(tr.defect_names)
    defects = tr.defects(X, F, h) / ca.DM(np.tile(xs, n_def))
    path_rows: list[tuple[str, int]] = []
    pieces = []
    for j in range(len(tr.uz_tau)):
        x, u, z = cols[j]
        for ci, c in enumerate(ph.path):
            if c.where not in ("all", "interior"):
                continue
            g = pb.function(f"phases[{i}].path[{ci}].fn")(x, u, z, p)
            pieces.append(g)
            if j == 0:
                path_rows.extend((c.name, m) for m in range(g.numel()))
    path = ca.vertcat(*pieces) if pieces else sym.zeros(0, 1)
    if L is None:
        cost = sym.zeros(1, 1)
    else:
        cost = tr.quadrature([L(*cols[j], p) for j in range(nuc)], h)
    f = ca.Function(function_name(f"{ph.name}_interval"), [X, U, Z, p, h],
                    [defects, path, cost],
                    ["X", "U", "Z", "p", "h"], ["defects", "path", "cost"])
    f_cost = ca.Function(function_name(f"{ph.name}_interval_cost"), [X, U, Z, p, h], [cost],
                         ["X", "U", "Z", "p", "h"], ["cost"])
    return f, f_cost, path_rows


def build(problem: ProblemSpec, transcription: Transcription,
          parallel: str = "serial") -> NLP:
    """Transcribe ``problem`` with ``transcription``.

    Parameters
    ----------
    problem : ProblemSpec
    transcription : HermiteSimpson or Radau
    parallel : {"serial", "thread"}
        Evaluation mode of the mapped per-interval Functions.

    Returns
    -------
    NLP
    """
    t_start = time.perf_counter()
    if parallel not in _PARALLEL:
        raise ConfigError("parallel", f"expected one of {_PARALLEL}, got {parallel!r}")
    if not isinstance(problem, ProblemSpec):
        raise ConfigError("problem", f"expected a ProblemSpec, got {type(problem).__name__}")
    tr = transcription
    missing = [a for a in ("x_tau", "uz_tau", "shares_end_uz", "uz_x_col", "weights",
                           "defect_names", "defects", "quadrature", "interpolate")
               if not hasattr(tr, a)]
    if missing:
        raise ConfigError("transcription", f"expected a transcription object such as "
                                           f"HermiteSimpson() or Radau(3), got {tr!r}")
    layouts: dict[str, PhaseLayout] = {}
    offset = 0
    for ph in problem.phases:
        lay = phase_layout(ph, tr, offset)
        layouts[ph.name] = lay
        offset += lay.size
    link_slices = {}
    for lk in problem.links:
        link_slices[lk.name] = slice(offset, offset + lk.n_w)
        offset += lk.n_w
    n_var = offset
    V = ca.MX.sym("v", n_var)
    scale = np.ones(n_var)
    lbx = np.full(n_var, -np.inf)
    ubx = np.full(n_var, np.inf)
    variables: list[VarInfo] = [None] * n_var  # type: ignore[list-item]

    g_parts: list[ca.MX] = []
    lbg: list[np.ndarray] = []
    ubg: list[np.ndarray] = []
    rows: list[RowInfo] = []
    J = ca.MX.zeros(1, 1)
    ends: dict[str, tuple[ca.MX, ca.MX, ca.MX, ca.MX]] = {}
    dyn_fns: dict[str, ca.Function] = {}
    T_all = []
    blocks: list[IntervalBlock] = []
    J_rest = ca.MX.zeros(1, 1)
    rest_parts: list[ca.MX] = []
    rest_rows: list[np.ndarray] = []

    def add_rest(expr: ca.MX, n: int) -> None:
        rest_parts.append(expr)
        rest_rows.append(np.arange(len(rows) - n, len(rows)))

    def add_rest_group(expr: ca.MX, n: int, lb: Any, ub: Any, owner: str, node: int | None,
                       name: str) -> None:
        """One named group of non-interval constraint rows: values, bounds, names, rest."""
        g_parts.append(expr)
        lbg.append(_bvec(lb, n))
        ubg.append(_bvec(ub, n))
        rows.extend(RowInfo(owner, node, name, m, str(m)) for m in range(n))
        add_rest(expr, n)

    for i, ph in enumerate(problem.phases):
        lay = layouts[ph.name]
        b = lay.blocks()
        # ---- variables, bounds, scales, names
        for k, n, npts, names in (("x", ph.n_x, lay.n_xpts, ph.x_names),
                                  ("u", ph.n_u, lay.n_uzpts, ph.u_names),
                                  ("z", ph.n_z, lay.n_uzpts, ph.z_names)):
            sl = b[k]
            lo, hi = ph.bounds(k)
            s = ph.scale(k)
            lbx[sl] = np.tile(lo, npts)
            ubx[sl] = np.tile(hi, npts)
            scale[sl] = np.tile(s, npts)
            for m in range(n * npts):
                variables[sl.start + m] = VarInfo(ph.name, m // n, k, names[m % n])
        if ph.n_x:
            sl = b["x"]
            for kind, col in (("x0", 0), ("xf", lay.n_xpts - 1)):
                lo, hi = ph.bounds(kind)
                seg = slice(sl.start + col * ph.n_x, sl.start + (col + 1) * ph.n_x)
                lbx[seg] = np.maximum(lbx[seg], lo)
                ubx[seg] = np.minimum(ubx[seg], hi)
                bad = np.nonzero(lbx[seg] > ubx[seg])[0]
                if bad.size:
                    raise ConfigError(f"phases[{i}].{kind}_bounds",
                                      f"empty intersection with x_bounds for "
                                      f"{ph.x_names[bad[0]]!r}")
        lo, hi = ph.bounds("p")
        lbx[b["p"]], ubx[b["p"]] = lo, hi
        for m in range(ph.n_p):
            variables[b["p"].start + m] = VarInfo(ph.name, None, "p", ph.p_names[m])
        lbx[b["T"]], ubx[b["T"]] = float(ph.duration[0]), float(ph.duration[1])
        variables[b["T"].start] = VarInfo(ph.name, None, "T", "T")

        # ---- symbolic pieces of the phase
        Xs = ca.reshape(V[b["x"]], ph.n_x, lay.n_xpts)
        X = Xs * ca.repmat(ca.DM(ph.scale("x")), 1, lay.n_xpts)
        U = ca.reshape(V[b["u"]], ph.n_u, lay.n_uzpts)
        if ph.n_u:
            U = U * ca.repmat(ca.DM(ph.scale("u")), 1, lay.n_uzpts)
        Z = ca.reshape(V[b["z"]], ph.n_z, lay.n_uzpts)
        if ph.n_z:
            Z = Z * ca.repmat(ca.DM(ph.scale("z")), 1, lay.n_uzpts)
        p = V[b["p"]]
        T = V[b["T"]]
        T_all.append(T)
        N = ph.n_intervals
        h = T * ca.DM(lay.fractions).T  # (1, N): one interval length per mapped call
        is_sx = True
        try:
            f_int, f_cost, path_rows = _interval_function(problem, i, ph, tr, ca.SX)
        except RuntimeError:
            f_int, f_cost, path_rows = _interval_function(problem, i, ph, tr, ca.MX)
            is_sx = False
        fmap = f_int.map(N, "serial") if parallel == "serial" else \
            f_int.map(N, "thread", max(1, min(N, os.cpu_count() or 1)))
        xc = lay.x_cols.ravel().tolist()
        uc = lay.uz_cols.ravel().tolist()
        args = (X[:, xc], U[:, uc], Z[:, uc], p, h)
        D, P, _ = fmap(*args)
        # the objective from a cost-only map: evaluating f (and grad_f, which returns f)
        # must not evaluate the dynamics and path constraints of every interval
        J = J + ca.sum2(f_cost.map(N, "serial")(*args))
        dyn = problem.function(f"phases[{i}].dynamics")
        dyn_fns[ph.name] = dyn

        # defects
        def_start = len(rows)
        g_parts.append(ca.vec(D))
        n_def_rows = f_int.numel_out(0)
        lbg.append(np.zeros(n_def_rows * N))
        ubg.append(np.zeros(n_def_rows * N))
        for k in range(N):
            for dname in tr.defect_names:
                for m in range(ph.n_x):
                    rows.append(RowInfo(ph.name, k, f"defect.{dname}", m, ph.x_names[m]))

        # path constraints at owned u/z points
        n_uo = len(tr.uz_tau)
        path_start = len(rows)
        if path_rows:
            g_parts.append(ca.vec(P))
            lo_pt, hi_pt = [], []
            interior = []
            for ci, c in enumerate(ph.path):
                if c.where not in ("all", "interior"):
                    continue
                n = problem.function(f"phases[{i}].path[{ci}].fn").numel_out(0)
                interior.append(np.full(n, c.where == "interior"))
                lo_pt.append(_bvec(c.lb, n))
                hi_pt.append(_bvec(c.ub, n))
            lo_pt_a, hi_pt_a = np.concatenate(lo_pt), np.concatenate(hi_pt)
            lo_all, hi_all = np.tile(lo_pt_a, n_uo * N), np.tile(hi_pt_a, n_uo * N)
            if abs(tr.uz_tau[-1] - 1.0) < 1e-12:  # the last owned point is the phase end
                end = slice(len(lo_all) - len(lo_pt_a), len(lo_all))
                mask = np.concatenate(interior)
                lo_all[end] = np.where(mask, -np.inf, lo_all[end])
                hi_all[end] = np.where(mask, np.inf, hi_all[end])
            lbg.append(lo_all)
            ubg.append(hi_all)
            for k in range(N):
                for j in range(n_uo):
                    node = k * n_uo + j
                    rows.extend(RowInfo(ph.name, node, nm, m, str(m)) for nm, m in path_rows)
        blocks.append(_interval_block(ph, lay, f_int, is_sx, scale, def_start, n_def_rows,
                                      path_start, len(path_rows) * n_uo))

        # final point: extra path constraints (shared-end transcriptions) and "final" ones
        xf, uf, zf = X[:, -1], U[:, -1], Z[:, -1]
        last = lay.n_uzpts - 1
        for ci, c in enumerate(ph.path):
            if c.where == "interior" or (c.where == "all" and not tr.shares_end_uz):
                continue
            fn = problem.function(f"phases[{i}].path[{ci}].fn")
            add_rest_group(fn(xf, uf, zf, p), fn.numel_out(0), c.lb, c.ub, ph.name, last,
                           c.name)

        # boundary constraints and terminal cost
        x0 = X[:, 0]
        for ci, c in enumerate(ph.boundary):
            fn = problem.function(f"phases[{i}].boundary[{ci}].fn")
            add_rest_group(fn(x0, xf, p, T), fn.numel_out(0), c.lb, c.ub, ph.name, None,
                           c.name)
        phi = problem.function(f"phases[{i}].terminal_cost")
        if phi is not None:
            J = J + phi(x0, xf, p, T)
            J_rest = J_rest + phi(x0, xf, p, T)
        ends[ph.name] = (x0, xf, p, T)

    # ---- links
    for j, lk in enumerate(problem.links):
        sl = link_slices[lk.name]
        lo, hi = lk.w_bound_arrays()
        lbx[sl], ubx[sl] = lo, hi
        for m in range(lk.n_w):
            variables[sl.start + m] = VarInfo(lk.name, None, "w", lk.w_names[m])
        fn = problem.function(f"links[{j}].fn")
        _, xfb, pbf, _ = ends[lk.before]
        x0a, _, paf, _ = ends[lk.after]
        cost = problem.function(f"links[{j}].cost")
        if cost is not None:
            J = J + cost(xfb, pbf, x0a, paf, V[sl])
            J_rest = J_rest + cost(xfb, pbf, x0a, paf, V[sl])
        add_rest_group(fn(xfb, pbf, x0a, paf, V[sl]), fn.numel_out(0), lk.lb, lk.ub, lk.name,
                       None, lk.name)
    if problem.total_duration is not None:
        g_parts.append(sum(T_all[1:], T_all[0]))
        lbg.append(np.array([float(problem.total_duration[0])]))
        ubg.append(np.array([float(problem.total_duration[1])]))
        rows.append(RowInfo("problem", None, "total_duration", 0, "0"))
        add_rest(g_parts[-1], 1)

    with np.errstate(invalid="ignore"):
        lbx_s = lbx / scale
        ubx_s = ubx / scale
    g = ca.vertcat(*g_parts) if g_parts else ca.MX(0, 1)
    obj_scale = float(problem.objective_scale)
    rest = RestBlock(
        function=ca.Function("nlp_rest", [V], [J_rest * obj_scale,
                                               ca.vertcat(*rest_parts) if rest_parts
                                               else ca.MX(0, 1)]),
        row_index=(np.concatenate(rest_rows) if rest_rows else np.zeros(0, dtype=int)))
    return NLP(
        problem=problem, transcription=tr, x=V, f=J * float(problem.objective_scale), g=g,
        lbx=lbx_s, ubx=ubx_s, lbg=np.concatenate(lbg) if lbg else np.zeros(0),
        ubg=np.concatenate(ubg) if ubg else np.zeros(0), scale=scale, rows=tuple(rows),
        variables=tuple(variables), layouts=layouts, link_slices=link_slices,
        dynamics=dyn_fns, build_time_s=time.perf_counter() - t_start,
        blocks=tuple(blocks), rest=rest,
    )


def _interval_block(ph: PhaseSpec, lay: PhaseLayout, f_int: ca.Function, is_sx: bool,
                    scale: np.ndarray, def_start: int, n_def: int, path_start: int,
                    n_path: int) -> IntervalBlock:
    """Index tables of one phase's intervals (see :class:`IntervalBlock`)."""
    b = lay.blocks()
    N = lay.n_intervals
    cols = []
    for k_blk, n, cidx in (("x", ph.n_x, lay.x_cols), ("u", ph.n_u, lay.uz_cols),
                           ("z", ph.n_z, lay.uz_cols)):
        start = b[k_blk].start
        # (n_cols, n) per interval -> column-major vec of the (n, n_cols) input
        idx = start + cidx[:, :, None] * n + np.arange(n)[None, None, :]
        cols.append(idx.reshape(N, -1))
    cols.append(np.tile(np.arange(b["p"].start, b["p"].stop), (N, 1)))
    cols.append(np.full((N, 1), b["T"].start))
    var_index = np.concatenate(cols, axis=1).T.astype(np.int64)
    rows_def = def_start + np.arange(N)[None, :] * n_def + np.arange(n_def)[:, None]
    rows_path = path_start + np.arange(N)[None, :] * n_path + np.arange(n_path)[:, None]
    shapes = tuple((f_int.size1_in(j), f_int.size2_in(j)) for j in range(3)) + ((ph.n_p, 1),)
    return IntervalBlock(
        phase=ph.name, function=f_int, is_sx=is_sx, var_index=var_index,
        var_scale=scale[var_index[:, 0]].copy(), fractions=np.asarray(lay.fractions, float),
        row_index=np.concatenate([rows_def, rows_path], axis=0).astype(np.int64),
        shapes=shapes,
    )


def _bvec(v: Any, n: int) -> np.ndarray:
    a = np.atleast_1d(np.asarray(v, dtype=float)).ravel()
    return np.full(n, float(a[0])) if a.size == 1 and n != 1 else a
