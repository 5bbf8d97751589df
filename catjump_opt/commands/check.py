"""``catjump check RUN_DIR``: re-verify an exported trajectory from its files alone."""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("check", help="audit a run folder (equations of motion, constraints)",
                       description="Re-verify trajectory.csv + solution.json: equations of "
                                   "motion at the knots, body and contact constraints, forces, "
                                   "friction, penetration and limits.")
    p.add_argument("run_dir", help="run folder written by catjump solve")
    p.add_argument("--csv", default="trajectory.csv", help="trajectory file inside RUN_DIR")
    p.set_defaults(func=run)


def run(args) -> int:
    from catjump_opt.check import check_run

    rep = check_run(args.run_dir, csv_name=args.csv)
    print(rep.format())
    return 0 if rep.passed else 1
