"""One-shot commands as users meet them: wall time of a whole ``tacguide`` process, cold and warm.

    python -m benchmarks.run startup     (or: python -m benchmarks.bench_startup [--quick]
                                          [--tree PATH] [--base PATH] [--out FILE])

Commands (the shipped L-wall scene): ``--help``, ``plan --goal-name hidden``, the same with one
``--observer``, ``corridor --position 6.8,3.8,-1``, ``sitl --help``, ``run --help``, ``warm``
(every kernel of the daemon and the SITL: ~105 s cold here); each run as
``python -m service.cli ...`` in a fresh process with ``PYTHONPATH`` = the tree under test
(``--tree``: another checkout). ``--base PATH`` (a base commit exported with ``git archive``)
is measured the same way, run by run alternating with the tree, each with its own numba
cache, so that both see the same machine; the JSON then holds both and the ratio tree / base.
  cold      a fresh, empty ``NUMBA_CACHE_DIR`` per run: every kernel compiles
  warm      one shared ``NUMBA_CACHE_DIR`` per tree, filled by one untimed run first
  first_output_s  start -> the first line on stdout or stderr (the compile notice on a cold
            cache): "no command silent for more than a second" (the worst run)
  silent_s  the longest stretch without a line (start -> first line, between lines, last
            line -> exit); one notice line stands for the whole compilation
  cpu_s     user + system CPU time of the process (wait4): on a loaded machine it moves far
            less than the wall time, so A/B differences show in it first
  anchor    ``python -c pass`` and ``python -c "import numpy"``, timed in the same run,
            interleaved with the commands, so that a loaded machine shows in the anchor too
  imports   ``python -X importtime -c "import M"``: the cumulative import time of M
Medians over the repeats (cold 3, warm 5; --quick: 1 and 3). Writes
benchmarks/results/startup.json and startup.png.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
REPO = Path(__file__).resolve().parent.parent
COMMANDS = {
    "help": ["--help"],
    "plan": ["plan", "--world", "lwall_cage", "--goal-name", "hidden"],
    "plan_observer": ["plan", "--world", "lwall_cage", "--goal-name", "hidden", "--observer",
                      "7,1,-1.5"],
    "corridor": ["corridor", "--world", "lwall_cage", "--position", "6.8,3.8,-1"],
    "sitl_help": ["sitl", "--help"],
    "run_help": ["run", "--help"],
    "warm": ["warm"],  # what a first flight needs compiled (the demo runs it first)
}
ANCHORS = {"python_pass": ["-c", "pass"], "import_numpy": ["-c", "import numpy"]}
MODULES = (
    "numpy",
    "numba",
    "scipy.ndimage",
    "scipy.spatial",
    "guidance.obstacle_map",
    "guidance.planner.plan",
    "guidance.corridor.generate",
    "service.commands.plan",
    "service.commands.corridor",
    "matplotlib.pyplot",
    "cvxpy",
)
TIMEOUT = 600.0  # s, per process (a cold plan compiles for ~20 s on a busy machine)


def _env(tree: Path, cache: str) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree), NUMBA_CACHE_DIR=cache)
    env.pop("PYTHONSTARTUP", None)
    return env


def timed_run(args: list[str], tree: Path, cache: str) -> dict:
    """Wall time of one process and its longest silence (s); stdout and stderr read apart."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        [sys.executable, *args],
        cwd=tree,
        env=_env(tree, cache),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    stamps: list[float] = []
    lock = threading.Lock()

    def read(stream) -> None:
        for _ in iter(stream.readline, b""):
            with lock:
                stamps.append(time.perf_counter())

    readers = [threading.Thread(target=read, args=(s,), daemon=True) for s in (proc.stdout,
                                                                               proc.stderr)]
    for r in readers:
        r.start()
    killer = threading.Timer(TIMEOUT, proc.kill)
    killer.start()
    _, status, usage = os.wait4(proc.pid, 0)  # wait4: the child's own CPU time too
    killer.cancel()
    t1 = time.perf_counter()
    rc = proc.returncode = os.waitstatus_to_exitcode(status)
    for r in readers:
        r.join(timeout=5.0)
    marks = np.array([t0, *sorted(stamps), t1])
    return {"wall_s": t1 - t0, "cpu_s": usage.ru_utime + usage.ru_stime,
            "first_output_s": float(marks[1] - t0), "silent_s": float(np.max(np.diff(marks))),
            "rc": rc}  # fmt: skip


