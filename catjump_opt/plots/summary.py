"""``summary.png`` of a run folder: stick figures on top, phase-banded time series below.

Called by ``catjump solve`` (:func:`catjump_opt.jump.solve.write_run`) after each solve.  The
figure is drawn on a :class:`matplotlib.figure.Figure` that pyplot never sees (no backend is
switched, nothing is kept alive after the call) and written atomically.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from catjump_opt.errors import ConfigError
from catjump_opt.model.robot import Q_NAMES
from catjump_opt.plots.trajectory import (
    RunData,
    load_run,
    plot_contact_forces,
    plot_joint_angles,
    plot_snapshots,
    plot_torques,
)

#: Size of ``summary.png``: inches and dots per inch (1100 x 1300 pixels by default).
SUMMARY_FIGSIZE = (11.0, 13.0)
SUMMARY_DPI = 100


def summary_title(run: RunData) -> str:
    """``'<name>: <status> | objective <f> | <n> iterations'`` (or the simulation's name)."""
    s: Mapping[str, Any] = run.solver
    if not s:
        return f"{run.name}: no solver information (simulated or imported motion)"
    obj = s.get("objective")
    obj_s = f"{obj:.6g}" if isinstance(obj, (int, float)) else str(obj)
    ok = "success" if s.get("success") else "FAILED"
    return (f"{run.name}: {s.get('status', '?')} ({ok}) | objective {obj_s} | "
            f"{s.get('iterations', '?')} iterations")


def summary_figure(csv_path: str | Path, json_path: str | Path | None, png_path: str | Path,
                   n_frames: int = 8, dpi: int = SUMMARY_DPI,
                   figsize: tuple[float, float] = SUMMARY_FIGSIZE) -> Path:
    """Write the run summary PNG.

    Layout, top to bottom: stick-figure frames with floor, wall and roof
    (:func:`~catjump_opt.plots.trajectory.plot_snapshots`); joint angles [rad]; motor torques
    [N·m] with ``±tau_max``; toe contact forces [N] in each surface's normal/tangential axes.
    The time series share the time axis, phases are shaded bands, impacts dashed lines.  The
    title gives the solver status, objective and iteration count from ``solution.json``.

    Parameters
    ----------
    csv_path : path
        ``trajectory.csv`` (or ``simulation.csv``).
    json_path : path or None
        ``solution.json``; ``None`` / missing gives default environment, no solver line.
    png_path : path
        Output file; its pixel size is ``figsize * dpi`` exactly (no tight bounding box).
    n_frames : int
        Stick figures drawn, evenly spaced in time.

    Returns
    -------
    Path
        ``png_path``.

    Raises
    ------
    CatjumpError
        Unreadable or malformed input (the message names the file).  Non-finite coordinates
        (a diverged solve) do not raise: the stick-figure panel then names the affected
        columns and the time series are drawn as they are.
    """
    if isinstance(dpi, bool) or not isinstance(dpi, int) or dpi < 10:
        raise ConfigError("dpi", f"expected an integer >= 10, got {dpi!r}")
    run = load_run(csv_path, json_path, allow_nonfinite_q=True)
    from matplotlib.figure import Figure

    from catjump_opt.model.robot import build_robot_model

    # fixed margins (room for the legends on the right): a constrained layout costs ~1/3 more
    fig = Figure(figsize=figsize)
    gs = fig.add_gridspec(4, 1, height_ratios=(2.4, 1.0, 1.0, 1.0), left=0.08, right=0.88,
                          top=0.94, bottom=0.045, hspace=0.32)
    ax_stick = fig.add_subplot(gs[0])
    ax_q = fig.add_subplot(gs[1])
    ax_tau = fig.add_subplot(gs[2], sharex=ax_q)
    ax_f = fig.add_subplot(gs[3], sharex=ax_q)
    bad_q = [n for n in Q_NAMES if not np.all(np.isfinite(run.table[n]))]
    if bad_q:
        ax_stick.text(0.5, 0.5, f"non-finite coordinates ({', '.join(bad_q[:4])}"
                      f"{', ...' if len(bad_q) > 4 else ''}): no stick figures",
                      transform=ax_stick.transAxes, ha="center", va="center", color="tab:red")
        ax_stick.set_axis_off()
    else:
        model = build_robot_model(run.params, run.env)
        plot_snapshots(run.table, run.env, run.params, n_frames=n_frames, ax=ax_stick,
                       model=model)
    plot_joint_angles(run.table, run.phases, run.impacts, ax=ax_q)
    plot_torques(run.table, run.tau_max, run.phases, run.impacts, ax=ax_tau)
    plot_contact_forces(run.table, "surface", run.phases, run.impacts, ax=ax_f)
    for ax in (ax_q, ax_tau):
        ax.set_xlabel("")
    ax_q.set_title("joint angles (th_c1 absolute, th_c2..4 relative)", fontsize=9)
    ax_tau.set_title("motor torques" + (f" (limit ±{run.tau_max:g} N·m)"
                                         if run.tau_max is not None else ""), fontsize=9)
    ax_f.set_title("toe forces: n normal (away from the surface), t tangential", fontsize=9)
    fig.suptitle(summary_title(run), fontsize=11)
    png_path = Path(png_path)
    png_path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=png_path.parent, prefix=f".{png_path.stem}.", suffix=".png")
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=dpi, format="png")
        os.replace(tmp, png_path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return png_path
