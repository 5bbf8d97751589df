"""``catjump paper stance|air|ilc --out DIR``: reproduce the paper's section 3.2-3.3 figures.

Each experiment writes its time series as CSV (column names carry units), its figures as PNG
and a ``results.json`` summary into ``DIR``.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def _run(args: argparse.Namespace) -> int:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    if args.experiment == "stance":
        from catjump_opt.paper.stance import StanceExperiment, run_stance, write_stance

        res = run_stance(StanceExperiment())
        written += write_stance(res, out)
        plot = "plot_stance"
    elif args.experiment == "air":
        from catjump_opt.paper.air import AirExperiment, run_air, write_air

        res = run_air(AirExperiment(momentum=args.momentum))
        written += write_air(res, out)
        plot = "plot_air"
    else:
        from catjump_opt.paper.air import AirExperiment
        from catjump_opt.paper.ilc import ILCExperiment, run_ilc_experiment, write_ilc

        cfg = ILCExperiment(air=AirExperiment(momentum=args.momentum),
                            iterations=args.iterations, seed=args.seed, channel=args.channel)
        res = run_ilc_experiment(cfg)
        written += write_ilc(res, out)
        plot = "plot_ilc"
    if not args.no_plots:
        from catjump_opt.plots import paper as plots

        written += getattr(plots, plot)(res, out)
    for p in written:
        print(p)
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "paper", help="reproduce Fig. 7 (stance), 9-11 (air) or 13-14 (ilc) of the paper",
        description=__doc__)
    p.add_argument("experiment", choices=("stance", "air", "ilc"))
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.add_argument("--momentum", choices=("feasible", "paper"), default="feasible",
                   help="air/ilc: angular momentum L* (default) or the printed L0 = -0.4")
    p.add_argument("--iterations", type=int, default=15, help="ilc: learning updates")
    p.add_argument("--seed", type=int, default=0, help="ilc: disturbance seed")
    p.add_argument("--channel", choices=("input", "state"), default="input",
                   help="ilc: disturbance on the leg velocities (default) or on xi-dot")
    p.set_defaults(func=_run)
