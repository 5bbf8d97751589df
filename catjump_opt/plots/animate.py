"""GIF animation of a run folder's motion (``catjump animate``).

Frames are evenly spaced in time over the whole motion (all phases): ``n + 1`` instants from
the first to the last time with ``n = round(duration * fps / speed)``, so the GIF plays the
motion at ``speed`` times real time (``speed = 0.25``: four times slower).  The robot at a
frame time comes from :func:`~catjump_opt.plots.trajectory.sample_q` (linear interpolation of
``q`` between CSV rows; at an impact's repeated time the post-impact row).  Each frame shows the
floor, the wall-and-roof block, the centre-of-mass path (faint), the stick figure, the current
phase with its contacts, and the time.

The figure is a pyplot-free :class:`matplotlib.figure.Figure` on an Agg canvas, animated with
``matplotlib.animation.FuncAnimation`` and written by the ``pillow`` writer (GIF frame
durations are whole centiseconds, so e.g. 30 fps plays at 1/0.03 s).
"""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from catjump_opt.errors import CatjumpError, ConfigError
from catjump_opt.model.robot import Q_NAMES
from catjump_opt.plots.trajectory import (
    RunData,
    draw_environment,
    draw_robot,
    evaluate_com,
    evaluate_points,
    load_run,
    motion_extent,
    sample_q,
    stick_polylines,
)

#: CSV files looked for in a run folder, in order of preference (``source='auto'``).
RUN_CSVS = {"trajectory": "trajectory.csv", "simulation": "simulation.csv"}
#: Default GIF name inside the run folder.
DEFAULT_GIF = "motion.gif"