def _median(runs: list[dict]) -> dict:
    return {
        "wall_s": float(np.median([r["wall_s"] for r in runs])),
        "cpu_s": float(np.median([r["cpu_s"] for r in runs])),
        "first_output_s": float(np.max([r["first_output_s"] for r in runs])),
        "silent_s": float(np.max([r["silent_s"] for r in runs])),
        "runs_s": [round(r["wall_s"], 3) for r in runs],
        "ok": all(r["rc"] == 0 for r in runs),
    }


def import_time(module: str, tree: Path, cache: str, repeats: int) -> float | None:
    """Median cumulative import time of ``module`` (s), None when it is not installed."""
    out = []
    for _ in range(repeats):
        res = subprocess.run(
            [sys.executable, "-X", "importtime", "-c", f"import {module}"],
            cwd=tree, env=_env(tree, cache), capture_output=True, text=True, timeout=TIMEOUT,
        )  # fmt: skip
        if res.returncode != 0:
            return None
        rows = [ln.split("|") for ln in res.stderr.splitlines() if ln.startswith("import time:")]
        cum = [int(r[1]) for r in rows if r[2].strip() == module]
        out.append(cum[-1] * 1e-6)
    return float(np.median(out))


def measure(trees: dict[str, Path], cold_n: int, warm_n: int) -> dict:
    """Every command on every tree (name -> path), the trees alternating run by run."""
    anchors: dict[str, list] = {k: [] for k in ANCHORS}
    results: dict[str, dict] = {name: {} for name in trees}
    first = next(iter(trees.values()))
    with tempfile.TemporaryDirectory(prefix="bench_startup_") as tmp:
        warm_cache = {name: str(Path(tmp) / f"warm_{name}") for name in trees}
        for cmd_name, cmd in COMMANDS.items():
            args = ["-m", "service.cli", *cmd]
            runs = {name: {"cold": [], "warm": []} for name in trees}
            for i in range(cold_n):
                for name, tree in trees.items():
                    cache = str(Path(tmp) / f"cold_{name}_{cmd_name}_{i}")
                    runs[name]["cold"].append(timed_run(args, tree, cache))
                for k, a in ANCHORS.items():
                    anchors[k].append(timed_run(a, first, warm_cache[next(iter(trees))]))
            for name, tree in trees.items():
                timed_run(args, tree, warm_cache[name])  # fills the warm cache
            for _ in range(warm_n):
                for name, tree in trees.items():
                    runs[name]["warm"].append(timed_run(args, tree, warm_cache[name]))
                for k, a in ANCHORS.items():
                    anchors[k].append(timed_run(a, first, warm_cache[next(iter(trees))]))
            for name in trees:
                r = results[name][cmd_name] = {
                    "command": "tacguide " + " ".join(cmd),
                    "cold": _median(runs[name]["cold"]),
                    "warm": _median(runs[name]["warm"]),
                }
                print(
                    f"{name:5s} {cmd_name:14s} warm {r['warm']['wall_s']:6.2f} s (cpu "
                    f"{r['warm']['cpu_s']:.2f} s)   cold "
                    f"{r['cold']['wall_s']:6.2f} s (first line after "
                    f"{r['cold']['first_output_s']:.2f} s)",
                    flush=True,
                )
        imports = {m: import_time(m, first, warm_cache[next(iter(trees))], 3) for m in MODULES}
    anchor = {k: float(np.median([r["wall_s"] for r in v])) for k, v in anchors.items()}
    anchor.update({f"{k}_cpu": float(np.median([r["cpu_s"] for r in v]))
                   for k, v in anchors.items()})  # fmt: skip
    for k, v in anchor.items():
        print(f"anchor {k}: {v:.3f} s", flush=True)
    for m, v in imports.items():
        print(f"import {m:28s} " + ("not installed" if v is None else f"{v:.3f} s"), flush=True)
    report = {"tree": str(first), "commands": results[next(iter(trees))], "anchor": anchor,
              "imports_s": imports, "load_average": list(os.getloadavg()),
              "cpus": os.cpu_count()}  # fmt: skip
    if "base" in trees:
        report["base"] = {"tree": str(trees["base"]), "commands": results["base"]}
        for key in ("wall_s", "cpu_s"):
            report[f"ratio_warm_{key}"] = {
                c: results["tree"][c]["warm"][key] / results["base"][c]["warm"][key]
                for c in COMMANDS
            }
        for c, v in report["ratio_warm_wall_s"].items():
            print(f"tree / base, warm {c:14s} wall {v:.2f}, cpu "
                  f"{report['ratio_warm_cpu_s'][c]:.2f}", flush=True)
    return report


