"""Figures of the paper experiments (Fig. 7, 9-11, 13-14) as PNG files.

matplotlib is imported lazily inside each function with the Agg backend, so importing this
module costs nothing and never opens a window.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from catjump_opt.paper.air import AirResult
    from catjump_opt.paper.ilc import ILCExperimentResult
    from catjump_opt.paper.stance import StanceResult, StanceRun


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _stick(ax, pts: np.ndarray, alpha: float, color: str = "k") -> None:
    ax.plot(pts[:, 0], pts[:, 1], "-o", color=color, alpha=alpha, lw=1.5, ms=2.5)


def _stance_panel(ax, run: StanceRun, title: str, x_f_pts: np.ndarray | None) -> None:
    idx = np.linspace(0, len(run.t) - 1, 8).astype(int)
    for j, k in enumerate(idx):
        _stick(ax, run.points[k], 0.2 + 0.8 * j / (len(idx) - 1))
    if x_f_pts is not None:
        ax.plot(x_f_pts[:, 0], x_f_pts[:, 1], "--", color="tab:red", lw=1, label="x_f")
        ax.legend(loc="upper right", fontsize=7)
    ax.axhline(0.0, color="0.5", lw=0.8)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title, fontsize=9)


def plot_stance(res: StanceResult, out: Path) -> list[Path]:
    """``fig7_stance.png`` (stick figures a/b) and ``fig7_states.png`` (angles vs time)."""
    plt = _plt()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    model = res.config.model()
    xf_pts = model.points(np.asarray(res.config.x_f))
    fig, axes = plt.subplots(1, 2, figsize=(9, 4))
    _stance_panel(axes[0], res.uncontrolled, f"(a) without control (u = 0), "
                  f"t = 0..{res.uncontrolled.t[-1]:.2f} s", None)
    _stance_panel(axes[1], res.controlled, f"(b) with control, t = 0..{res.controlled.t[-1]:.2f} s",
                  xf_pts)
    fig.tight_layout()
    p1 = out / "fig7_stance.png"
    fig.savefig(p1, dpi=110)
    plt.close(fig)
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.5), sharey=True)
    names = ("psi_H1", "psi_H2", "psi_F2")
    for ax, run, title in ((axes[0], res.uncontrolled, "without control"),
                           (axes[1], res.controlled, "with control")):
        for i in range(3):
            line, = ax.plot(run.t, run.x[:, i], label=names[i])
            ax.axhline(res.config.x_f[i], ls=":", color=line.get_color())
        ax.set_xlabel("t [s]")
        ax.set_title(title, fontsize=9)
    axes[0].set_ylabel("angle [rad]")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    p2 = out / "fig7_states.png"
    fig.savefig(p2, dpi=110)
    plt.close(fig)
    return [p1, p2]


def _air_points(theta_b: float, psi_F: float, psi_H: float, com: np.ndarray,
                lengths: tuple[float, float, float]) -> np.ndarray:
    """Schematic hind toe, hip, shoulder, fore toe around the COM (drawing only)."""
    l_h, l_b, l_f = lengths
    e = lambda a: np.array([np.cos(a), np.sin(a)])  # noqa: E731
    mid = com
    hip = mid - 0.5 * l_b * e(theta_b)
    sh = mid + 0.5 * l_b * e(theta_b)
    toe_h = hip - l_h * e(theta_b - psi_H)
    toe_f = sh + l_f * e(theta_b + psi_F)
    return np.array([toe_h, hip, sh, toe_f])


def _air_motion(ax, t: np.ndarray, x: np.ndarray, com: np.ndarray, color: str,
                label: str) -> None:
    lengths = (0.287, 0.3, 0.287)  # Table 2 legs locked in the default posture
    idx = np.linspace(0, len(t) - 1, 7).astype(int)
    ax.plot(com[:, 0], com[:, 1], ":", color=color, lw=1)
    for j, k in enumerate(idx):
        pts = _air_points(x[k, 2], x[k, 0], x[k, 1], com[k], lengths)
        ax.plot(pts[:, 0], pts[:, 1], "-o", color=color, alpha=0.25 + 0.75 * j / 6, lw=1.5,
                ms=2.5, label=label if j == len(idx) - 1 else None)


def plot_air(res: AirResult, out: Path) -> list[Path]:
    """``fig9_air_motion.png``, ``fig10_body_angle.png``, ``fig11_xi.png``."""
    plt = _plt()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    run, cfg = res.run, res.config
    com = cfg.ballistic.com(run.t)
    fig, ax = plt.subplots(figsize=(5, 5))
    _air_motion(ax, run.t, run.x, com, "k", "LQ")
    ax.axhline(cfg.ballistic.y_land, color="0.6", lw=0.8, label="landing height")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m] (along the jump)")
    ax.set_ylabel("y [m]")
    ax.legend(fontsize=7)
    ax.set_title("Fig. 9: movement in the air (schematic link lengths)", fontsize=9)
    fig.tight_layout()
    p9 = out / "fig9_air_motion.png"
    fig.savefig(p9, dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(5, 3.2))
    ax.plot(run.t, run.x[:, 2], label="theta_b")
    ax.axhline(cfg.x_des[2], ls=":", color="tab:red", label="desired")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("theta_b [rad]")
    ax.legend(fontsize=7)
    ax.set_title("Fig. 10: body angle", fontsize=9)
    fig.tight_layout()
    p10 = out / "fig10_body_angle.png"
    fig.savefig(p10, dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(5, 3.2))
    for i, n in enumerate(("xi_F", "xi_H", "xi_theta")):
        ax.plot(run.t, run.xi[:, i], label=n)
    ax.axhline(0.0, color="0.6", lw=0.8)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("xi [rad]")
    ax.legend(fontsize=7)
    ax.set_title("Fig. 11: state xi (eq. 40)", fontsize=9)
    fig.tight_layout()
    p11 = out / "fig11_xi.png"
    fig.savefig(p11, dpi=110)
    plt.close(fig)
    return [p9, p10, p11]


def plot_ilc(res: ILCExperimentResult, out: Path) -> list[Path]:
    """``fig13_ilc_motion.png`` (first vs last trial) and ``fig14_criterion.png``."""
    plt = _plt()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cfg = res.config.air
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.5))
    for run, name, color in ((res.first, "trial 0 (no learning)", "tab:gray"),
                             (res.last, f"trial {res.criterion.size - 1}", "k")):
        axes[0].plot(run.t, run.x[:, 2], color=color, label=name)
        for i, ls in ((0, "--"), (1, ":")):
            axes[1].plot(run.t, run.xi[:, i], ls, color=color)
        axes[1].plot(run.t, run.xi[:, 2], "-", color=color, label=name)
    axes[0].axhline(cfg.x_des[2], ls=":", color="tab:red")
    axes[0].set_ylabel("theta_b [rad]")
    axes[1].set_ylabel("xi [rad] (-- F, : H, - theta)")
    for ax in axes:
        ax.set_xlabel("t [s]")
        ax.legend(fontsize=7)
    fig.suptitle("Fig. 13: jumping control in the air with learning", fontsize=9)
    fig.tight_layout()
    p13 = out / "fig13_ilc_motion.png"
    fig.savefig(p13, dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(5, 3.2))
    ax.plot(np.arange(res.criterion.size), res.criterion, "-o", ms=3)
    ax.set_xlabel("iteration")
    ax.set_ylabel("criterion J [rad² s]")
    ax.set_title(f"Fig. 14: criterion, reduction {100 * res.reduction:.0f} %", fontsize=9)
    fig.tight_layout()
    p14 = out / "fig14_criterion.png"
    fig.savefig(p14, dpi=110)
    plt.close(fig)
    return [p13, p14]
