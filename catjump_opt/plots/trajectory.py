"""Plots of one robot motion read from a run folder (``trajectory.csv`` / ``simulation.csv``).

Two kinds of figure:

* phase-banded time series (joint angles, motor torques, toe contact forces): each phase of the
  motion is a shaded band labelled with its name, impact instants are dashed vertical lines;
* stick-figure snapshots in the style of the paper's Fig. 17: the floor and the wall-and-roof
  block ``x <= wall_x, y <= roof_y``, frames evenly spaced in time overlaid with a fading
  colour, the centre-of-mass path and the toe contact points.

Every plotting function takes a :class:`~catjump_opt.io.TrajectoryTable` (plus the environment
and robot parameters where geometry is drawn) and an optional matplotlib ``Axes``; it returns
the ``Figure``.  Without an ``Axes`` a new :class:`matplotlib.figure.Figure` is created that is
*not* registered with pyplot (no global figure list, no backend switch): save it with
``fig.savefig``; to show it interactively pass an ``Axes`` from ``plt.subplots()``.
matplotlib is imported inside the functions only, so importing this module costs nothing.

Conventions: time in s, angles in rad, torques in N·m, forces in N (force of the environment
on the toe), positions in m.  A stick figure is the polyline toe -> joint1 -> joint2 -> joint3
(ankle..shoulder/hip) -> junction for each chain, fore chain ``F`` solid, rear chain ``R``
dashed.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from catjump_opt.errors import CatjumpError, ConfigError
from catjump_opt.io import TrajectoryTable, read_json, read_trajectory_csv
from catjump_opt.model.robot import POINT_NAMES, Q_NAMES, TAU_NAMES
from catjump_opt.params import ChainParams, Environment, RobotParams, environment_from_table

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    from catjump_opt.model.robot import RobotModel

#: Band colours of consecutive phases (cycled).
PHASE_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown",
                "tab:pink", "tab:olive")
#: Indices into :data:`POINT_NAMES` of each chain's stick polyline, toe to junction.
CHAIN_POINTS = {
    c: tuple(POINT_NAMES.index(n) for n in
             (f"{c}_toe", f"{c}_joint1", f"{c}_joint2", f"{c}_joint3", "junction"))
    for c in ("F", "R")
}
#: Outward unit normal (pointing into free space) and tangent of each surface, world axes.
SURFACE_FRAMES = {
    "floor": ((0.0, 1.0), (1.0, 0.0)),
    "roof": ((0.0, 1.0), (1.0, 0.0)),
    "wall": ((1.0, 0.0), (0.0, 1.0)),
}
_DQ_NAMES = tuple(f"d_{n}" for n in Q_NAMES)


@dataclass(frozen=True)
class PhaseSpan:
    """One contiguous phase of a motion.

    Attributes
    ----------
    name : str
    t_start, t_end : float
        First and last time of the phase [s].
    contact_F, contact_R : str
        Surface touched by each toe ('floor', 'wall', 'roof') or '' in flight.
    """

    name: str
    t_start: float
    t_end: float
    contact_F: str = ""
    contact_R: str = ""

    @property
    def contact(self) -> str:
        """Short contact description, e.g. ``'R:floor'``, ``'F:roof R:floor'`` or ``'flight'``."""
        parts = [f"{c}:{s}" for c, s in (("F", self.contact_F), ("R", self.contact_R)) if s]
        return " ".join(parts) or "flight"


@dataclass(frozen=True)
class RunData:
    """A motion to plot: the table plus what the plots need to know about its run.

    Attributes
    ----------
    table : TrajectoryTable
    env : Environment
        From ``solution.json`` when given, else the defaults.
    params : RobotParams
        From ``solution.json`` ``parameters`` when given, else Table 2.
    phases : tuple of PhaseSpan
        From the CSV's phase column (contiguous rows).
    impacts : tuple of float
        Impact instants [s]: ``solution.json`` ``impacts[*].t`` when available, else the
        duplicated times of the CSV where the velocity jumps (:func:`impact_times`).
    tau_max : float or None
        Motor torque limit [N·m] (``solution.json`` ``limits.tau_max``).
    solver : dict
        ``solution.json`` ``solver`` block (empty without a JSON file).
    name : str
        Problem name (``config.problem.name``) or the CSV's folder name.
    csv_path : Path
    """

    table: TrajectoryTable
    env: Environment
    params: RobotParams
    phases: tuple[PhaseSpan, ...]
    impacts: tuple[float, ...]
    tau_max: float | None
    solver: Mapping[str, Any] = field(default_factory=dict)
    name: str = ""
    csv_path: Path | None = None


# ---------------------------------------------------------------------------------------------
# reading and checking


def check_table(table: TrajectoryTable, source: str | Path = "trajectory",
                allow_nonfinite_q: bool = False) -> None:
    """Refuse tables the plots cannot draw: no rows, decreasing or non-finite time, non-finite q.

    ``allow_nonfinite_q=True`` lets non-finite coordinates through (a diverged solve still gets
    its time series in ``summary.png``).

    Raises
    ------
    CatjumpError
        Naming ``source`` and the offending column / row.
    """
    if table.n_rows == 0:
        raise CatjumpError(f"{source}: no data rows")
    t = table["t"]
    if not np.all(np.isfinite(t)):
        raise CatjumpError(f"{source}: column 't' has non-finite values (row "
                           f"{int(np.nonzero(~np.isfinite(t))[0][0]) + 1})")
    bad = np.nonzero(np.diff(t) < 0)[0]
    if bad.size:
        raise CatjumpError(f"{source}: column 't' decreases at data row {int(bad[0]) + 2} "
                           f"({t[bad[0]]!r} -> {t[bad[0] + 1]!r})")
    for n in () if allow_nonfinite_q else Q_NAMES:
        v = table[n]
        if not np.all(np.isfinite(v)):
            raise CatjumpError(f"{source}: column {n!r} has non-finite values (data row "
                               f"{int(np.nonzero(~np.isfinite(v))[0][0]) + 1})")


def phase_spans(table: TrajectoryTable) -> tuple[PhaseSpan, ...]:
    """The contiguous phases of ``table`` in time order (a boundary time is in both)."""
    out: list[PhaseSpan] = []
    t = table["t"]
    start = 0
    for i in range(1, table.n_rows + 1):
        if i == table.n_rows or table.phase[i] != table.phase[start]:
            out.append(PhaseSpan(table.phase[start], float(t[start]), float(t[i - 1]),
                                 table.contact_F[start], table.contact_R[start]))
            start = i
    return tuple(out)


def impact_times(table: TrajectoryTable, rtol: float = 1e-6) -> tuple[float, ...]:
    """Times where the CSV repeats a time and the velocity jumps (an impact).

    A phase boundary without impact (a lift-off) repeats the time with an unchanged velocity.

    Parameters
    ----------
    rtol : float
        A jump counts when ``|dq+ - dq-|_inf > rtol * (1 + |dq-|_inf)``.
    """
    t = table["t"]
    dq = table.matrix(_DQ_NAMES)
    out: list[float] = []
    for i in np.nonzero(np.diff(t) == 0)[0]:
        jump = np.max(np.abs(dq[i + 1] - dq[i]))
        if jump > rtol * (1.0 + np.max(np.abs(dq[i]))):
            out.append(float(t[i]))
    return tuple(out)


def params_from_dict(d: Mapping[str, Any], prefix: str = "parameters") -> RobotParams:
    """:class:`RobotParams` from the ``parameters`` block of ``solution.json``.

    Each of ``m, l, a, J, V`` is a list of four (both chains) or ``{"fore": [..], "rear": [..]}``
    (the layout of :meth:`RobotParams.to_dict`); ``g`` is a number.  Missing keys take Table 2.
    """
    if not isinstance(d, Mapping):
        raise ConfigError(prefix, f"expected a table, got {d!r}")
    chains: dict[str, dict[str, Any]] = {"fore": {}, "rear": {}}
    for key in ("m", "l", "a", "J", "V"):
        if key not in d:
            continue
        v = d[key]
        if isinstance(v, Mapping):
            for c in chains:
                if c not in v:
                    raise ConfigError(f"{prefix}.{key}", f"per-chain values need {c!r}")
                chains[c][key] = v[c]
        else:
            for c in chains:
                chains[c][key] = v
    per_chain = {k for k in ("m", "l", "a", "J", "V") if isinstance(d.get(k), Mapping)}
    built = {}
    for c, kw in chains.items():
        try:
            built[c] = ChainParams(**kw)
        except ConfigError as e:  # e.path is 'robot.m[1]' or 'm'
            key = e.path.removeprefix("robot.")
            base = key.split("[")[0]
            if base in per_chain:
                key = key.replace(base, f"{base}.{c}", 1)
            raise ConfigError(f"{prefix}.{key}", e.message) from None
    g = d.get("g", 9.81)
    if isinstance(g, bool) or not isinstance(g, (int, float)):
        raise ConfigError(f"{prefix}.g", f"expected a number, got {g!r}")
    return RobotParams(fore=built["fore"], rear=built["rear"], g=float(g))


def load_run(csv_path: str | Path, json_path: str | Path | None = None,
             events_from_json: bool = True, allow_nonfinite_q: bool = False) -> RunData:
    """Read and check a motion CSV and (optionally) its ``solution.json``.

    Parameters
    ----------
    csv_path : path
        ``trajectory.csv`` or ``simulation.csv`` (the :mod:`catjump_opt.io` contract).
    json_path : path, optional
        ``solution.json``; ``None`` or a missing file gives default environment and parameters.
    events_from_json : bool
        Take the impact instants from the JSON (true for the optimised ``trajectory.csv``);
        ``False`` detects them in the CSV (use it for a ``simulation.csv`` next to a JSON).
    allow_nonfinite_q : bool
        See :func:`check_table`.

    Raises
    ------
    CatjumpError
        Unreadable or malformed files (the message names the file and the column or key).
    """
    csv_path = Path(csv_path)
    table = read_trajectory_csv(csv_path)
    check_table(table, csv_path, allow_nonfinite_q)
    data: dict[str, Any] = {}
    if json_path is not None and Path(json_path).exists():
        data = read_json(json_path)
        if not isinstance(data, dict):
            raise CatjumpError(f"{json_path}: expected a JSON object")
    where = str(json_path)
    env = Environment()
    if "environment" in data:
        try:
            env = environment_from_table(data["environment"])
        except ConfigError as e:
            raise ConfigError(f"{where}: {e.path}", e.message) from None
    params = RobotParams()
    if "parameters" in data:
        try:
            params = params_from_dict(data["parameters"])
        except ConfigError as e:
            raise ConfigError(f"{where}: {e.path}", e.message) from None
    impacts = impact_times(table)
    if events_from_json and isinstance(data.get("impacts"), list):
        try:
            impacts = tuple(float(i["t"]) for i in data["impacts"])
        except (KeyError, TypeError, ValueError):
            raise ConfigError(f"{where}: impacts", "each impact needs a numeric 't'") from None
    tau_max = None
    lim = data.get("limits")
    if isinstance(lim, Mapping) and isinstance(lim.get("tau_max"), (int, float)):
        tau_max = float(lim["tau_max"])
    solver = data.get("solver") if isinstance(data.get("solver"), Mapping) else {}
    name = csv_path.parent.name
    cfg = data.get("config")
    if isinstance(cfg, Mapping) and isinstance(cfg.get("problem"), Mapping):
        name = str(cfg["problem"].get("name", name))
    return RunData(table=table, env=env, params=params, phases=phase_spans(table),
                   impacts=impacts, tau_max=tau_max, solver=dict(solver), name=name,
                   csv_path=csv_path)


# ---------------------------------------------------------------------------------------------
# sampling and geometry


def sample_q(table: TrajectoryTable, times: Sequence[float] | np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
    """Coordinates at ``times`` by linear interpolation between rows.

    At a repeated time (an impact or a phase boundary) the *later* row wins, i.e. the
    post-impact row of the next phase.  Times outside the table are clamped to its ends.

    Returns
    -------
    q : ndarray, shape (M, 12)
    rows : ndarray of int, shape (M,)
        Index of the last row with ``t_row <= t`` (its ``phase`` is the phase at ``t``).
    """
    t = table["t"]
    tt = np.clip(np.atleast_1d(np.asarray(times, dtype=float)).ravel(), t[0], t[-1])
    Q = table.matrix(Q_NAMES)
    rows = np.searchsorted(t, tt, side="right") - 1
    rows = np.clip(rows, 0, t.size - 1)
    nxt = np.minimum(rows + 1, t.size - 1)
    dt = t[nxt] - t[rows]
    w = np.where(dt > 0, (tt - t[rows]) / np.where(dt > 0, dt, 1.0), 0.0)
    q = Q[rows] + w[:, None] * (Q[nxt] - Q[rows])
    return q, rows


def evaluate_points(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """The model's named points (:data:`POINT_NAMES`) for many configurations.

    Parameters
    ----------
    q : ndarray, shape (M, 12)

    Returns
    -------
    ndarray, shape (M, 2, n_points) [m]
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    n = len(POINT_NAMES)
    flat = np.array(model.points.map(q.shape[0])(q.T))  # (2, n * M)
    return flat.reshape(2, q.shape[0], n).transpose(1, 0, 2)


