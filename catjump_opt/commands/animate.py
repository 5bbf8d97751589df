"""``catjump animate RUN_DIR [--out FILE.gif] [--fps 25] [--speed 1.0]``: GIF of a motion.

Animates ``RUN_DIR/trajectory.csv`` (with ``solution.json``) or ``RUN_DIR/simulation.csv``
and writes ``RUN_DIR/motion.gif`` unless ``--out`` says otherwise.  Exit status 0 on success,
1 for a missing folder or a bad CSV/JSON, 2 for bad option values.
"""

from __future__ import annotations

import argparse


def _run(args: argparse.Namespace) -> int:
    from catjump_opt.plots.animate import animate_run

    out = animate_run(args.run_dir, out=args.out, fps=args.fps, speed=args.speed,
                      source=args.source, dpi=args.dpi)
    print(out)
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("animate", help="write a GIF of a run folder's motion",
                              description=__doc__)
    p.add_argument("run_dir", metavar="RUN_DIR", help="run folder (trajectory.csv or "
                   "simulation.csv)")
    p.add_argument("--out", default=None, help="output GIF (default RUN_DIR/motion.gif)")
    p.add_argument("--fps", type=float, default=25.0, help="frames per second (default 25)")
    p.add_argument("--speed", type=float, default=1.0,
                   help="playback speed relative to real time (default 1.0; 0.25 = slow motion)")
    p.add_argument("--source", choices=("auto", "trajectory", "simulation"), default="auto",
                   help="which CSV to animate (default: trajectory.csv if present)")
    p.add_argument("--dpi", type=int, default=80, help="resolution; the GIF is 6x5 in (default "
                   "80 dpi = 480x400 px)")
    p.set_defaults(func=_run)
