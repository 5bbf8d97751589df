"""``catjump bench [CONFIG] [--quick] [--warm] [--scaling] [--baseline] [--codegen MODE]
[--compare-codegen] [--whole N] [--json FILE]``.

Speed benchmark of the jump trajectory optimisation (default ``problems/wall_roof_jump.toml``):
NLP size, build time, Ipopt iterations, cold-start wall time split into function evaluations
and Ipopt internals, peak memory, final violation; optionally the warm re-solve after moving
the roof up 0.02 m, the 1x/2x/4x mesh table, a straightforward baseline and the wall time of
the whole ``catjump solve`` command in fresh processes.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

#: Default config, relative to the working directory or the repository.
DEFAULT_CONFIG = "problems/wall_roof_jump.toml"


def _default_config() -> str:
    here = Path(DEFAULT_CONFIG)
    if here.exists():
        return str(here)
    repo = Path(__file__).resolve().parents[2] / DEFAULT_CONFIG
    return str(repo)


def _factors(text: str) -> tuple[int, ...]:
    try:
        out = tuple(int(t) for t in text.split(","))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected integers like 1,2,4, got {text!r}") from exc
    if not out or any(k < 1 for k in out):
        raise argparse.ArgumentTypeError(f"factors must be >= 1, got {text!r}")
    return out


def _run(args: argparse.Namespace) -> int:
    from catjump_opt.bench import format_report, run_bench
    from catjump_opt.io import write_json

    ipopt = {}
    if args.max_iter is not None:
        ipopt["max_iter"] = args.max_iter
    rep = run_bench(args.config or _default_config(), quick=args.quick, warm=args.warm,
                    scaling=args.scaling, baseline=args.baseline, factors=args.factors,
                    refine=not args.no_refine, coarse=not args.no_coarse,
                    ipopt=ipopt, codegen=args.codegen,
                    compare_codegen=args.compare_codegen, whole=args.whole,
                    log=lambda m: print(f"[bench] {m}", file=sys.stderr, flush=True))
    sys.stdout.write(format_report(rep))
    if args.json:
        write_json(Path(args.json), rep.to_dict())
        print(f"figures written to {args.json}")
    return 0 if rep.cold.success else 1


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("bench", help="speed benchmark of the jump optimisation",
                              description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("config", nargs="?", default=None,
                   help=f"problem config (default {DEFAULT_CONFIG})")
    p.add_argument("--quick", action="store_true",
                   help="divide every phase's intervals by 4 (at least 2)")
    p.add_argument("--warm", action="store_true",
                   help="also re-solve warm after moving the roof up 0.02 m")
    p.add_argument("--scaling", action="store_true",
                   help="also solve with the intervals multiplied (see --factors)")
    p.add_argument("--factors", type=_factors, default=(1, 2, 4),
                   help="interval multipliers of --scaling (default 1,2,4)")
    p.add_argument("--no-refine", action="store_true",
                   help="--scaling: skip the refined meshes started from the 1x solution")
    p.add_argument("--no-coarse", action="store_true",
                   help="--scaling: skip the refined meshes solved with coarse_start = k")
    p.add_argument("--baseline", action="store_true",
                   help="also solve the straightforward variant (Opti, MX, trapezoidal)")
    p.add_argument("--max-iter", type=int, default=None, help="Ipopt max_iter for every solve")
    p.add_argument("--codegen", choices=("off", "auto", "on"), default=None,
                   help="compiled C per-interval derivatives for every solve (default "
                        "$CATJUMP_CODEGEN, else auto: use the libraries already cached; on: "
                        "compile what is missing, ~15 s once)")
    p.add_argument("--compare-codegen", action="store_true",
                   help="also solve the cold start with SX and with compiled derivatives "
                        "side by side (compiles what the cache lacks first)")
    p.add_argument("--whole", type=int, default=0, metavar="N",
                   help="also time the whole `catjump solve CONFIG --no-plots --quiet` N times "
                        "in fresh processes, after one untimed run (min / median / max)")
    p.add_argument("--json", default=None, metavar="FILE", help="write the figures as JSON")
    p.set_defaults(func=_run)