def plot(report: dict, path: Path) -> None:
    from service.draw import pyplot

    plt = pyplot()
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(12, 4.8))
    names = list(report["commands"])
    x = np.arange(len(names))
    warm = [report["commands"][n]["warm"]["wall_s"] for n in names]
    cold = [report["commands"][n]["cold"]["wall_s"] for n in names]
    ax.bar(x - 0.2, warm, 0.4, label="warm numba cache", color="tab:blue")
    ax.bar(x + 0.2, cold, 0.4, label="cold (fresh NUMBA_CACHE_DIR)", color="tab:orange")
    if "base" in report:  # the base tree's medians as outlines over the bars
        base = report["base"]["commands"]
        for dx, kind in ((-0.2, "warm"), (0.2, "cold")):
            ax.bar(x + dx, [base[n][kind]["wall_s"] for n in names], 0.4, fill=False,
                   edgecolor="k", ls="--", label=f"base tree, {kind}" if dx < 0 else None)
    ax.axhline(report["anchor"]["python_pass"], color="k", lw=1, label="anchor: python -c pass")
    ax.axhline(report["anchor"]["import_numpy"], color="0.5", lw=1, ls="--",
               label="anchor: python -c 'import numpy'")  # fmt: skip
    ax.axhline(1.0, color="tab:red", lw=0.8, ls=":", label="goal: 1 s warm")
    ax.set(xticks=x, xticklabels=names, ylabel="wall time (s, median)", yscale="log",
           title="tacguide one-shot commands, whole process")  # fmt: skip
    ax.legend(fontsize=7)
    mods = [m for m, v in report["imports_s"].items() if v is not None]
    bx.barh(np.arange(len(mods)), [report["imports_s"][m] for m in mods], color="tab:green")
    bx.set(yticks=np.arange(len(mods)), yticklabels=mods, xlabel="cumulative import time (s)",
           title="import time of the heaviest modules (-X importtime)")  # fmt: skip
    bx.invert_yaxis()
    la = report["load_average"][0]
    fig.suptitle(f"{report['tree']} (load average {la:.1f} on {report['cpus']} cores)",
                 fontsize=9)  # fmt: skip
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="bench_startup", description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="1 cold and 3 warm runs per command")
    ap.add_argument("--tree", default=str(REPO), help="source tree to measure (default: this)")
    ap.add_argument("--base", help="a base tree measured alternately with --tree (A/B)")
    ap.add_argument("--out", default=str(RESULTS / "startup.json"), help="JSON to write")
    args = ap.parse_args(argv)
    trees = {"tree": Path(args.tree).resolve()}
    if args.base:
        trees["base"] = Path(args.base).resolve()
    report = measure(trees, 1 if args.quick else 3, 3 if args.quick else 5)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=1))
    plot(report, out.with_suffix(".png"))
    print(f"wrote {out} and {out.with_suffix('.png')}")
    runs = {**report["commands"], **{f"base {n}": r for n, r in
                                     report.get("base", {}).get("commands", {}).items()}}
    bad = [n for n, r in runs.items() if not (r["cold"]["ok"] and r["warm"]["ok"])]
    if bad:
        print(f"bench_startup: commands failed: {bad}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
