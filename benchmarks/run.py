"""Run every benchmark module (``benchmarks/bench_*.py``) in turn.

Usage: ``python -m benchmarks.run [NAME ...] [--OPTION ...]``; options after the names go to
each named benchmark (e.g. ``python -m benchmarks.run fmpc --quick``). A dash in a name
stands for the module's underscore (``cover-study`` runs ``bench_cover_study``).

Each module exposes ``main(argv) -> int``; results go to ``benchmarks/results/`` as JSON and PNG.
"""

from __future__ import annotations

import importlib
import pkgutil
import sys
import time

import benchmarks


def available() -> list[str]:
    return sorted(
        m.name[len("bench_") :]
        for m in pkgutil.iter_modules(benchmarks.__path__)
        if m.name.startswith("bench_")
    )


def run(names: list[str], options: list[str] | None = None) -> int:
    status = 0
    for name in (n.replace("-", "_") for n in names):  # cover-study -> bench_cover_study
        if name not in available():
            print(f"benchmarks: no benchmark {name!r}; available: {available()}", file=sys.stderr)
            return 2
        print(f"=== bench {name} ===", flush=True)
        t0 = time.perf_counter()
        module = importlib.import_module(f"benchmarks.bench_{name}")
        rc = int(module.main(list(options or [])) or 0)
        print(f"=== bench {name}: exit {rc}, {time.perf_counter() - t0:.1f} s ===", flush=True)
        status = status or rc
    return status


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    split = next((i for i, a in enumerate(argv) if a.startswith("-")), len(argv))
    names, options = argv[:split], argv[split:]
    return run(names or available(), options)


if __name__ == "__main__":
    sys.exit(main())
