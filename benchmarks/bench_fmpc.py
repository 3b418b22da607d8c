"""FastMPC against general QP solvers, closed loop, side by side: ``python -m benchmarks.run fmpc``.

For each horizon T (10, 20, 30, 50), ``steps`` = 200 closed-loop steps in all, split over
``problems`` = 2 random quadrotor problems (``random_quadrotor_problem``, n = 12, m = 4, 26
half-spaces a stage), each flown by every solver on the same problem; the plant is the
prediction model. Half-way through each run the reference jumps from the problem's goal back
to the start position: a waypoint switch, so each run meets two transients with active limits
(the second one is where a fixed-budget solver lags).

Solvers (the issue's table by default, ``--solvers all`` for every one): FastMPC (default kappa
and iterations), DAQP (condensed once, ``daqp.Model`` kept warm: ``update`` + ``solve``), HPIPM
through CasADi's structured OCP interface (``reference_hpipm``; left out with a note when
casadi or its hpipm plugin is missing), OSQP warm-started (eps 1e-3; 1e-4 on request), Clarabel
(``update`` of the data), PIQP (sparse, ``update``), and the exact MPC (Clarabel, eps 1e-10,
flown once) whose closed-loop cost is the reference.

The process is pinned to one core (``os.sched_setaffinity``) so that every solver meets the
same core; the table printed at the end is T | FastMPC median | DAQP | HPIPM | OSQP 1e-3 |
DAQP / FastMPC, with FastMPC's tail and iterations beside it.

Times are per solve, the minimum over ``repeats`` identical runs of the same step (the loop
is deterministic, so a repeat replays the same solves; the minimum drops spikes from other
processes on this shared machine, while a slow step of the algorithm itself recurs in every
repeat and stays). FastMPC's own ``solve_time`` (everything inside ``solve``); for the QP
solvers the backend's own work only, its data update (or setup) and solve (building the QP
from the problem and the adapter's conversions, DAQP's condensing included, are not counted,
which favours them; see guidance.fmpc.reference_mpc). The first solve of each run is a cold
start and reported apart (``first_ms``), not in the distribution. Closed-loop cost: sum over
the run of (x - x_ref)'Q(x - x_ref) + (u - u_ref)'R(u - u_ref), relative to the exact MPC's.
``tick`` is the median with our adapter's conversions added (``ExactMPC.last_tick_time``: all
but building the QP; for FastMPC the same as its solve time).

Targets at T = 30 for FastMPC: median <= 0.4 ms, max <= 1.5 ms, cost within 1e-3, T50/T10 <= 6.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
HORIZONS = (10, 20, 30, 50)
QUICK_HORIZONS = (10, 30)
TARGETS = {"median_ms": 0.4, "max_ms": 1.5, "rel_cost": 1e-3, "t50_t10": 6.0}
TAIL_MS, TAIL_RATIO = 1.5, 4.0  # FastMPC's max solve at every T (issues 13 and 15)
TABLE = ("fmpc", "daqp", "hpipm", "osqp_1e-3")  # the default solvers: the table
TABLE_NAMES = {"fmpc": "FastMPC median", "daqp": "DAQP", "hpipm": "HPIPM (CasADi)",
               "osqp_1e-3": "OSQP 1e-3"}


def hpipm_available() -> str | None:
    """None when CasADi with its hpipm plugin imports, else why not."""
    try:
        import casadi
    except ImportError as exc:
        return f"casadi does not import ({exc})"
    if not casadi.has_conic("hpipm"):
        return "casadi has no hpipm plugin"
    return None


def pin_to_one_core() -> int | None:
    """Pin this process to the last core it may run on; returns it (None where unsupported)."""
    import os

    if not hasattr(os, "sched_setaffinity"):
        return None
    core = max(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {core})
    return core


def solver_factories():
    """name -> (problem -> controller). Imported lazily so --help stays light."""
    from guidance.fmpc import FastMPC
    from guidance.fmpc.reference_hpipm import HpipmMPC
    from guidance.fmpc.reference_mpc import ExactMPC

    return {
        "fmpc": lambda p: FastMPC(p),
        "osqp_1e-3": lambda p: ExactMPC(p, "osqp", eps=1e-3),
        "osqp_1e-4": lambda p: ExactMPC(p, "osqp", eps=1e-4),
        "clarabel": lambda p: ExactMPC(p, "clarabel", eps=1e-8),
        "daqp": lambda p: ExactMPC(p, "daqp"),
        "hpipm": lambda p: HpipmMPC(p, eps=1e-6),
        "piqp": lambda p: ExactMPC(p, "piqp", eps=1e-6),
        "exact": lambda p: ExactMPC(p, "clarabel", eps=1e-10),
    }


def closed_loop(make, problem, x0, steps: int, toggle: int) -> dict:
    """Fly ``steps`` steps; returns times (s), cost, statuses, final state."""
    refs = [problem.x_ref, np.tile(np.r_[x0[:3], np.zeros(problem.n - 3)], (problem.T, 1))]
    ctrl = make(problem)
    Q, R = problem.Q_stages()[1], problem.R_stages()[0]
    x, cost, times, ticks, bad, iters = x0.copy(), 0.0, [], [], 0, []
    for k in range(steps):
        pr = problem.replace(x_ref=refs[(k // toggle) % 2])
        sol = ctrl.solve(x, pr)
        times.append(sol.solve_time)
        ticks.append(getattr(ctrl, "last_tick_time", sol.solve_time))
        bad += int(not sol.status.usable)
        iters.append(sol.iterations)
        u = sol.u[0]
        e, du = x - pr.x_ref[0], u - pr.u_ref[0]
        cost += float(e @ Q @ e + du @ R @ du)
        x = problem.A @ x + problem.B @ u + problem.w
    return {"times": np.array(times), "ticks": np.array(ticks), "cost": cost, "unusable": bad,
            "iterations": np.array(iters)}


def stats(warm_s: np.ndarray, first_s: np.ndarray) -> dict:
    """Distribution of the warm solves (s -> ms); ``first_ms`` is the worst cold first solve."""
    warm = 1e3 * warm_s
    return {"median_ms": float(np.median(warm)), "p90_ms": float(np.percentile(warm, 90)),
            "max_ms": float(warm.max()), "first_ms": float(1e3 * first_s.max())}


def repeated_loop(make, problem, x0, steps: int, toggle: int, repeats: int) -> dict:
    """``closed_loop`` ``repeats`` times; per-step time is the minimum over the repeats."""
    runs = [closed_loop(make, problem, x0, steps, toggle) for _ in range(max(repeats, 1))]
    same = all(r["cost"] == runs[0]["cost"] for r in runs[1:])
    if not same:
        print("    note: the repeats differed (a non-deterministic solver); times are still "
              "the per-step minimum", flush=True)
    return {**runs[0], "times": np.min([r["times"] for r in runs], axis=0),
            "ticks": np.min([r["ticks"] for r in runs], axis=0), "deterministic": same}


def run(horizons, steps: int, n_problems: int, seed: int, only=None, repeats: int = 9) -> dict:
    """Each T: ``n_problems`` problems (seeds seed, seed+1, ...) of steps // n_problems steps,
    the reference toggled half-way through each (out to the goal, back to the start).
    ``only``: solver names (None: the table's); the exact MPC always runs, once."""
    from guidance.fmpc.examples import random_quadrotor_problem

    factories = solver_factories()
    only = TABLE if only is None else (tuple(factories) if "all" in only else tuple(only))
    missing = hpipm_available()
    if missing and "hpipm" in only:
        print(f"  note: HPIPM left out: {missing}", flush=True)
        only = tuple(n for n in only if n != "hpipm")
    names = [n for n in factories if n in only or n == "exact"]
    per = max(steps // n_problems, 2)
    toggle = per // 2
    out = {"steps": per * n_problems, "steps_per_problem": per, "toggle": toggle,
           "seeds": list(range(seed, seed + n_problems)), "repeats": repeats,
           "horizons": list(horizons),
           "solvers": [n for n in names if n != "exact"], "by_T": {}, "targets": TARGETS}
    for T in horizons:
        problems = [random_quadrotor_problem(k, T=T) for k in out["seeds"]]
        rows = {}
        for name in ["exact"] + [n for n in names if n != "exact"]:
            t0 = time.perf_counter()
            make = factories[name]
            reps = 1 if name == "exact" else repeats
            res = [repeated_loop(make, p, x0, per, toggle, reps) for p, x0 in problems]
            warm = np.concatenate([r["times"][1:] for r in res])
            first = np.array([r["times"][0] for r in res])
            ticks = np.concatenate([r["ticks"][1:] for r in res])
            costs = [r["cost"] for r in res]
            rows[name] = {**stats(warm, first), "cost": float(np.sum(costs)), "costs": costs,
                          "unusable": int(sum(r["unusable"] for r in res)),
                          "tick_median_ms": float(np.median(1e3 * ticks)),
                          "iterations_median": float(np.median(np.concatenate(
                              [r["iterations"][1:] for r in res]))),
                          "iterations_max": int(max(r["iterations"][1:].max() for r in res)),
                          "times_ms": (1e3 * warm).round(5).tolist()}
            ref = rows["exact"]
            r = rows[name]
            r["rel_cost"] = (r["cost"] - ref["cost"]) / abs(ref["cost"])
            r["rel_costs"] = [(c - e) / abs(e) for c, e in zip(costs, ref["costs"], strict=True)]
            worst = max(r["rel_costs"], key=abs)
            print(f"  T={T:2d} {name:10s} median {r['median_ms']:8.3f}  p90 {r['p90_ms']:8.3f}  "
                  f"max {r['max_ms']:8.3f} ms  first {r['first_ms']:7.2f} ms  "
                  f"tick {r['tick_median_ms']:7.3f} ms  "
                  f"cost {r['rel_cost']:+.2e} (worst problem {worst:+.2e})  "
                  f"unusable {r['unusable']}  ({time.perf_counter() - t0:.1f} s)", flush=True)
        out["by_T"][str(T)] = rows
    return out


def summary(out: dict) -> dict:
    by = out["by_T"]
    s = {}
    if "fmpc" in out["solvers"] and "30" in by:
        f = by["30"]["fmpc"]
        s = {"fmpc_T30_median_ms": f["median_ms"], "fmpc_T30_max_ms": f["max_ms"],
             "fmpc_T30_rel_cost": f["rel_cost"]}
        for name in out["solvers"]:
            if name != "fmpc":
                s[f"{name}_over_fmpc_median_T30"] = by["30"][name]["median_ms"] / f["median_ms"]
    if "10" in by and "50" in by:
        for name in out["solvers"]:
            s[f"{name}_t50_t10"] = by["50"][name]["median_ms"] / by["10"][name]["median_ms"]
    return s


def tail_met(row: dict) -> str:
    """'met' when FastMPC's max solve is at most TAIL_MS and TAIL_RATIO times its median."""
    ok = row["max_ms"] <= TAIL_MS and row["max_ms"] <= TAIL_RATIO * row["median_ms"]
    ratio = row["max_ms"] / row["median_ms"]
    return "met" if ok else f"MISSED ({row['max_ms']:.2f} ms, {ratio:.1f}x)"


def table(out: dict) -> list[str]:
    """The issue's table (medians, ms, per-step minimum over the repeats) with FastMPC's tail,
    iterations and closed-loop cost beside it; columns of solvers not run are left out."""
    cols = [n for n in TABLE if n in out["solvers"]]
    head = ["T"] + [TABLE_NAMES[n] for n in cols]
    if "fmpc" in cols and "daqp" in cols:
        head.append("DAQP / FastMPC")
    if "fmpc" in cols:
        head += ["FastMPC max", "max / median", "iterations (median, max)", "cost vs exact"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for T in out["horizons"]:
        rows = out["by_T"][str(T)]
        cells = [str(T)] + [f"{rows[n]['median_ms']:.3f}" for n in cols]
        if "fmpc" in cols:
            f = rows["fmpc"]
            if "daqp" in cols:
                cells.append(f"{rows['daqp']['median_ms'] / f['median_ms']:.2f}")
            cells += [f"{f['max_ms']:.3f}", f"{f['max_ms'] / f['median_ms']:.1f}",
                      f"{f['iterations_median']:.0f}, {f['iterations_max']}",
                      f"{f['rel_cost']:+.1e}"]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def plot(out: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names, horizons = out["solvers"], out["horizons"]
    T_show = "30" if "30" in out["by_T"] else str(horizons[-1])
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 5))
    data = [np.array(out["by_T"][T_show][n]["times_ms"]) for n in names]
    ax1.boxplot(data, whis=(0, 100))
    ax1.set_xticks(range(1, len(names) + 1), names, rotation=30)
    ax1.set_yscale("log")
    ax1.set_ylabel("ms per solve (warm)")
    ax1.set_title(f"Solve time distribution, T = {T_show} (whiskers: min / max)")
    for n in names:
        med = [out["by_T"][str(T)][n]["median_ms"] for T in horizons]
        mx = [out["by_T"][str(T)][n]["max_ms"] for T in horizons]
        line, = ax2.plot(horizons, med, "o-", label=n)
        ax2.plot(horizons, mx, ":", color=line.get_color())
    ax2.set_xscale("log")
    ax2.set_yscale("log")
    ax2.set_xticks(horizons, [str(T) for T in horizons])
    ax2.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax2.set_xlabel("horizon T")
    ax2.set_ylabel("ms per solve (solid: median, dotted: max)")
    ax2.set_title("Time vs horizon")
    ax2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="bench_fmpc", description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="T = 10, 30 and 60 steps (a short run)")
    ap.add_argument("--steps", type=int, default=None,
                    help="closed-loop steps per run (default 200)")
    ap.add_argument("--seed", type=int, default=0, help="first problem seed")
    ap.add_argument("--problems", type=int, default=None,
                    help="problems per horizon (default 2, quick 1)")
    ap.add_argument("--repeats", type=int, default=None,
                    help="identical runs per solver, min time per step (default 9, quick 3)")
    ap.add_argument("--solvers", nargs="*", default=None,
                    help="solvers (default: the table's; 'all': every one; exact always runs)")
    ap.add_argument("--horizons", type=int, nargs="*", default=None,
                    help="horizons T (default 10 20 30 50; quick 10 30)")
    ap.add_argument("--out", type=Path, default=RESULTS, help="results directory")
    args = ap.parse_args(argv if argv is not None else sys.argv[1:])
    horizons = tuple(args.horizons) if args.horizons else (
        QUICK_HORIZONS if args.quick else HORIZONS)
    steps = args.steps or (60 if args.quick else 200)
    n_problems = args.problems or (1 if args.quick else 2)
    repeats = args.repeats or (3 if args.quick else 9)
    core = pin_to_one_core()
    print(f"bench fmpc: T in {list(horizons)}, {steps} closed-loop steps over {n_problems} "
          f"problem(s) (seeds from {args.seed}), reference toggled half-way through each, "
          f"{repeats} repeat(s), pinned to core {core}", flush=True)
    t0 = time.perf_counter()
    out = run(horizons, steps, n_problems, args.seed, args.solvers, repeats)
    out["summary"] = summary(out)
    out["core"] = core
    out["table"] = table(out)
    out["elapsed_s"] = time.perf_counter() - t0
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "fmpc.json").write_text(json.dumps(out, indent=1))
    plot(out, args.out / "fmpc.png")
    print("\n".join(out["table"]))
    print("summary:")
    for k, v in out["summary"].items():
        print(f"  {k:34s} {v:.4g}")
    s = out["summary"]
    if "fmpc_T30_median_ms" in s:
        met = {"median": s["fmpc_T30_median_ms"] <= TARGETS["median_ms"],
               "max": s["fmpc_T30_max_ms"] <= TARGETS["max_ms"],
               "cost": abs(s["fmpc_T30_rel_cost"]) <= TARGETS["rel_cost"]}
        if "fmpc_t50_t10" in s:
            met["T50/T10"] = s["fmpc_t50_t10"] <= TARGETS["t50_t10"]
        verdict = ", ".join(f"{k} {'met' if v else 'MISSED'}" for k, v in met.items())
        print(f"targets at T = 30: {verdict}")
    if "fmpc" in out["solvers"]:
        print("FastMPC tail (issues 13, 15: max <= 1.5 ms and <= 4x the median): " + ", ".join(
            f"T={T} {tail_met(out['by_T'][str(T)]['fmpc'])}" for T in out["horizons"]))
    print(f"wrote {args.out / 'fmpc.json'} and {args.out / 'fmpc.png'} ({out['elapsed_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
