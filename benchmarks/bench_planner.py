"""Planner benchmark: the L-wall cage at 0.1 m, 27 acceleration primitives of 0.5 s.

Side by side, per goal and repeated: the cover-seeking plan at epsilon 2 and 1 with the
obstacle-aware heuristic, MPL's straight-line heuristic at epsilon 2 (expansion-capped), the
shortest-time baseline, and an LPA* replan after a local map change (a 0.4 m box appearing
beside the plan at 30 / 60 / 90 % of it) against a fresh plan on the changed map, with the
number of nodes whose g the change moved (the floor of any exact incremental search).
Reports medians / p90 / max, ratios, expansions per second beside MPL's ~65k/s (about 15 us
an expansion in C++); writes benchmarks/results/planner.json and planner.png.

    python -m benchmarks.run planner          (or: python -m benchmarks.bench_planner --quick)
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
MPL_EXPANSIONS_PER_S = 1.0 / 15e-6
GOALS = {
    "open": None,
    "hidden": None,
    "behind": None,
    "far_east": [10.5, 1.0, -1.0],
    "north_pocket": [7.6, 3.6, -0.8],
}


def _stats(xs) -> dict:
    a = np.asarray([x for x in xs if x is not None], float)
    if a.size == 0:
        return {"median": None, "p90": None, "max": None, "n": 0}
    return {
        "median": float(np.median(a)),
        "p90": float(np.percentile(a, 90)),
        "max": float(a.max()),
        "n": int(a.size),
    }


def _plan(omap, start, goal, cfg):
    from guidance.planner import plan

    t0 = time.perf_counter()
    r = plan(omap, start, goal, cfg, now=time.perf_counter)
    total = time.perf_counter() - t0
    return {
        "status": r.status.value,
        "search_s": r.plan_time,
        "heuristic_s": r.heuristic_time,
        "total_s": total,
        "expansions": r.expansions,
        "cost": r.cost.total if r.ok else None,
        "result": r,
    }


def _box_beside(res, where: float):
    """A 0.4 m box 0.9 m to the side of the plan at ``where`` of its duration (the worst
    place for a start-rooted search: every node downstream of it may change g)."""
    from common.world import Box

    tr = res.trajectory
    p, v, _ = tr.sample([where * tr.duration])
    side = np.cross(v[0], [0.0, 0.0, 1.0])
    side = side / (np.linalg.norm(side) + 1e-12)
    centre = p[0] + 0.9 * side
    return Box("new", centre - 0.2, centre + 0.2)


def _boxes_random(omap, start, goal, n: int, seed: int):
    """``n`` 0.4 m boxes at random places of the room's free space (seeded): at least 0.6 m
    from every obstacle and 1 m from the start and the goal, the classic LPA* setting of
    changes anywhere in the map."""
    from common.world import Box

    rng = np.random.default_rng(seed)
    lo, hi = omap.bounds_min + 0.3, omap.bounds_max - 0.3
    out = []
    while len(out) < n:
        c = rng.uniform(lo, hi)
        if (
            omap.distance_at(c[None])[0] > 0.6
            and np.linalg.norm(c - start) > 1.0
            and np.linalg.norm(c - goal) > 1.0
        ):
            out.append(Box("new", c - 0.2, c + 0.2))
    return out


BOUND = 2.0  # the bounded replan's guarantee, the same as the weighted A* at epsilon 2


def _replan(world, omap, start, goal, cfg, box):
    """LPA* (epsilon 1) on the original map, then ``box`` appears: the exact replan vs a
    fresh exact plan, and a replan proved within BOUND of the optimum vs a fresh weighted A*
    at epsilon BOUND (the same guarantee). Fresh plans include the goal field on the changed
    map (a new map: nothing derived from the old one is reused)."""
    from guidance.obstacle_map import ObstacleMap
    from guidance.planner import LPAStar, make_graph

    def changed_map():
        obstacles = world.obstacles + (box,)
        return ObstacleMap.from_world(
            dataclasses.replace(world, obstacles=obstacles), resolution=omap.resolution
        )

    def first_plan():
        graph = make_graph(omap, start, goal, cfg)
        lpa = LPAStar(graph, epsilon=1.0)
        t0 = time.perf_counter()
        first = lpa.compute()
        return lpa, first, time.perf_counter() - t0

    lpa, first, first_s = first_plan()
    m1 = changed_map()
    g_before = dict(lpa.g)  # (untimed) to count the nodes whose g the change moves
    settled0 = int(lpa.state[2])
    t0 = time.perf_counter()
    touched = lpa.update_map(m1)
    update_s = time.perf_counter() - t0
    re = lpa.compute()
    replan_s = time.perf_counter() - t0
    fresh = _plan(changed_map(), start, goal, cfg)
    changed = _changed_below_goal(lpa, g_before)

    lpb, _, _ = first_plan()
    m2 = changed_map()
    t0 = time.perf_counter()
    lpb.update_map(m2)
    rb = lpb.compute(bound=BOUND)
    bounded_s = time.perf_counter() - t0
    fresh_w = _plan(changed_map(), start, goal, dataclasses.replace(cfg, epsilon=BOUND))
    return {
        "first_expansions": first.expansions,
        "first_s": first_s,
        "touched_nodes": touched,
        "update_map_s": update_s,
        "dirty_settled": int(lpa.state[2]) - settled0,
        "changed_g_below_goal_key": changed,
        "changed_g_per_fresh_expansion": changed / max(fresh["expansions"], 1),
        "replan_s": replan_s,
        "replan_expansions": re.expansions,
        "replan_cost": re.cost,
        "fresh_s": fresh["total_s"],
        "fresh_expansions": fresh["expansions"],
        "fresh_cost": fresh["cost"],
        "ratio": replan_s / fresh["total_s"],
        "same_cost": bool(
            re.cost is not None
            and fresh["cost"] is not None
            and abs(re.cost - fresh["cost"]) <= 1e-6 * max(1.0, fresh["cost"])
        ),
        "bounded_s": bounded_s,
        "bounded_expansions": rb.expansions,
        "bounded_cost": rb.cost,
        "bounded_cost_over_optimal": rb.cost / fresh["cost"] if fresh["cost"] else None,
        "fresh_weighted_s": fresh_w["total_s"],
        "fresh_weighted_cost_over_optimal": (
            fresh_w["cost"] / fresh["cost"] if fresh["cost"] and fresh_w["cost"] else None
        ),
        "ratio_bounded": bounded_s / fresh_w["total_s"],
        "ratio_bounded_vs_exact_fresh": bounded_s / fresh["total_s"],
    }


def _changed_below_goal(lpa, g_before: dict) -> int:
    """Nodes whose g the change moved and whose key is below the goal's: every exact
    incremental search must re-expand at least these (a floor on any replan's work)."""
    from guidance.planner import lpastar_kernel as LK

    gr = lpa.graph
    args = (lpa._sp, gr.fp, gr.ip, gr.geo, gr.field)
    k_goal = LK._key(LK.GOAL, lpa.g, lpa.rhs, lpa.eps, *args)[0]
    n = 0
    for k, g in lpa.g.items():
        if k < 0 or not np.isfinite(g) or abs(g_before.get(k, np.inf) - g) <= 1e-9:
            continue
        n += g + lpa.eps * LK._h(k, *args) < k_goal
    return n


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="bench_planner")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="one repeat, three goals, no LPA*")
    args = ap.parse_args(argv or [])
    from common.world import load_world
    from guidance.obstacle_map import ObstacleMap
    from guidance.planner import HeuristicKind, PlannerConfig

    world = load_world("lwall_cage")
    omap = ObstacleMap.from_world(world, resolution=0.1)
    start = world.start
    goals = {k: (world.goal(k) if v is None else np.asarray(v, float)) for k, v in GOALS.items()}
    if args.quick:
        goals = {k: goals[k] for k in ("open", "hidden", "behind")}
    repeats = 1 if args.quick else args.repeats
    variants = {
        "cover_eps2": PlannerConfig(epsilon=2.0),
        "cover_eps1": PlannerConfig(epsilon=1.0),
        "cover_eps2_straight_line_h": PlannerConfig(
            epsilon=2.0, heuristic=HeuristicKind.EUCLIDEAN, max_expansions=60_000
        ),
        "baseline_eps2": PlannerConfig(epsilon=2.0).baseline(),
    }
    print("planner: warming up (numba compile / cache load)", flush=True)
    _plan(omap, start, goals["open"], variants["cover_eps2"])
    runs: dict[str, list[dict]] = {k: [] for k in variants}
    for name, goal in goals.items():
        for vname, cfg in variants.items():
            for _ in range(repeats if vname != "cover_eps2_straight_line_h" else 1):
                r = _plan(omap, start, goal, cfg)
                r.pop("result")
                r["goal"] = name
                runs[vname].append(r)
            last = runs[vname][-1]
            print(
                f"  {name:13s} {vname:27s} {last['status']:13s} "
                f"search {last['search_s'] * 1e3:8.1f} ms"
                f"  field {last['heuristic_s'] * 1e3:6.1f} ms  {last['expansions']:6d} exp"
                f"  cost {last['cost'] if last['cost'] is None else round(last['cost'], 2)}",
                flush=True,
            )
    replans = []
    if not args.quick:
        cfg = PlannerConfig(epsilon=1.0)
        warm = _plan(omap, start, goals["open"], cfg)["result"]
        _replan(world, omap, start, goals["open"], cfg, _box_beside(warm, 0.6))  # compile
        cases = []
        for name in ("open", "hidden", "behind"):
            res = _plan(omap, start, goals[name], cfg)["result"]
            for where in (0.3, 0.6, 0.9):
                cases.append((name, "beside_plan", f"{where:.0%}", _box_beside(res, where)))
            boxes = _boxes_random(omap, start, goals[name], 4, seed=len(cases))
            for i, box in enumerate(boxes):
                cases.append((name, "random_free_space", f"#{i}", box))
        for k, (name, family, where, box) in enumerate(cases):
            rp = _replan(world, omap, start, goals[name], cfg, box)
            centre = ((box.min + box.max) / 2).tolist()
            rp.update(goal=name, family=family, where=where, box_centre=centre)
            replans.append(rp)
            print(
                f"  [{k + 1:2d}/{len(cases)}] LPA* {name:7s} {family:17s} {where:4s}: "
                f"replan {rp['replan_s'] * 1e3:7.1f} ms"
                f" (map update {rp['update_map_s'] * 1e3:.1f} ms,"
                f" {rp['replan_expansions']} exp,"
                f" {rp['touched_nodes']} touched, {rp['dirty_settled']} settled,"
                f" g moved for {rp['changed_g_below_goal_key']} below the goal key)"
                f" vs fresh {rp['fresh_s'] * 1e3:7.1f} ms "
                f"({rp['fresh_expansions']} exp): ratio {rp['ratio']:.2f}, "
                f"same cost {rp['same_cost']}; within {BOUND:g}x: "
                f"{rp['bounded_s'] * 1e3:.1f} ms (cost x{rp['bounded_cost_over_optimal']:.3f})"
                f" vs weighted A* {rp['fresh_weighted_s'] * 1e3:.1f} ms"
                f" (x{rp['fresh_weighted_cost_over_optimal']:.3f}): {rp['ratio_bounded']:.2f}",
                flush=True,
            )
    summary = {}
    for vname, rs in runs.items():
        ok = [r for r in rs if r["status"] == "ok"]
        rate = [r["expansions"] / r["search_s"] for r in ok if r["search_s"]]
        summary[vname] = {
            "search_s": _stats(r["search_s"] for r in ok),
            "total_s": _stats(r["total_s"] for r in ok),
            "heuristic_s": _stats(r["heuristic_s"] for r in ok),
            "expansions": _stats(r["expansions"] for r in ok),
            "expansions_per_s": _stats(rate),
            "ok": f"{len(ok)}/{len(rs)}",
        }
    if replans:
        summary["lpastar_replan"] = {
            "ratio": _stats(r["ratio"] for r in replans),
            "ratio_bounded": _stats(r["ratio_bounded"] for r in replans),
            "all_same_cost": all(r["same_cost"] for r in replans),
            "changed_g_per_fresh_expansion": _stats(
                r["changed_g_per_fresh_expansion"] for r in replans
            ),
        }
        for family in ("beside_plan", "random_free_space"):
            rs = [r for r in replans if r["family"] == family]
            summary["lpastar_replan"][family] = {
                "ratio": _stats(r["ratio"] for r in rs),
                "ratio_bounded": _stats(r["ratio_bounded"] for r in rs),
                "ratio_bounded_vs_exact_fresh": _stats(
                    r["ratio_bounded_vs_exact_fresh"] for r in rs
                ),
                "bounded_cost_over_optimal": _stats(r["bounded_cost_over_optimal"] for r in rs),
                "fresh_weighted_cost_over_optimal": _stats(
                    r["fresh_weighted_cost_over_optimal"] for r in rs
                ),
                "changed_g_per_fresh_expansion": _stats(
                    r["changed_g_per_fresh_expansion"] for r in rs
                ),
            }
        for where in ("30%", "60%", "90%"):
            summary["lpastar_replan"][f"ratio_beside_plan_at_{where[:-1]}pct"] = _stats(
                r["ratio"] for r in replans if r["family"] == "beside_plan" and r["where"] == where
            )
    e2, e1 = summary["cover_eps2"], summary["cover_eps1"]
    summary["expansions_per_s_vs_mpl"] = (
        e2["expansions_per_s"]["median"] or 0
    ) / MPL_EXPANSIONS_PER_S
    targets = {
        "cover_eps2_search_median_le_0.100s": e2["search_s"]["median"] <= 0.100,
        "cover_eps2_search_plus_field_median_le_0.100s": e2["total_s"]["median"] <= 0.100,
        "cover_eps1_search_median_le_2s": e1["search_s"]["median"] <= 2.0,
    }
    if replans:
        for family in ("beside_plan", "random_free_space"):
            fam = summary["lpastar_replan"][family]
            targets[f"lpastar_replan_{family}_median_ratio_le_0.30"] = (
                fam["ratio"]["median"] <= 0.30
            )
            targets[f"lpastar_bounded_replan_{family}_median_ratio_le_0.30"] = (
                fam["ratio_bounded"]["median"] <= 0.30
            )
    out = {
        "setup": {
            "world": "lwall_cage",
            "resolution_m": 0.1,
            "primitives": 27,
            "tau_s": 0.5,
            "repeats": repeats,
            "goals": {k: v.tolist() for k, v in goals.items()},
            "mpl_expansions_per_s": MPL_EXPANSIONS_PER_S,
        },
        "summary": summary,
        "targets": targets,
        "runs": runs,
        "replans": replans,
    }
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "planner.json").write_text(json.dumps(out, indent=1))
    _draw(runs, replans, RESULTS / "planner.png")
    print("planner summary (medians):")
    for vname, s in summary.items():
        if isinstance(s, dict) and "search_s" in s:
            print(
                f"  {vname:27s} search {s['search_s']['median'] * 1e3:8.1f} ms (p90 "
                f"{s['search_s']['p90'] * 1e3:.1f}, max {s['search_s']['max'] * 1e3:.1f})  field "
                f"{s['heuristic_s']['median'] * 1e3:.1f} ms  "
                f"{s['expansions_per_s']['median']:,.0f} exp/s  ok {s['ok']}"
            )
    if replans:
        lp = summary["lpastar_replan"]
        bp, rf = lp["beside_plan"], lp["random_free_space"]
        print(
            f"  LPA* replan / fresh, medians: box at a random free place "
            f"{rf['ratio']['median']:.2f}; box beside the plan {bp['ratio']['median']:.2f} (at 30"
            f" / 60 / 90 % of it: {lp['ratio_beside_plan_at_30pct']['median']:.2f} / "
            f"{lp['ratio_beside_plan_at_60pct']['median']:.2f} / "
            f"{lp['ratio_beside_plan_at_90pct']['median']:.2f}); same cost as fresh: "
            f"{lp['all_same_cost']}; nodes whose g moved / fresh expansions (the floor): "
            f"{rf['changed_g_per_fresh_expansion']['median']:.2f} / "
            f"{bp['changed_g_per_fresh_expansion']['median']:.2f}"
        )
        worst_b = max(r["bounded_cost_over_optimal"] for r in replans)
        worst_w = max(r["fresh_weighted_cost_over_optimal"] for r in replans)
        print(
            f"  LPA* replan proved within {BOUND:g}x / weighted A* at epsilon {BOUND:g}, medians:"
            f" random {rf['ratio_bounded']['median']:.2f}, beside the plan"
            f" {bp['ratio_bounded']['median']:.2f}; cost / optimum: bounded replan median"
            f" {rf['bounded_cost_over_optimal']['median']:.3f} / "
            f"{bp['bounded_cost_over_optimal']['median']:.3f} (max {worst_b:.3f}),"
            f" weighted A* max {worst_w:.3f}; the same bounded replan / a fresh exact plan:"
            f" {rf['ratio_bounded_vs_exact_fresh']['median']:.2f} / "
            f"{bp['ratio_bounded_vs_exact_fresh']['median']:.2f}"
        )
    print(f"  expansions/s vs MPL (~65k/s): {summary['expansions_per_s_vs_mpl']:.2f}x")
    print("  targets:", targets)
    return 0


