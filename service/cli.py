"""The ``tacguide`` console script.

Each subcommand lives in its own module under ``service.commands`` and exposes
``register(subparsers)``, which adds its parser and sets ``func(args) -> int``.
``tacguide NAME ...`` imports only NAME's module (why: some modules import heavy stacks at
the top, and a one-shot command should not pay for its neighbours); ``--help`` and anything
unrecognised build the full parser.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

# Module names under service.commands, in the order --help lists them.
COMMANDS = ("demo", "report", "run", "fly", "sitl", "plan", "tune", "corridor", "publish_map",
            "status", "observers", "zenoh_router", "bench", "warm")
# One-shot commands that leave through os._exit when run as the console script (argv None):
# tearing down numba's and scipy's modules at interpreter exit costs 0.25-0.5 s, and these
# commands hold nothing that needs it (their files are closed before they return).
FAST_EXIT = ("plan", "corridor")


def _module(command: str) -> str | None:
    """The module under service.commands that registers ``command`` (None: not a command)."""
    name = command.replace("-", "_")  # publish-map lives in publish_map.py
    return name if name in COMMANDS and "_" not in command else None


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The parser with every command, or with only the module ``only`` registered."""
    parser = argparse.ArgumentParser(
        prog="tacguide",
        description="Tactical guidance for quadrotors: fast MPC, convex corridors, a cover-seeking "
        "planner, and a simulated PX4-like vehicle.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMANDS if only is None else (only,):
        importlib.import_module(f"service.commands.{name}").register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    from_console = argv is None
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(_module(argv[0]) if argv else None)
    args = parser.parse_args(argv)
    try:
        rc = int(args.func(args) or 0)
    except KeyboardInterrupt:
        return 130
    if from_console and args.command in FAST_EXIT:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(rc)
    return rc


if __name__ == "__main__":
    sys.exit(main())
