"""The ``catjump`` command line: a thin layer over the library API.

Each sub-command lives in ``catjump_opt.commands.<name>`` and exposes
``register(subparsers)``, which adds its parser and sets ``func(args) -> int``.
Exit status: 0 success, 1 a failed solve or check, 2 a bad config or bad arguments.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from catjump_opt import __version__
from catjump_opt.errors import CatjumpError, ConfigError

#: Sub-command modules, in the order ``catjump --help`` lists them.
COMMANDS = ("solve", "check", "bench", "simulate", "paper", "track", "animate", "sweep")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="catjump",
        description="Trajectory optimisation and control of the Suh & Yamakita jumping cat robot.",
    )
    parser.add_argument("--version", action="version", version=f"catjump_opt {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        try:
            module = importlib.import_module(f"catjump_opt.commands.{name}")
        except ModuleNotFoundError as e:
            if e.name == f"catjump_opt.commands.{name}":
                continue  # command not shipped in this build
            raise
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    try:
        return int(args.func(args) or 0)
    except ConfigError as e:
        print(f"catjump: config error: {e}", file=sys.stderr)
        return 2
    except CatjumpError as e:
        print(f"catjump: error: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
