"""The ``tacguide`` console script.

Each subcommand lives in its own module under ``service.commands`` and exposes
``register(subparsers)``, which adds its parser and sets ``func(args) -> int``.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# Module names under service.commands, in the order --help lists them.
COMMANDS = ("demo", "report", "run", "fly", "sitl", "plan", "corridor", "publish_map", "status",
            "bench")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="tacguide",
        description="Tactical guidance for quadrotors: fast MPC, convex corridors, a cover-seeking "
        "planner, and a simulated PX4-like vehicle.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMANDS:
        importlib.import_module(f"service.commands.{name}").register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