def _positive(v: Any, name: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
        raise ConfigError(name, f"expected a finite number > 0, got {v!r}")
    return float(v)


def find_run_files(run_dir: str | Path, source: str = "auto") -> tuple[Path, Path | None]:
    """The motion CSV and the ``solution.json`` (or ``None``) of a run folder.

    Parameters
    ----------
    source : {'auto', 'trajectory', 'simulation'}
        ``'auto'`` takes ``trajectory.csv`` if present, else ``simulation.csv``.

    Raises
    ------
    CatjumpError
        The folder or the requested CSV does not exist (the message names the path).
    """
    run_dir = Path(run_dir)
    if source not in ("auto", *RUN_CSVS):
        raise ConfigError("source", f"expected 'auto', 'trajectory' or 'simulation', got "
                          f"{source!r}")
    if not run_dir.is_dir():
        raise CatjumpError(f"{run_dir}: run folder not found" if not run_dir.exists()
                           else f"{run_dir}: not a folder")
    names = list(RUN_CSVS.values()) if source == "auto" else [RUN_CSVS[source]]
    for n in names:
        if (run_dir / n).is_file():
            js = run_dir / "solution.json"
            return run_dir / n, (js if js.is_file() else None)
    raise CatjumpError(f"{run_dir}: no {' or '.join(names)} in this run folder")


def frame_times(t_start: float, t_end: float, fps: float = 25.0, speed: float = 1.0
                ) -> np.ndarray:
    """Frame instants [s] of the motion, evenly spaced from ``t_start`` to ``t_end``.

    ``n + 1`` frames with ``n = max(1, round((t_end - t_start) * fps / speed))``; spacing
    ``(t_end - t_start) / n`` ≈ ``speed / fps``.  A motion of zero duration gives one frame.
    """
    fps = _positive(fps, "fps")
    speed = _positive(speed, "speed")
    t_start, t_end = float(t_start), float(t_end)
    if not (math.isfinite(t_start) and math.isfinite(t_end)) or t_end < t_start:
        raise ConfigError("t_end", f"expected finite t_start <= t_end, got {t_start}, {t_end}")
    duration = t_end - t_start
    if duration == 0.0:
        return np.array([t_start])
    n = max(1, int(round(duration * fps / speed)))
    return t_start + duration * np.arange(n + 1) / n


@dataclass(frozen=True)
class MotionAnimation:
    """A built, not yet written animation.

    Attributes
    ----------
    figure : matplotlib Figure
    animation : matplotlib.animation.FuncAnimation
    times : ndarray, shape (n_frames,)
        Motion time of each frame [s].
    q : ndarray, shape (n_frames, 12)
        Coordinates drawn in each frame.
    phases : tuple of str
        Phase of each frame.
    fps : float
    draw : callable
        ``draw(k)`` puts frame ``k`` on the figure (the animation's frame function).
    """

    figure: Any
    animation: Any
    times: np.ndarray
    q: np.ndarray
    phases: tuple[str, ...]
    fps: float
    draw: Callable[[int], tuple]


def build_animation(run: RunData, fps: float = 25.0, speed: float = 1.0, dpi: int = 80,
                    figsize: tuple[float, float] = (6.0, 5.0)) -> MotionAnimation:
    """The ``FuncAnimation`` of ``run`` (see the module docstring for what a frame shows).

    The stick figure's lines have gids ``robot-F`` and ``robot-R``; after ``draw(k)`` (the
    animation's frame function) their data are the model's points of frame ``k``.
    """
    from matplotlib.animation import FuncAnimation
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from catjump_opt.model.robot import build_robot_model

    fps = _positive(fps, "fps")
    t = run.table["t"]
    times = frame_times(float(t[0]), float(t[-1]), fps, speed)
    q, rows = sample_q(run.table, times)
    phase_of = tuple(run.table.phase[i] for i in rows)
    contact_of = {p.name: p.contact for p in run.phases}
    model = build_robot_model(run.params, run.env)
    pts = evaluate_points(model, q)
    all_q = run.table.matrix(Q_NAMES)
    xlim, ylim = motion_extent(np.concatenate([pts, evaluate_points(model, all_q)]), run.env)

    class _OffscreenCanvas(FigureCanvasAgg):
        """Agg canvas whose ``draw_idle`` does nothing: each frame is drawn once, by the writer."""

        def draw_idle(self, *args, **kwargs) -> None:
            return None

    fig = Figure(figsize=figsize, dpi=dpi, layout="constrained")
    _OffscreenCanvas(fig)
    ax = fig.add_subplot()
    draw_environment(ax, run.env, xlim, ylim)
    com = evaluate_com(model, all_q)
    ax.plot(com[:, 0], com[:, 1], ":", color="tab:red", lw=1.0, alpha=0.5, gid="com")
    line_f, line_r = draw_robot(ax, pts[0], color="k", lw=2.0, gid="robot")
    label = ax.text(0.02, 0.98, "", transform=ax.transAxes, ha="left", va="top", fontsize=9,
                    family="monospace", gid="label",
                    bbox={"facecolor": "white", "alpha": 0.8, "lw": 0})
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{run.name}  (x{speed:g} speed)", fontsize=9)

    def draw(k: int):
        for line, c in ((line_f, "F"), (line_r, "R")):
            p = stick_polylines(pts[k])[c]
            line.set_data(p[0], p[1])
        ph = phase_of[k]
        label.set_text(f"t = {times[k]:.3f} s\n{ph} ({contact_of.get(ph, '')})")
        return line_f, line_r, label

    draw(0)
    fig.canvas.draw()  # lay out once (the label is the widest frame content), then freeze
    fig.set_layout_engine("none")
    anim = FuncAnimation(fig, draw, frames=len(times), interval=1000.0 / fps, blit=False,
                         repeat=False, cache_frame_data=False)
    return MotionAnimation(fig, anim, times, q, phase_of, fps, draw)


def animate_run(run_dir: str | Path, out: str | Path | None = None, fps: float = 25.0,
                speed: float = 1.0, source: str = "auto", dpi: int = 80) -> Path:
    """Write the GIF of a run folder's motion.

    Parameters
    ----------
    run_dir : path
        A folder with ``trajectory.csv`` (and ``solution.json``) or ``simulation.csv``.
    out : path, optional
        Output GIF; default ``run_dir/motion.gif``.
    fps : float
        GIF frames per second.
    speed : float
        Playback speed relative to real time.
    source : {'auto', 'trajectory', 'simulation'}
        Which CSV to animate (see :func:`find_run_files`).
    dpi : int
        The GIF is ``6 x 5`` inches at ``dpi`` (480 x 400 pixels by default).

    Returns
    -------
    Path
        The GIF written.

    Raises
    ------
    CatjumpError
        Missing folder or CSV, malformed CSV or JSON; :class:`ConfigError` for a bad
        ``fps``/``speed``/``source``.
    """
    from matplotlib.animation import PillowWriter

    _positive(fps, "fps")
    _positive(speed, "speed")
    if isinstance(dpi, bool) or not isinstance(dpi, int) or dpi < 10:
        raise ConfigError("dpi", f"expected an integer >= 10, got {dpi!r}")
    csv_path, json_path = find_run_files(run_dir, source)
    # a simulation's impacts are its own, not the optimised ones of solution.json
    run = load_run(csv_path, json_path, events_from_json=csv_path.name == "trajectory.csv")
    out = Path(out) if out is not None else Path(run_dir) / DEFAULT_GIF
    if out.suffix.lower() != ".gif":
        raise ConfigError("out", f"expected a .gif file name, got {str(out)!r}")
    out.parent.mkdir(parents=True, exist_ok=True)
    built = build_animation(run, fps, speed, dpi)
    fd, tmp = tempfile.mkstemp(dir=out.parent, prefix=f".{out.stem}.", suffix=".gif")
    os.close(fd)
    try:
        built.animation.save(tmp, writer=PillowWriter(fps=fps), dpi=dpi)
        os.replace(tmp, out)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return out
