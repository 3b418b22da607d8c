"""``tacguide bench [NAME ...]``: run the benchmarks (all of them by default)."""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser(
        "bench",
        help="run benchmarks side by side and write benchmarks/results/",
        description="Run benchmarks (fmpc, sitl, corridor, planner); all by default.",
    )
    p.add_argument("names", nargs="*", metavar="NAME", help="benchmark names; default: all")
    p.set_defaults(func=_run)


def _run(args) -> int:
    from benchmarks.run import available, run

    return run(args.names or available())