def _draw(runs, replans, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2 if replans else 1, figsize=(14 if replans else 9, 4.5))
    ax = axes[0] if replans else axes
    names = list(runs)
    goals = sorted({r["goal"] for rs in runs.values() for r in rs})
    width = 0.8 / len(names)
    for i, n in enumerate(names):
        med = [
            np.median(
                [r["search_s"] for r in runs[n] if r["goal"] == g and r["status"] == "ok"]
                or [np.nan]
            )
            for g in goals
        ]
        ax.bar(np.arange(len(goals)) + i * width, np.array(med) * 1e3, width, label=n)
    ax.axhline(100, color="k", ls="--", lw=0.8)
    ax.set_yscale("log")
    ax.set_xticks(np.arange(len(goals)) + 0.4 - width / 2, goals)
    ax.set_ylabel("search time, median (ms)")
    ax.set_title("cover-seeking planner, L-wall cage 0.1 m, 27 primitives")
    ax.legend(fontsize=8)
    if replans:  # replan / fresh time, and the floor: nodes whose g moved / fresh expansions
        ax = axes[1]
        labels = [
            f"{r['goal']} {r['where'] if r['family'] == 'beside_plan' else 'rand' + r['where']}"
            for r in replans
        ]
        x = np.arange(len(replans))
        ax.bar(x - 0.27, [r["ratio"] for r in replans], 0.27, label="exact replan / fresh A*")
        ax.bar(
            x,
            [r["changed_g_per_fresh_expansion"] for r in replans],
            0.27,
            label="nodes whose g moved / fresh expansions (exact floor)",
        )
        ax.bar(
            x + 0.27,
            [r.get("ratio_bounded", np.nan) for r in replans],
            0.27,
            label=f"replan within {BOUND:g}x / weighted A* at {BOUND:g}",
        )
        ax.axhline(0.30, color="k", ls="--", lw=0.8, label="target 0.30")
        ax.set_xticks(x, labels, fontsize=7, rotation=90)
        ax.set_ylabel("ratio to a fresh plan")
        ax.set_title("LPA* after a 0.4 m box appears: beside the plan (30/60/90 %) or at random")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    import sys

    sys.exit(main(sys.argv[1:]))
