"""A tracking session: one reference, its TVLQR gains, and the runs made against it."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field, replace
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
    _laws: dict = field(default_factory=dict, compare=False, repr=False)

    @classmethod
    def load(cls, run_dir: str | Path, weights: TVLQRWeights | None = None,
             settings: RunSettings | None = None,
             start_phase: str | None = None) -> TrackSession:
        """Read the run folder (from ``start_phase`` on) and design the TVLQR gains."""
        settings = settings or RunSettings()
        weights = weights or TVLQRWeights()
        ref = load_reference(run_dir, settings.control_dt, start_phase)
        return cls(ref, design_tvlqr(ref, weights), weights, settings, start_phase)

    def laws(self, controller: str, reference: Reference | None = None):
        """Compiled laws of ``controller`` for the session's reference (built once) or for a
        reference with another feed-forward (``reference``; reuses the compiled cores)."""
        if not self.settings.compiled:
            return None
        from catjump_opt.track.compiled import build_tracker_laws, open_loop_law

        s = self.settings
        if controller == "open-loop":
            if reference is not None:
                return open_loop_law(reference)
            if "open-loop" not in self._laws:
                self._laws["open-loop"] = open_loop_law(self.reference, s.jit)
            return self._laws["open-loop"]
        policy = None if controller == "feedforward" else self.policy
        key = "feedforward" if policy is None else "tvlqr"
        if reference is None:
            if key not in self._laws:
                self._laws[key] = build_tracker_laws(self.reference, policy, s.tracker, s.jit)
            return self._laws[key]
        ckey = key + ":cores"
        if ckey not in self._laws:
            self._laws[ckey] = build_tracker_laws(self.reference, policy, s.tracker, s.jit,
                                                  jit_tables=False).cores
        return build_tracker_laws(reference, policy, s.tracker, s.jit,
                                  cores=self._laws[ckey])

    def run(self, controller: str, plant: PlantSpec, reference: Reference | None = None,
            simulator=None) -> TrackRun:
        """One run (``reference`` overrides the feed-forward, e.g. an ILC trial)."""
        return run_tracking(reference or self.reference, controller, plant, self.policy,
                            self.settings, simulator, laws=self.laws(controller, reference))

    def without_warm_run(self) -> TrackSession:
        """This session with ``RunSettings.warm_run`` off (the same results, no untimed warm
        run or warm-up; sharing the compiled laws already built)."""
        return replace(self, settings=replace(self.settings, warm_run=False))

    def ilc(self, plant: PlantSpec, options: ILCOptions | None = None, simulator=None
            ) -> tuple[ILCHistory, TrackRun]:
        """TVLQR + trial-to-trial learning on one plant; returns the history and the last run.

        The trials share one simulator of ``plant`` (``simulator``, from :func:`make_simulator`
        of this plant, or built here) and skip the untimed warm run (``RunSettings.warm_run``:
        the same results; from the second trial on the compiled pieces are warm anyway).
        """
        simulator = simulator or make_simulator(self.reference, plant, self.settings)
        fast = self.without_warm_run()
        last: list[TrackRun] = []

        def trial(ref: Reference):
            r = fast.run("ilc", plant, ref, simulator)
            last[:] = [r]
            pe = r.controller.phase_errors()
            return tracking_criterion(pe), pe, r.metrics.to_dict()

        hist = run_ilc(self.reference, trial, options)
        return hist, last[0]

    def monte_carlo(self, controller: str, plant: PlantSpec, seeds: Iterable[int],
                    executor=None) -> tuple[list[dict], float]:
        """Seeded runs (``plant`` with each seed) through ``executor`` (serial by default)."""
        fast = self.without_warm_run()  # each seed is a new plant
        tasks = [MonteCarloTask(self.reference.run_dir, controller, plant.with_seed(s),
                                self.weights, fast.settings, self.start_phase) for s in seeds]
        if executor is None:
            def fn(task: MonteCarloTask) -> dict:
                return fast.run(task.controller, task.plant).metrics.to_dict()
            return monte_carlo(tasks, fn)
        return monte_carlo(tasks, run_task, executor)

    def write_simulation(self, path: str | Path, run: TrackRun) -> Path:
        return write_simulation_csv(path, run.result, run.hybrid)
