"""Robustness table: landing success of open loop, TVLQR and TVLQR + ILC at several levels.

For every level ``(mass_error, disturbance)`` and seed ``s`` the same seeded plant is run
under each controller; TVLQR + ILC learns over ``ilc.trials`` trials on that plant and is
judged on its last trial.  Run from ``catjump track RUN --robustness N`` (long: not a test).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from catjump_opt.control.trial_ilc import ILCOptions
from catjump_opt.track.plant import PlantSpec
from catjump_opt.track.runner import make_simulator


def robustness_table(session, levels: Sequence[tuple[float, float]], seeds: Sequence[int],
                     ilc: ILCOptions | None = None, noise: float = 0.0,
                     progress: Callable[[str], None] | None = None) -> list[dict[str, Any]]:
    """Rows ``{mass_error, disturbance, controller, runs, success_rate, landing_error_*}``."""
    ilc = ilc or ILCOptions(trials=5)
    fast = session.without_warm_run()
    rows = []
    for mass_error, dist in levels:
        per: dict[str, list[dict]] = {"open-loop": [], "tvlqr": [], "tvlqr+ilc": []}
        for s in seeds:
            plant = PlantSpec(mass_error=mass_error, disturbance=dist, noise=noise, seed=int(s))
            # one plant per seed, built once for the three controllers; no untimed warm runs
            sim = make_simulator(session.reference, plant, fast.settings)
            per["open-loop"].append(fast.run("open-loop", plant, simulator=sim).metrics.to_dict())
            per["tvlqr"].append(fast.run("tvlqr", plant, simulator=sim).metrics.to_dict())
            hist, last = fast.ilc(plant, ilc, simulator=sim)
            m = last.metrics.to_dict()
            m["criterion"] = hist.criterion
            per["tvlqr+ilc"].append(m)
            if progress:
                progress(f"level ({mass_error}, {dist}) seed {s}: "
                         + ", ".join(f"{k}={'L' if v[-1]['landed'] else '-'}"
                                     for k, v in per.items()))
        for name, runs in per.items():
            errs = [r["landing_error_m"] for r in runs if r["landing_error_m"] is not None]
            rows.append({
                "mass_error": mass_error, "disturbance": dist, "controller": name,
                "runs": len(runs),
                "success_rate": sum(bool(r["landed"]) for r in runs) / max(len(runs), 1),
                "success_rate_at_end": sum(bool(r["landed_at_end"]) for r in runs)
                / max(len(runs), 1),
                "landing_error_median_m": float(np.median(errs)) if errs else None,
                "landing_error_max_m": float(np.max(errs)) if errs else None,
                "rms_tracking_error_median": float(np.median(
                    [np.sqrt(np.mean([v**2 for v in r["rms_tracking_error"].values()
                                      if v is not None])) for r in runs
                     if any(v is not None for v in r["rms_tracking_error"].values())]
                    or [np.nan])),
                "failures": sorted({r["final_mode"] or "error" for r in runs
                                    if not r["landed"]}),
            })
            if name == "tvlqr+ilc":
                crit = [np.asarray(r["criterion"]) for r in runs]
                rows[-1]["ilc_criterion_ratio_median"] = float(np.median(
                    [c[-1] / c[0] for c in crit]))
                halved = [int(np.argmax(c <= 0.5 * c[0])) + 1 if np.any(c <= 0.5 * c[0])
                          else None for c in crit]
                rows[-1]["ilc_halved_share"] = sum(h is not None for h in halved) / len(crit)
                rows[-1]["ilc_halved_at_trial_median"] = (
                    float(np.median([h for h in halved if h is not None]))
                    if any(h is not None for h in halved) else None)
    return rows


def markdown_table(rows: list[dict[str, Any]]) -> str:
    """The rows as a markdown table."""
    lines = ["| mass error | disturbance [N·m] | controller | runs | landed | landed (strict, "
             "at the end) | median landing error [mm] | median RMS tracking error [rad] |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        le = r["landing_error_median_m"]
        lines.append(f"| ±{100 * r['mass_error']:.0f} % | {r['disturbance']:g} | "
                     f"{r['controller']} | {r['runs']} | {100 * r['success_rate']:.0f} % | "
                     f"{100 * r['success_rate_at_end']:.0f} % | "
                     f"{'-' if le is None else f'{1000 * le:.2f}'} | "
                     f"{r['rms_tracking_error_median']:.4f} |")
    return "\n".join(lines)
