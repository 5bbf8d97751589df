"""Figures of tracking runs (matplotlib imported lazily, Agg backend)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from catjump_opt.io import read_trajectory_csv
from catjump_opt.model.robot import Q_NAMES


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_tracking(run_dir: str | Path, sim_csv: str | Path, env, out: str | Path,
                  title: str = "", t_offset: float = 0.0) -> Path:
    """Reference (``trajectory.csv``) against simulated motion (``simulation.csv``).

    Left: toe paths in the plane with the floor and the wall-and-roof block; right: the six
    motorised joint angles against time [rad] (simulation times shifted by ``t_offset`` [s],
    the reference start time of the first tracked phase).
    """
    plt = _plt()
    ref = read_trajectory_csv(Path(run_dir) / "trajectory.csv")
    sim = read_trajectory_csv(sim_csv)
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(11, 4.5))
    x0, x1 = env.wall_x - 0.3, 0.4
    ax0.fill([x0, env.wall_x, env.wall_x, x0], [env.floor_y, env.floor_y, env.roof_y, env.roof_y],
             color="0.85", label="block")
    ax0.axhline(env.floor_y, color="k", lw=0.8)
    for chain, col in (("F", "C0"), ("R", "C3")):
        ax0.plot(ref[f"x_{chain}"], ref[f"y_{chain}"], "--", color=col, label=f"{chain} toe ref")
        ax0.plot(sim[f"x_{chain}"], sim[f"y_{chain}"], "-", color=col, label=f"{chain} toe sim")
    ax0.set_aspect("equal")
    ax0.set_xlim(x0, x1)
    ax0.set_ylim(env.floor_y - 0.05, env.roof_y + 0.35)
    ax0.set_xlabel("x [m]")
    ax0.set_ylabel("y [m]")
    ax0.legend(fontsize=7, loc="upper right")
    joints = [n for n in Q_NAMES if n[-1] in "234" and n.startswith("th_")]
    for j, name in enumerate(joints):
        ax1.plot(ref["t"], ref[name], "--", color=f"C{j}")
        ax1.plot(sim["t"] + t_offset, sim[name], "-", color=f"C{j}", label=name)
    ax1.set_xlabel("t [s]")
    ax1.set_ylabel("joint angle [rad] (dashed: reference)")
    ax1.legend(fontsize=7, ncol=2)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    out = Path(out)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def plot_criterion(criterion: list[float], out: str | Path) -> Path:
    """ILC: tracking criterion against the trial number (log scale)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5, 3.5))
    ax.semilogy(np.arange(1, len(criterion) + 1), criterion, "o-")
    ax.set_xlabel("trial")
    ax.set_ylabel("tracking criterion [rad²]")
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    out = Path(out)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
