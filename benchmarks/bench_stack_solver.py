"""The stack on FastMPC against the stack on DAQP (issue 15: "keep a DAQP backend for the stack
too, with the soft rows as slack variables, if the measurements say it flies better").

The thesis's L-wall goals flown by the whole stack on the linear model (the thesis scenario,
0.25 m vehicle), once per QP solver (StackSettings.mpc_solver), alternated goal by goal in one
process so that both meet the same machine: time to goal, least clearance beyond the radius,
holding ticks, and the MPC solve per tick (median, p90, max ms; the stack's own timer around
the solver call, so DAQP's condensing of each tick's problem is counted: the stack hands a new
problem every tick). Writes benchmarks/results/stack_solver.json and stack_solver.png.

    python -m benchmarks.run stack-solver
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
GOALS = ("open", "hidden", "behind")
SOLVERS = ("fast", "daqp")


def _fly(goal: str, solver: str) -> dict:
    from guidance.scenarios.lwall import LwallConfig, Variant, fly
    from guidance.stack import MpcSolver

    cfg = LwallConfig()
    cfg = replace(cfg, stack=replace(cfg.stack, mpc_solver=MpcSolver(solver)))
    run = fly(goal, Variant.FULL, config=cfg)
    return {
        "goal": goal, "solver": solver, "reached": run.reached,
        "time_to_goal_s": run.time_to_goal, "min_clearance_m": run.min_clearance,
        "cover_time_s": run.cover_time,
        "holding_ticks": sum(v for k, v in run.statuses.items() if k != "ok"),
        "solve_ms_median": run.solve_stats.median, "solve_ms_p90": run.solve_stats.p90,
        "solve_ms_max": run.solve_stats.max, "tick_ms_median": run.tick_stats.median,
    }  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    print("stack-solver: warming up (numba cache load, DAQP import)", flush=True)
    for s in SOLVERS:
        _fly("open", s)
    rows = []
    for goal in GOALS:
        for s in SOLVERS:
            r = _fly(goal, s)
            rows.append(r)
            arrival = f"{r['time_to_goal_s']:.1f} s" if r["reached"] else "not reached"
            print(f"  [{len(rows)}/{len(GOALS) * len(SOLVERS)}] {goal:7s} {s:5s} {arrival:11s} "
                  f"clearance {r['min_clearance_m']:.3f} m  holds {r['holding_ticks']:2d}  "
                  f"solve {r['solve_ms_median']:.3f} ms median, p90 {r['solve_ms_p90']:.3f}, "
                  f"max {r['solve_ms_max']:.2f}", flush=True)  # fmt: skip
    ratios = [next(r for r in rows if r["goal"] == g and r["solver"] == "daqp")["solve_ms_median"]
              / next(r for r in rows if r["goal"] == g and r["solver"] == "fast")["solve_ms_median"]
              for g in GOALS]  # fmt: skip
    print(f"stack-solver: DAQP / FastMPC solve median per goal {np.round(ratios, 2).tolist()}",
          flush=True)
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "stack_solver.json").write_text(json.dumps({"rows": rows, "daqp_over_fast":
                                                           ratios}, indent=1))  # fmt: skip
    _draw(rows, RESULTS / "stack_solver.png")
    return 0


def _draw(rows, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 4))
    x, w = np.arange(len(GOALS)), 0.38
    for i, s in enumerate(SOLVERS):
        rs = [next(r for r in rows if r["goal"] == g and r["solver"] == s) for g in GOALS]
        for ax, key in zip(axes, ("solve_ms_median", "solve_ms_max", "time_to_goal_s"),
                           strict=True):  # fmt: skip
            ax.bar(x + i * w, [r[key] or np.nan for r in rs], w, label=s)
    for ax, title in zip(axes, ("MPC solve per tick, median (ms)", "worst solve (ms)",
                                "time to goal (s)"), strict=True):  # fmt: skip
        ax.set_xticks(x + w / 2, GOALS)
        ax.set_title(title)
        ax.legend()
    fig.suptitle("The stack on FastMPC and on DAQP: the L-wall goals, linear model")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    import sys

    sys.exit(main(sys.argv[1:]))