def evaluate_com(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """Centre of mass (M, 2) [m] of configurations ``q`` (M, 12)."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    return np.array(model.com.map(q.shape[0])(q.T)).T


def stick_polylines(points: np.ndarray) -> dict[str, np.ndarray]:
    """Polylines ``{'F': (2, 5), 'R': (2, 5)}`` toe -> joint1..3 -> junction of one frame.

    Parameters
    ----------
    points : ndarray, shape (2, n_points)
        One frame of :func:`evaluate_points`.
    """
    return {c: points[:, list(idx)] for c, idx in CHAIN_POINTS.items()}


# ---------------------------------------------------------------------------------------------
# drawing helpers


def _new_axes(ax: Axes | None, figsize: tuple[float, float]) -> tuple[Figure, Axes]:
    if ax is not None:
        return ax.figure, ax
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout="constrained")
    return fig, fig.add_subplot()


def add_phase_bands(ax: Axes, phases: Sequence[PhaseSpan], impacts: Sequence[float] = (),
                    labels: bool = True) -> None:
    """Shade each phase, label it at the top of ``ax`` and draw the impacts as dashed lines."""
    tr = ax.get_xaxis_transform()
    for k, p in enumerate(phases):
        col = PHASE_COLORS[k % len(PHASE_COLORS)]
        ax.axvspan(p.t_start, p.t_end, color=col, alpha=0.12, lw=0, gid=f"phase-{p.name}")
        if labels:
            ax.text(0.5 * (p.t_start + p.t_end), 0.98, p.name, transform=tr, ha="center",
                    va="top", fontsize=7, color=col, clip_on=True)
    for ti in impacts:
        ax.axvline(ti, color="k", ls="--", lw=0.8, alpha=0.7, gid="impact")


def _bands(table, phases, impacts):
    return (phase_spans(table) if phases is None else phases,
            impact_times(table) if impacts is None else impacts)


def _time_axes(ax: Axes, ylabel: str) -> None:
    ax.set_xlabel("t [s]")
    ax.set_ylabel(ylabel)
    ax.grid(True, lw=0.3, alpha=0.5)


def _legend(ax: Axes) -> None:
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0,
              frameon=False)
    ax.margins(y=0.12)


def plot_joint_angles(table: TrajectoryTable, phases: Sequence[PhaseSpan] | None = None,
                      impacts: Sequence[float] | None = None, ax: Axes | None = None) -> Figure:
    """Angles ``th_c1`` (absolute, link 1 from +x) and ``th_c2..th_c4`` (relative) [rad] vs t.

    Fore chain solid, rear chain dashed; joint ``i`` has the same colour in both chains.
    Lines carry the CSV column name as label.
    """
    fig, ax = _new_axes(ax, (8, 3))
    phases, impacts = _bands(table, phases, impacts)
    add_phase_bands(ax, phases, impacts)
    t = table["t"]
    for c, ls in (("F", "-"), ("R", "--")):
        for j in range(1, 5):
            n = f"th_{c}{j}"
            ax.plot(t, table[n], ls=ls, color=f"C{j - 1}", lw=1.2, label=n)
    _time_axes(ax, "angle [rad]")
    _legend(ax)
    return fig


def plot_torques(table: TrajectoryTable, tau_max: float | None = None,
                 phases: Sequence[PhaseSpan] | None = None,
                 impacts: Sequence[float] | None = None, ax: Axes | None = None) -> Figure:
    """Motor torques ``tau_F2..tau_R4`` [N·m] vs t, with dotted ``±tau_max`` lines if given."""
    fig, ax = _new_axes(ax, (8, 3))
    phases, impacts = _bands(table, phases, impacts)
    add_phase_bands(ax, phases, impacts)
    t = table["t"]
    for k, n in enumerate(TAU_NAMES):
        ax.plot(t, table[n], ls="-" if n.startswith("tau_F") else "--", color=f"C{k % 3 + 1}",
                lw=1.2, label=n)
    if tau_max is not None:
        for s in (1.0, -1.0):
            ax.axhline(s * tau_max, color="k", ls=":", lw=1.0, gid="tau_max")
    _time_axes(ax, "torque [N·m]")
    _legend(ax)
    return fig


def contact_force_components(table: TrajectoryTable, frame: str = "surface"
                             ) -> dict[str, np.ndarray]:
    """Toe forces [N] by component, NaN where the toe touches nothing (``frame='surface'``).

    ``frame='surface'``: ``f_F_n, f_F_t, f_R_n, f_R_t``, the normal component (positive
    pushes the toe away from the surface: +y on floor and roof, +x on the wall, whose free side
    is ``x > wall_x``) and the tangential one (+x on floor and roof, +y on the wall).
    ``frame='world'``: the CSV columns ``f_F_x, f_F_y, f_R_x, f_R_y`` unchanged.
    """
    if frame == "world":
        return {n: np.asarray(table[n], dtype=float) for n in
                ("f_F_x", "f_F_y", "f_R_x", "f_R_y")}
    if frame != "surface":
        raise ConfigError("frame", f"expected 'surface' or 'world', got {frame!r}")
    out: dict[str, np.ndarray] = {}
    for c in ("F", "R"):
        f = table.matrix((f"f_{c}_x", f"f_{c}_y"))
        surf = table.contact_F if c == "F" else table.contact_R
        fn = np.full(table.n_rows, np.nan)
        ft = np.full(table.n_rows, np.nan)
        for i, s in enumerate(surf):
            if s in SURFACE_FRAMES:
                nrm, tan = SURFACE_FRAMES[s]
                fn[i] = f[i] @ nrm
                ft[i] = f[i] @ tan
            elif s:
                raise CatjumpError(f"contact_{c}: unknown surface {s!r} at data row {i + 1}")
        out[f"f_{c}_n"], out[f"f_{c}_t"] = fn, ft
    return out


def plot_contact_forces(table: TrajectoryTable, frame: str = "surface",
                        phases: Sequence[PhaseSpan] | None = None,
                        impacts: Sequence[float] | None = None, ax: Axes | None = None,
                        rows: str = "knots") -> Figure:
    """Toe contact forces [N] vs t (see :func:`contact_force_components` for ``frame``).

    Fore toe blue, rear toe red; normal / x solid, tangential / y dashed.

    Parameters
    ----------
    rows : {'knots', 'all'}
        ``'knots'`` (default) draws only the rows with ``knot = 1`` (all rows if there is
        none): the interpolated rows of an optimised ``trajectory.csv`` carry interpolated
        accelerations, so the toe forces computed from them are not the solution's.
    """
    if rows not in ("knots", "all"):
        raise ConfigError("rows", f"expected 'knots' or 'all', got {rows!r}")
    fig, ax = _new_axes(ax, (8, 3))
    phases, impacts = _bands(table, phases, impacts)
    add_phase_bands(ax, phases, impacts)
    keep = np.asarray(table["knot"]) > 0.5
    if rows == "all" or not keep.any():
        keep = np.ones(table.n_rows, dtype=bool)
    t = table["t"][keep]
    comps = contact_force_components(table, frame)
    for n, v in comps.items():
        v = v[keep]
        ax.plot(t, v, color="tab:blue" if n.startswith("f_F") else "tab:red",
                ls="-" if n[-1] in "nx" else "--", lw=1.2, label=n, gid=n)
    ax.axhline(0.0, color="0.4", lw=0.5)
    _time_axes(ax, "toe force [N]")
    _legend(ax)
    return fig


def draw_environment(ax: Axes, env: Environment, xlim: tuple[float, float],
                     ylim: tuple[float, float]) -> None:
    """The floor ``y <= floor_y`` and the block ``x <= wall_x, y <= roof_y`` (grey, hatched)."""
    from matplotlib.patches import Rectangle

    x0, x1 = xlim
    y0, y1 = ylim
    style = dict(facecolor="0.85", edgecolor="0.35", hatch="///", lw=1.0)
    ax.add_patch(Rectangle((min(x0, env.wall_x) - 1.0, min(y0, env.floor_y) - 1.0),
                           max(x1, env.wall_x) - min(x0, env.wall_x) + 2.0,
                           env.floor_y - min(y0, env.floor_y) + 1.0, gid="floor", **style))
    ax.add_patch(Rectangle((min(x0, env.wall_x) - 1.0, env.floor_y),
                           env.wall_x - min(x0, env.wall_x) + 1.0, env.roof_y - env.floor_y,
                           gid="block", **style))


def draw_robot(ax: Axes, points: np.ndarray, color: Any = "k", alpha: float = 1.0,
               lw: float = 1.8, gid: str = "robot") -> tuple[Line2D, Line2D]:
    """Draw one stick figure; returns the fore and rear ``Line2D`` (gids ``gid-F``, ``gid-R``).

    Parameters
    ----------
    points : ndarray, shape (2, n_points)
        One frame of :func:`evaluate_points`.
    """
    lines = []
    for c, ls in (("F", "-"), ("R", "--")):
        p = stick_polylines(points)[c]
        (ln,) = ax.plot(p[0], p[1], ls=ls, marker="o", ms=2.5, color=color, alpha=alpha, lw=lw,
                        gid=f"{gid}-{c}")
        lines.append(ln)
    return lines[0], lines[1]


def motion_extent(points: np.ndarray, env: Environment, margin: float = 0.05
                  ) -> tuple[tuple[float, float], tuple[float, float]]:
    """Axis limits covering all ``points`` (M, 2, n), the wall and the roof edge [m]."""
    x = points[:, 0, :]
    y = points[:, 1, :]
    x0 = min(float(x.min()), env.wall_x - 0.05) - margin
    x1 = max(float(x.max()), env.wall_x + 0.05) + margin
    y0 = min(float(y.min()), env.floor_y) - margin
    y1 = max(float(y.max()), env.roof_y) + margin
    return (x0, x1), (y0, y1)


def snapshot_times(table: TrajectoryTable, n_frames: int) -> np.ndarray:
    """``n_frames`` instants evenly spaced from the first to the last time of ``table`` [s]."""
    if isinstance(n_frames, bool) or not isinstance(n_frames, (int, np.integer)) or n_frames < 1:
        raise ConfigError("n_frames", f"expected an integer >= 1, got {n_frames!r}")
    t = table["t"]
    if n_frames == 1:
        return np.array([float(t[0])])
    return np.linspace(float(t[0]), float(t[-1]), int(n_frames))


def _model(model, params, env):
    if model is not None:
        return model
    from catjump_opt.model.robot import build_robot_model

    return build_robot_model(params or RobotParams(), env or Environment())


def contact_points(table: TrajectoryTable) -> list[tuple[str, str, float, float]]:
    """``(chain, surface, x, y)`` of each toe touchdown: the toe at its phase's first row."""
    out: list[tuple[str, str, float, float]] = []
    for i in range(table.n_rows):
        if i > 0 and table.phase[i] == table.phase[i - 1]:
            continue  # not the first row of a phase
        for c, s in (("F", table.contact_F[i]), ("R", table.contact_R[i])):
            item = (c, s, float(table[f"x_{c}"][i]), float(table[f"y_{c}"][i]))
            if s and item not in out:
                out.append(item)
    return out


def plot_snapshots(table: TrajectoryTable, env: Environment | None = None,
                   params: RobotParams | None = None, n_frames: int = 8, ax: Axes | None = None,
                   model: RobotModel | None = None, cmap: str = "viridis") -> Figure:
    """Stick figures of the motion over the floor, wall and roof (paper Fig. 17 style).

    ``n_frames`` frames at :func:`snapshot_times` (evenly spaced in time across all phases;
    :func:`sample_q` picks the post-impact row at a repeated time), coloured from dark (early)
    to light (late) with alpha rising from 0.35 to 1; frame ``k`` has gids ``robot<k>-F`` and
    ``robot<k>-R``.  The centre-of-mass path over all rows is dotted (gid ``com``); each toe
    touchdown is a marker (gid ``contact``).  Equal axis scale, metres.

    Parameters
    ----------
    env, params : optional
        Default :class:`Environment` and Table 2 parameters.
    model : RobotModel, optional
        Reuse a built model (it must match ``params``); default built here (a few ms).
    """
    import matplotlib

    env = env or Environment()
    model = _model(model, params, env)
    fig, ax = _new_axes(ax, (7, 5))
    times = snapshot_times(table, n_frames)
    q, _ = sample_q(table, times)
    pts = evaluate_points(model, q)
    all_pts = evaluate_points(model, table.matrix(Q_NAMES))
    xlim, ylim = motion_extent(all_pts, env)
    draw_environment(ax, env, xlim, ylim)
    colours = matplotlib.colormaps[cmap]
    n = len(times)
    for k in range(n):
        s = k / (n - 1) if n > 1 else 1.0
        draw_robot(ax, pts[k], color=colours(0.85 * s), alpha=0.35 + 0.65 * s, gid=f"robot{k}")
    com = evaluate_com(model, table.matrix(Q_NAMES))
    ax.plot(com[:, 0], com[:, 1], ":", color="tab:red", lw=1.2, label="centre of mass", gid="com")
    for j, (c, s, x, y) in enumerate(contact_points(table)):
        ax.plot([x], [y], marker="v" if c == "F" else "^", ms=8, color="tab:red", mec="k",
                ls="none", gid="contact", label="toe contacts" if j == 0 else None)
        ax.annotate(f"{c}:{s}", (x, y), xytext=(4, 4), textcoords="offset points", fontsize=7)
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{n} frames, t = {times[0]:.3f} .. {times[-1]:.3f} s (F solid, R dashed)",
                 fontsize=9)
    ax.legend(fontsize=7, loc="upper right", framealpha=0.6)
    return fig
