"""``catjump check RUN_DIR``: re-verify an exported trajectory from its files alone."""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("check", help="audit a run folder (equations of motion, constraints)",
                       description="Re-verify trajectory.csv + solution.json: equations of "
                                   "motion at the knots, body and contact constraints, forces, "
                                   "friction, penetration and limits.")
    p.add_argument("run_dir", help="run folder written by catjump solve")
    p.add_argument("--csv", default="trajectory.csv", help="trajectory file inside RUN_DIR")
    p.add_argument("--max-defect", type=float, default=None, metavar="TOL",
                   help="fail if re-integrating between knots drifts by more than TOL "
                        "[rad, m] (default: report only)")
    p.set_defaults(func=run)


def run(args) -> int:
    from catjump_opt.check import check_run

    tol = None if args.max_defect is None else {"resolution": args.max_defect}
    rep = check_run(args.run_dir, csv_name=args.csv, tolerances=tol)
    print(rep.format())
    return 0 if rep.passed else 1
