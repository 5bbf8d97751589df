"""A tracking session: one reference, its TVLQR gains, and the runs made against it."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

from catjump_opt.control.trial_ilc import ILCHistory, ILCOptions, run_ilc
from catjump_opt.control.tvlqr import TVLQRPolicy, TVLQRWeights, design_tvlqr
from catjump_opt.track.montecarlo import MonteCarloTask, monte_carlo, run_task
from catjump_opt.track.plant import PlantSpec
from catjump_opt.track.reference import Reference, load_reference
from catjump_opt.track.results import write_simulation_csv
from catjump_opt.track.runner import (
    RunSettings,
    TrackRun,
    make_simulator,
    run_tracking,
    tracking_criterion,
)


@dataclass(frozen=True)
class TrackSession:
    """Reference + gains + settings (immutable; runs are returned, not stored).

    Build with :meth:`load`.
    """

    reference: Reference
    policy: TVLQRPolicy
    weights: TVLQRWeights
    settings: RunSettings = field(default_factory=RunSettings)
    start_phase: str | None = None

    @classmethod
    def load(cls, run_dir: str | Path, weights: TVLQRWeights | None = None,
             settings: RunSettings | None = None,
             start_phase: str | None = None) -> TrackSession:
        """Read the run folder (from ``start_phase`` on) and design the TVLQR gains."""
        settings = settings or RunSettings()
        weights = weights or TVLQRWeights()
        ref = load_reference(run_dir, settings.control_dt, start_phase)
        return cls(ref, design_tvlqr(ref, weights), weights, settings, start_phase)

    def run(self, controller: str, plant: PlantSpec, reference: Reference | None = None,
            simulator=None) -> TrackRun:
        """One run (``reference`` overrides the feed-forward, e.g. an ILC trial)."""
        return run_tracking(reference or self.reference, controller, plant, self.policy,
                            self.settings, simulator)

    def ilc(self, plant: PlantSpec, options: ILCOptions | None = None
            ) -> tuple[ILCHistory, TrackRun]:
        """TVLQR + trial-to-trial learning on one plant; returns the history and the last run."""
        simulator = make_simulator(self.reference, plant, self.settings)
        last: list[TrackRun] = []

        def trial(ref: Reference):
            r = self.run("ilc", plant, ref, simulator)
            last[:] = [r]
            pe = r.controller.phase_errors()
            return tracking_criterion(pe), pe, r.metrics.to_dict()

        hist = run_ilc(self.reference, trial, options)
        return hist, last[0]

    def monte_carlo(self, controller: str, plant: PlantSpec, seeds: Iterable[int],
                    executor=None) -> tuple[list[dict], float]:
        """Seeded runs (``plant`` with each seed) through ``executor`` (serial by default)."""
        tasks = [MonteCarloTask(self.reference.run_dir, controller, plant.with_seed(s),
                                self.weights, self.settings, self.start_phase) for s in seeds]
        if executor is None:
            def fn(task: MonteCarloTask) -> dict:
                return self.run(task.controller, task.plant).metrics.to_dict()
            return monte_carlo(tasks, fn)
        return monte_carlo(tasks, run_task, executor)

    def write_simulation(self, path: str | Path, run: TrackRun) -> Path:
        return write_simulation_csv(path, run.result, run.hybrid)
