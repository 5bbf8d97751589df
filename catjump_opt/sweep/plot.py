"""``feasibility_map.png``: where the sweep converged, and at what effort (matplotlib, Agg).

* two or more numeric scalar parameters: one panel per variant over the first two, converged
  points as dots coloured by the objective (one colour scale for all panels), failed points
  as black crosses;
* one numeric scalar parameter: objective against the parameter, one line per variant,
  failed points as crosses along the bottom edge.

Imported only by the sweep engine at the end of a run (never by core modules).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from catjump_opt.sweep.spec import SweepSpec


def _scalar_axes(spec: SweepSpec) -> list[str]:
    return [a.path for a in spec.axes
            if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in a.values)]


def _objective_label(spec: SweepSpec) -> str:
    kind = spec.base.get("problem", {}).get("objective", "effort")
    return "effort ∫τ² dt [N²·m²·s]" if kind == "effort" else f"objective ({kind})"


def feasibility_map(spec: SweepSpec, rows: Sequence[Mapping[str, Any]],
                    path: str | Path) -> Path | None:
    """Draw the map of ``rows`` into ``path``; None (nothing written) if no numeric axis."""
    fig = draw_feasibility(spec, rows)
    if fig is None:
        return None
    import matplotlib.pyplot as plt

    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def draw_feasibility(spec: SweepSpec, rows: Sequence[Mapping[str, Any]]):
    """The figure of :func:`feasibility_map` (a ``matplotlib.figure.Figure``), or None."""
    axes = _scalar_axes(spec)
    if not axes or not rows:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    variants = [v.name for v in spec.variants] or [""]
    label = _objective_label(spec)
    ok = [r for r in rows if r.get("success") and r.get("objective") is not None]
    if len(axes) >= 2:
        xk, yk = axes[0], axes[1]
        fig, panels = plt.subplots(1, len(variants), figsize=(4.8 * len(variants), 4.2),
                                   squeeze=False, constrained_layout=True)
        vals = [r["objective"] for r in ok]
        vmin, vmax = (min(vals), max(vals)) if vals else (0.0, 1.0)
        sc = None
        for ax, var in zip(panels[0], variants, strict=True):
            mine = [r for r in rows if (r.get("variant") or "") == var]
            good = [r for r in mine if r in ok]
            bad = [r for r in mine if r not in ok]
            if good:
                sc = ax.scatter([r[xk] for r in good], [r[yk] for r in good],
                                c=[r["objective"] for r in good], vmin=vmin, vmax=vmax,
                                cmap="viridis", s=60, edgecolors="k", label="converged")
            if bad:
                ax.scatter([r[xk] for r in bad], [r[yk] for r in bad], marker="x", c="k",
                           s=60, label="failed / infeasible")
            ax.set_xlabel(xk)
            ax.set_ylabel(yk)
            ax.set_title(var or spec.name)
            ax.legend(fontsize=8, loc="best")
        if sc is not None:
            fig.colorbar(sc, ax=panels[0].tolist(), label=label)
        if len(axes) > 2:
            fig.suptitle(f"projection on {xk}, {yk} (also varied: {', '.join(axes[2:])})",
                         fontsize=9)
    else:
        xk = axes[0]
        fig, ax = plt.subplots(figsize=(6.4, 4.2), constrained_layout=True)
        for var in variants:
            mine = sorted((r for r in rows if (r.get("variant") or "") == var), key=lambda r: r[xk])
            good = [r for r in mine if r in ok]
            bad = [r for r in mine if r not in ok]
            name = var or spec.name
            line = ax.plot([r[xk] for r in good], [r["objective"] for r in good], "o-",
                           label=f"{name}: converged")[0]
            if bad:
                ax.plot([r[xk] for r in bad], [0.02] * len(bad), "x", ms=9, mew=2,
                        color=line.get_color(), transform=ax.get_xaxis_transform(),
                        label=f"{name}: failed / infeasible")
        ax.set_xlabel(xk)
        ax.set_ylabel(label)
        ax.set_title(f"{spec.name}: effort and feasibility")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    return fig
