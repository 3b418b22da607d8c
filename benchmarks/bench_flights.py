"""Flights benchmark: the thesis's L-wall goals flown by the whole guidance stack, side by side.

Per goal (open, hidden, behind): the linear model (the thesis scenario, 0.25 m vehicle), and the
SITL's F450 (0.35 m, nonlinear physics, PX4-like control) over in-memory MAVLink on ODOMETRY,
on the Vicon stream, and through link faults (30 % loss; 30 ms latency + 20 ms jitter with and
without predicting the state over its age; 20 % loss + 50 ms latency). Reports time to goal,
the least clearance beyond the vehicle radius, collisions, holding ticks and the stack's tick
time (median, max: its own timer, the first plan included); writes
benchmarks/results/flights.json and flights.png.

    python -m benchmarks.run flights          (or: python -m benchmarks.bench_flights --quick)
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
GOALS = ("open", "hidden", "behind")


def _cases(quick: bool):
    from sitl.faults import FaultConfig
    from sitl.mocap import MocapConfig

    vicon = MocapConfig(pos_noise_m=0.002, faults=FaultConfig(loss=0.1, latency_s=0.01,
                                                              jitter_s=0.005))  # fmt: skip
    slow = FaultConfig(latency_s=0.03, jitter_s=0.02)
    cases = {
        "model (0.25 m)": None,
        "sitl odometry": {},
        "sitl vicon (2 mm, 10 ms, 10 % lost)": {"pose_source": "mocap", "mocap": vicon},
        "sitl 30 % link loss": {"link_faults": FaultConfig(loss=0.3)},
        "sitl 30+-20 ms latency, predicted": {"link_faults": slow},
        "sitl 30+-20 ms latency, not predicted": {"link_faults": slow, "predict": False},
        "sitl 20 % loss + 50 ms latency": {
            "link_faults": FaultConfig(loss=0.2, latency_s=0.05, jitter_s=0.02)},
    }
    if quick:
        cases = {k: cases[k] for k in ("model (0.25 m)", "sitl odometry")}
    return cases


def _fly(name, kwargs, goal, world):
    from guidance.scenarios.lwall import Variant, fly
    from service.sitl_flight import fly_sitl

    if kwargs is None:
        run = fly(goal, Variant.FULL, world=world)
        collisions = 0
    else:
        run = fly_sitl(world, goal, **kwargs)
        collisions = run.collisions
    holds = sum(v for k, v in run.statuses.items() if k != "ok")
    return {
        "case": name, "goal": goal, "reached": run.reached, "time_to_goal_s": run.time_to_goal,
        "min_clearance_m": run.min_clearance, "collisions": collisions, "holding_ticks": holds,
        "tick_ms_median": run.tick_stats.median, "tick_ms_p90": run.tick_stats.p90,
        "tick_ms_max": run.tick_stats.max,
    }  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="bench_flights")
    ap.add_argument("--quick", action="store_true", help="the model and the clean SITL only")
    args = ap.parse_args(argv or [])
    from common.world import load_world

    world = load_world("lwall_cage")
    cases = _cases(args.quick)
    print("flights: warming up (numba compile / cache load)", flush=True)
    _fly("warm-up", {}, "open", world)
    rows = []
    n = len(cases) * len(GOALS)
    for name, kwargs in cases.items():
        for goal in GOALS:
            r = _fly(name, kwargs, goal, world)
            rows.append(r)
            arrival = f"{r['time_to_goal_s']:.1f} s" if r["reached"] else "not reached"
            print(f"  [{len(rows):2d}/{n}] {name:40s} {goal:7s} {arrival:11s} clearance "
                  f"{r['min_clearance_m']:6.3f} m  collisions {r['collisions']}  holds "
                  f"{r['holding_ticks']:2d}  tick {r['tick_ms_median']:.2f} ms median "
                  f"(max {r['tick_ms_max']:.1f})", flush=True)  # fmt: skip
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "flights.json").write_text(json.dumps({"world": "lwall_cage", "rows": rows},
                                                     indent=1))  # fmt: skip
    _draw(rows, RESULTS / "flights.png")
    clean = [r for r in rows if r["case"] == "sitl odometry"]
    print("flights summary: sitl odometry reached "
          f"{sum(r['reached'] for r in clean)}/{len(clean)}, collisions "
          f"{sum(r['collisions'] for r in clean)}, median tick "
          f"{np.median([r['tick_ms_median'] for r in clean]):.2f} ms", flush=True)  # fmt: skip
    return 0


def _draw(rows, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cases = list(dict.fromkeys(r["case"] for r in rows))
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(14, 5))
    width = 0.8 / len(GOALS)
    for i, goal in enumerate(GOALS):
        rs = [next(r for r in rows if r["case"] == c and r["goal"] == goal) for c in cases]
        x = np.arange(len(cases)) + i * width
        a1.bar(x, [r["time_to_goal_s"] or np.nan for r in rs], width, label=goal)
        bars = a2.bar(x, [r["min_clearance_m"] for r in rs], width, label=goal)
        for b, r in zip(bars, rs, strict=True):
            if r["collisions"]:
                a2.annotate(f"{r['collisions']} hit", (b.get_x() + b.get_width() / 2, 0.0),
                            ha="center", va="bottom", fontsize=7, color="red")  # fmt: skip
    for ax in (a1, a2):
        ax.set_xticks(np.arange(len(cases)) + 0.4 - width / 2, cases, rotation=25, ha="right",
                      fontsize=8)  # fmt: skip
        ax.legend(fontsize=8)
    a1.set_ylabel("time to goal (s; missing: not reached)")
    a1.set_title("L-wall goals: time to goal")
    a2.set_ylabel("least clearance beyond the vehicle radius (m)")
    a2.set_title("least clearance (red: collisions)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    import sys

    sys.exit(main(sys.argv[1:]))
