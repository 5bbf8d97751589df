"""``catjump track RUN_DIR --controller open-loop|tvlqr|ilc --out DIR``: follow a solved jump.

Writes ``simulation.csv`` (one run: the nominal seed's run, or the last ILC trial),
``tracking.json`` (metrics per run, ILC criterion per trial, Monte Carlo success rate) and
``tracking.png`` (reference against simulation; ``ilc_criterion.png`` for ILC).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path


def register(sub) -> None:
    p = sub.add_parser("track", help="follow a solved jump in the hybrid simulator",
                       description="Simulate a solved run under open-loop, TVLQR or TVLQR+ILC "
                                   "control, with mass mismatch, disturbances and noise.")
    p.add_argument("run_dir", help="run folder written by `catjump solve`")
    p.add_argument("--controller", default="tvlqr",
                   choices=("open-loop", "feedforward", "tvlqr", "ilc"))
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--mass-error", type=float, default=0.0,
                   help="link masses scaled by seeded factors within ±this (e.g. 0.1)")
    p.add_argument("--disturbance", type=float, default=0.0, metavar="BOUND",
                   help="bound of seeded piecewise-constant disturbance torques [N·m]")
    p.add_argument("--noise", type=float, default=0.0, metavar="STD",
                   help="sensor noise std on positions [m, rad] (velocities ×10)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--start-phase", default=None,
                   help="follow the jump from this phase on (its first reference state)")
    p.add_argument("--trials", type=int, default=10, help="ILC trials")
    p.add_argument("--runs", type=int, default=1, help="Monte Carlo runs (seeds seed..)")
    p.add_argument("--q-pos", type=float, default=None, help="TVLQR position weight")
    p.add_argument("--q-vel", type=float, default=None, help="TVLQR velocity weight")
    p.add_argument("--r", type=float, default=None, help="TVLQR torque weight")
    p.add_argument("--ilc-gain", type=float, default=0.5)
    p.add_argument("--executor", choices=("serial", "dask"), default="serial",
                   help="Monte Carlo executor (dask needs catjump_opt.sweep and distributed)")
    p.add_argument("--workers", type=int, default=None)
    p.add_argument("--robustness", type=int, default=0, metavar="N",
                   help="robustness table: N seeds x open-loop/tvlqr/tvlqr+ilc x --levels")
    p.add_argument("--levels", default="0.05:0.25,0.1:0.5",
                   help="mass_error:disturbance pairs for --robustness (comma separated)")
    p.add_argument("--python-controller", action="store_true",
                   help="run the Python controllers (OpenLoopController / PhaseTracker) instead "
                        "of the compiled laws the simulator batches (same trajectories, ~10-30x "
                        "slower)")
    jit = p.add_mutually_exclusive_group()
    jit.add_argument("--jit", dest="jit", action="store_true", default=None,
                     help="compile steps and laws with gcc (default for a single run / ILC)")
    jit.add_argument("--no-jit", dest="jit", action="store_false",
                     help="no gcc compilation (default with --runs > 1 or --robustness: every "
                          "seed is a new plant to compile)")
    p.add_argument("--integrator", choices=("rosw", "rk4", "cvodes"), default="rosw",
                   help="rosw: Rosenbrock-W, linearly implicit in the joint friction, 1 ms steps "
                        "(default, fast); rk4: classical RK4, 0.5 ms steps (the previous "
                        "default); cvodes: BDF with 1e-11 tolerances (reference, slow)")
    p.add_argument("--max-step", type=float, default=None, metavar="S",
                   help="integration step = controller period [s] (default: 1 ms for rosw and "
                        "cvodes, 0.5 ms for rk4)")
    p.add_argument("--substeps", type=int, default=None, metavar="N",
                   help="fixed integrator sub-steps per step (the controller is held over the "
                        "step); default for rosw: adaptive (one sub-step per 1 ms, refined where "
                        "the embedded position-error estimate exceeds 1e-4), 1 otherwise")
    p.add_argument("--sliding", action="store_true",
                   help="Coulomb sliding contacts in the plant (a toe whose no-slip force or "
                        "impulse leaves the friction cone slides); default: the paper's "
                        "no-slip contacts")
    p.add_argument("--tracker", action="append", default=[], metavar="KEY=VALUE",
                   help="a tracker option (TrackerOptions field), repeatable, e.g. "
                        "early_liftoff=0.05, cone_fraction=0.8, clearance_margin=none, "
                        "feedback=false; units as in TrackerOptions (s, N, m, m/s², 1/s)")
    p.add_argument("--no-plots", action="store_true")
    p.set_defaults(func=run)


def tracker_options(items):
    """``TrackerOptions`` from ``KEY=VALUE`` strings (``--tracker``): ``none`` is ``None``,
    ``true``/``false`` for the boolean ``feedback``, numbers otherwise; an unknown key or a
    value that is not a number names itself in the error."""
    import dataclasses

    from catjump_opt.errors import ConfigError
    from catjump_opt.track.controller import TrackerOptions

    fields = {f.name: f for f in dataclasses.fields(TrackerOptions)}
    kw: dict = {}
    for item in items:
        key, sep, text = item.partition("=")
        key, text = key.strip().replace("-", "_"), text.strip()
        if not sep or key not in fields:
            raise ConfigError("--tracker", f"expected KEY=VALUE with KEY one of "
                                           f"{', '.join(fields)}; got {item!r}")
        if text.lower() == "none":
            value = None
        elif key == "feedback":
            if text.lower() not in ("true", "false"):
                raise ConfigError(f"--tracker {key}", f"expected true or false, got {text!r}")
            value = text.lower() == "true"
        else:
            try:
                value = float(text)
            except ValueError:
                raise ConfigError(f"--tracker {key}",
                                  f"expected a number or none, got {text!r}") from None
        kw[key] = value
    return TrackerOptions(**kw)


def _executor(args):
    if args.executor == "serial":
        return None
    try:
        from catjump_opt.sweep.executor import make_executor
    except ImportError as e:
        from catjump_opt.errors import ConfigError

        raise ConfigError("--executor", f"dask executor unavailable: {e}") from None
    return make_executor(workers=args.workers)


def _levels(text: str) -> list[tuple[float, float]]:
    from catjump_opt.errors import ConfigError

    try:
        pairs = [tuple(float(v) for v in part.split(":")) for part in text.split(",")]
    except ValueError:
        raise ConfigError("--levels", f"expected 'mass:dist,mass:dist', got {text!r}") from None
    if not pairs or any(len(p) != 2 for p in pairs):
        raise ConfigError("--levels", f"expected 'mass:dist,mass:dist', got {text!r}")
    return pairs  # type: ignore[return-value]


def _robustness(args, session, out: Path, t0: float) -> int:
    from catjump_opt.control.trial_ilc import ILCOptions
    from catjump_opt.io import write_json
    from catjump_opt.track.robustness import markdown_table, robustness_table

    rows = robustness_table(session, _levels(args.levels),
                            range(args.seed, args.seed + args.robustness),
                            ILCOptions(gain=args.ilc_gain, trials=args.trials),
                            noise=args.noise, progress=print)
    table = markdown_table(rows)
    write_json(out / "robustness.json", {"run_dir": str(args.run_dir),
                                         "start_phase": args.start_phase, "rows": rows,
                                         "wall_time_s": time.perf_counter() - t0})
    (out / "robustness.md").write_text(table + "\n")
    print(table)
    return 0


def run(args) -> int:
    import dataclasses

    from catjump_opt.control.trial_ilc import ILCOptions
    from catjump_opt.control.tvlqr import TVLQRWeights
    from catjump_opt.errors import ConfigError
    from catjump_opt.io import write_json
    from catjump_opt.track.plant import PlantSpec
    from catjump_opt.track.runner import RunSettings
    from catjump_opt.track.session import TrackSession

    if args.runs < 1:
        raise ConfigError("--runs", f"must be >= 1, got {args.runs}")
    if args.controller == "ilc" and args.runs > 1:
        raise ConfigError("--runs", "ILC learns on one plant; use --runs with open-loop/tvlqr")
    w = {k: v for k, v in (("q_pos", args.q_pos), ("q_vel", args.q_vel), ("r", args.r))
         if v is not None}
    weights = TVLQRWeights(**w) if w else TVLQRWeights()
    plant = PlantSpec(mass_error=args.mass_error, disturbance=args.disturbance,
                      noise=args.noise, seed=args.seed)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    jit = args.jit if args.jit is not None else (args.runs == 1 and not args.robustness)
    if args.substeps is not None and args.substeps < 1:
        raise ConfigError("--substeps", f"must be >= 1, got {args.substeps}")
    settings = RunSettings(jit=bool(jit), compiled=not args.python_controller,
                           integrator=args.integrator, max_step=args.max_step,
                           substeps=args.substeps, sliding=args.sliding,
                           tracker=tracker_options(args.tracker))
    session = TrackSession.load(args.run_dir, weights, settings, start_phase=args.start_phase)
    if args.robustness:
        return _robustness(args, session, out, t0)
    report: dict = {"run_dir": str(args.run_dir), "controller": args.controller,
                    "start_phase": args.start_phase, "compiled": settings.compiled,
                    "jit": settings.jit, "integrator": settings.integrator,
                    "step_s": settings.step, "substeps": settings.n_substeps,
                    "integrator_tol": settings.tol, "sliding": settings.sliding,
                    "plant": plant.__dict__, "weights": weights.__dict__,
                    "tracker": dataclasses.asdict(settings.tracker)}
    if args.controller == "ilc":
        hist, last = session.ilc(plant, ILCOptions(gain=args.ilc_gain, trials=args.trials))
        report["criterion"] = hist.criterion
        report["runs"] = [m for m in hist.trials]
        report["criterion_ratio"] = hist.criterion[-1] / hist.criterion[0]
        sim_run = last
    else:
        first = session.run(args.controller, plant)
        runs = [first.metrics.to_dict()]
        if args.runs > 1:
            seeds = range(args.seed + 1, args.seed + args.runs)
            ex = _executor(args)
            if ex is not None and hasattr(ex, "__enter__"):
                with ex as opened:
                    more, _ = session.monte_carlo(args.controller, plant, seeds, opened)
            else:
                more, _ = session.monte_carlo(args.controller, plant, seeds, ex)
            runs += more
        report["runs"] = runs
        report["success_rate"] = sum(bool(r.get("landed")) for r in runs) / len(runs)
        report["success_rate_at_end"] = sum(bool(r.get("landed_at_end")) for r in runs) / len(runs)
        sim_run = first
    report["realtime_factor"] = sim_run.metrics.realtime_factor
    report["wall_time_s"] = time.perf_counter() - t0
    if sim_run.result is not None:
        session.write_simulation(out / "simulation.csv", sim_run)
    write_json(out / "tracking.json", report)
    if not args.no_plots and sim_run.result is not None:
        from catjump_opt.track.plots import plot_criterion, plot_tracking

        offset = 0.0
        if args.start_phase:
            from catjump_opt.io import read_json

            phases = read_json(Path(args.run_dir) / "solution.json")["phases"]
            offset = float(next(p["t_start"] for p in phases if p["name"] == args.start_phase))
        plot_tracking(args.run_dir, out / "simulation.csv", session.reference.env,
                      out / "tracking.png", title=f"{args.controller}, seed {args.seed}",
                      t_offset=offset)
        if args.controller == "ilc":
            plot_criterion(report["criterion"], out / "ilc_criterion.png")
    m = sim_run.metrics
    kind = "python" if args.python_controller else "compiled" + (", jit" if jit else "")
    print(f"catjump track {args.run_dir}: {args.controller} ({kind}), landed={m.landed}, "
          f"landing error={m.landing_error_m}, saturation={m.saturation_fraction:.3f}")
    print(f"simulated {m.t_reached:.4f} s in {m.wall_time_s * 1e3:.1f} ms: realtime factor "
          f"x{m.realtime_factor:.1f} (CPU time: x{m.cpu_realtime_factor:.1f}; build/compile "
          f"{m.build_time_s:.1f} s, not counted)"
          + (f"; failed: {m.error}" if m.error else ""))
    if "success_rate" in report and args.runs > 1:
        print(f"success rate {report['success_rate']:.3f} over {args.runs} runs")
    if "criterion" in report:
        print("criterion per trial: " + ", ".join(f"{c:.3g}" for c in report["criterion"]))
    print(f"wrote {out}/tracking.json" + ("" if sim_run.result is None else ", simulation.csv"),
          file=sys.stdout)
    return 0
