"""Seeded Monte Carlo of tracking runs through a pluggable executor.

An executor is any object with ``map_unordered(fn, items)`` yielding, per item, either the
value ``fn(item)`` or an outcome object with ``item``, ``value`` and ``error`` attributes
(e.g. ``catjump_opt.sweep.executor.SerialExecutor`` / ``DaskExecutor``).  The default is a
plain serial loop in this process.  Tasks are plain frozen dataclasses and the worker function
is module-level, so a process-based executor can pickle them; each worker reloads the run
folder.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from typing import Any

from catjump_opt.control.tvlqr import TVLQRWeights, design_tvlqr
from catjump_opt.track.plant import PlantSpec
from catjump_opt.track.reference import load_reference
from catjump_opt.track.runner import RunSettings, run_tracking


class SerialLoop:
    """The default executor: one item after the other, errors re-raised."""

    def map_unordered(self, fn: Callable[[Any], Any], items: Iterable[Any]) -> Iterator[Any]:
        for item in items:
            yield fn(item)


@dataclass(frozen=True)
class MonteCarloTask:
    """One seeded run (picklable)."""

    run_dir: str
    controller: str
    plant: PlantSpec
    weights: TVLQRWeights = field(default_factory=TVLQRWeights)
    settings: RunSettings = field(default_factory=RunSettings)
    start_phase: str | None = None


def run_task(task: MonteCarloTask) -> dict[str, Any]:
    """Load the reference, design the gains (if needed) and run: the metrics as a dict."""
    ref = load_reference(task.run_dir, task.settings.control_dt, task.start_phase)
    policy = design_tvlqr(ref, task.weights) if task.controller in ("tvlqr", "ilc") else None
    return run_tracking(ref, task.controller, task.plant, policy, task.settings).metrics.to_dict()


def monte_carlo(tasks: list, fn: Callable[[Any], dict] = run_task, executor=None
                ) -> tuple[list[dict[str, Any]], float]:
    """Run ``fn`` over ``tasks``; returns (metrics sorted by seed, success rate).

    Failed items (an exception in a worker) count as not landed and carry ``error``.
    """
    executor = executor or SerialLoop()
    out = []
    for r in executor.map_unordered(fn, tasks):
        if hasattr(r, "item") and hasattr(r, "error"):
            if r.error is not None:
                out.append({"seed": getattr(r.item.plant, "seed", None), "landed": False,
                            "error": repr(r.error)})
                continue
            r = r.value
        out.append(r)
    out.sort(key=lambda d: (d.get("seed") is None, d.get("seed")))
    rate = sum(bool(d.get("landed")) for d in out) / max(len(out), 1)
    return out, rate
