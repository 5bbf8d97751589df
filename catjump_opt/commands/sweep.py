"""``catjump sweep SWEEP.toml --out DIR``: a design study (parameter sweep) of a jump problem.

Every point of the sweep is a jump solve, warm-started from the nearest solved point of the
same phase sequence.  Points run on Dask distributed: a LocalCluster started here (one worker
process per core, or ``--workers N``) or an existing cluster (``--scheduler ADDRESS``; the
output folder must then be on a file system the workers share).  ``--serial`` runs in this
process.  Rows stream into ``DIR/results.csv``; a re-run of the same command skips finished
points.  Exit status: 0 when every point has a result (converged or not), 1 when some point
raised an error or kept killing its worker (re-run to retry those), 2 for a bad config.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def _positive_int(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {n}")
    return n


def _run(args: argparse.Namespace) -> int:
    from catjump_opt.sweep.engine import run_sweep
    from catjump_opt.sweep.executor import make_executor
    from catjump_opt.sweep.solver import JumpPointSolver
    from catjump_opt.sweep.spec import load_sweep

    spec = load_sweep(args.sweep)
    out = Path(args.out)
    solver = JumpPointSolver(str((out / "runs").resolve()), plots=args.run_plots)
    executor = make_executor(scheduler=args.scheduler, workers=args.workers, serial=args.serial)
    print(f"sweep {spec.name}: {len(spec.points)} points "
          f"({len(spec.variants) or 1} variant(s)), out: {out}")
    with executor:
        print(f"executor: {executor.describe()}")
        report = run_sweep(spec, out, solve_point=solver, executor=executor,
                           warm=False if args.no_warm else None,
                           progress=not args.quiet, plot=not args.no_plot)
    it = report.iteration_summary()

    def mean(v: float | None) -> str:
        return "-" if v is None else f"{v:.1f}"

    print(f"solved {report.solved}, skipped (already done) {report.skipped}, "
          f"failed {report.failed} (errors {report.errors}) in {report.wall_time_s:.1f} s")
    print(f"iterations: warm-started points {it['warm_points']} (mean {mean(it['warm_mean'])}), "
          f"cold-started points {it['cold_points']} (mean {mean(it['cold_mean'])})")
    print(report.results)
    if report.figure is not None:
        print(report.figure)
    return 1 if report.errors else 0


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("sweep", help="parameter sweep (design study) on Dask",
                              description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("sweep", help="sweep config (TOML)")
    p.add_argument("--out", required=True, help="output folder (results.csv, runs/, figure)")
    p.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="Dask scheduler of an existing cluster, e.g. tcp://host:8786")
    p.add_argument("--workers", type=_positive_int, default=None,
                   help="local worker processes (default: one per core)")
    p.add_argument("--serial", action="store_true", help="no Dask: solve in this process")
    p.add_argument("--no-warm", action="store_true", help="cold-start every point")
    p.add_argument("--no-plot", action="store_true", help="skip feasibility_map.png")
    p.add_argument("--run-plots", action="store_true",
                   help="also write summary.png in every run folder (slow)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_run)
