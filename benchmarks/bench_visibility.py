"""Visibility fields per observer: the compiled sweep against the exact voxel traversal.

    python -m benchmarks.run visibility        (or: python -m benchmarks.bench_visibility [--quick])

Scenes: the L-wall cage (122 x 61 x 30 voxels at 0.1 m) with the ``lwall_watched`` sentry and
seeded random free observers, and every shipped scene that lists observers. Per observer:
the sweep's time (best and median of ``--repeats`` runs after a warm-up), the ball's time (the
map's vehicle radius), the exact traversal's time (one run), and the share of free voxels where
the sweep and the exact field disagree on "seen" (V >= 0.5). Throughput is voxels per ns of the
sweep over the whole grid. Writes benchmarks/results/visibility.json and visibility.png (one
horizontal slice of the sentry's field, with the exact shadow edge and the disagreeing voxels).

The planner with and without the exposure cost (``--plan``, or ``--plan-only``), side by side
in one run on ``lwall_watched`` (start to ``north_east``, epsilon 2, 27 ACC primitives): cover
none / wall / sight / both at the default w_seen, and "priced" (both at w_seen = 1e-9: the
wall search paying for the exposure samples, the term's cost per edge alone). Repeats are
interleaved so that the machine's load falls on all alike. Per mode: the search time (median,
best), expansions, time per expansion, and the plan's exposure (trajectory_exposure at
0.02 s, against the shortest path); and the rate field's build time on a fresh map (once per
map and observer set, outside the search). Written under "planner" in visibility.json.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from common.world import Observer, load_world, shipped_worlds
from guidance.obstacle_map import ObstacleMap
from guidance.planner import CoverMode, PlannerConfig, cover_cost, plan
from guidance.visibility import (
    SEEN,
    DetectionModel,
    Visibility,
    disagreement,
    exact_field,
    rate_field,
    raw_field,
    trajectory_exposure,
)
from guidance.visibility.ball import ball_visibility

RESULTS = Path(__file__).resolve().parent / "results"
RADIUS = 0.25


def timed(fn, repeats: int) -> tuple[float, float, object]:
    out = fn()  # warm-up (and compile)
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t0)
    return float(min(ts)), float(np.median(ts)), out


def random_observers(world, omap, n: int, seed: int) -> list[Observer]:
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        p = rng.uniform(world.bounds.min + 0.3, world.bounds.max - 0.3)
        if omap.clearance(p)[0] > 0:
            out.append(Observer(p, name=f"random{len(out)}"))
    return out


def measure(omap: ObstacleMap, ob: Observer, repeats: int) -> dict:
    free = ~omap.occupied
    best, med, V = timed(lambda: raw_field(omap, ob), repeats)
    b_best, b_med, _ = timed(
        lambda: ball_visibility(V, omap.vehicle_radius, omap.resolution), repeats
    )
    t0 = time.perf_counter()
    E = exact_field(omap, ob)
    t_exact = time.perf_counter() - t0
    n = int(np.prod(omap.grid.shape))
    return {
        "observer": ob.name,
        "position": np.round(ob.position, 3).tolist(),
        "sweep_ms_best": 1e3 * best,
        "sweep_ms_median": 1e3 * med,
        "ball_ms_best": 1e3 * b_best,
        "ball_ms_median": 1e3 * b_med,
        "exact_ms": 1e3 * t_exact,
        "voxels_per_ns": n / (best * 1e9),
        "ns_per_voxel": best * 1e9 / n,
        "disagreement": disagreement(V, E, free),
        "seen_share_exact": float((E[free] >= SEEN).mean()),
    }


def plot(omap: ObstacleMap, ob: Observer, path: Path, z: float = -1.0) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    k = int(np.floor((z - omap.grid.origin[2]) / omap.resolution))
    V, E = raw_field(omap, ob), exact_field(omap, ob)
    free = ~omap.occupied
    bad = ((V >= SEEN) != (E >= SEEN)) & free
    ext = [omap.bounds_min[1], omap.bounds_max[1], omap.bounds_min[0], omap.bounds_max[0]]
    fig, axes = plt.subplots(1, 2, figsize=(11, 9), sharey=True)
    for ax, field, title in ((axes[0], V, "sweep (soft)"), (axes[1], E, "exact traversal")):
        img = np.where(omap.occupied[:, :, k], np.nan, field[:, :, k])
        ax.imshow(img, origin="lower", extent=ext, cmap="viridis", vmin=0, vmax=1)
        ax.contour(
            np.linspace(ext[0], ext[1], E.shape[1]),
            np.linspace(ext[2], ext[3], E.shape[0]),
            E[:, :, k],
            levels=[SEEN],
            colors="w",
            linewidths=0.8,
        )
        ax.plot(ob.position[1], ob.position[0], "r*", ms=14)
        ax.set_title(f"{title}, z = {z} m")
        ax.set_xlabel("east (m)")
    yx = np.argwhere(bad[:, :, k])
    c = omap.grid.centres(np.c_[yx, np.full(len(yx), k)])
    axes[1].plot(c[:, 1], c[:, 0], "rs", ms=2, label=f"disagree ({len(yx)} voxels)")
    axes[1].legend(loc="upper right")
    axes[0].set_ylabel("north (m)")
    fig.suptitle(
        f"Visibility from {ob.name} at {np.round(ob.position, 2).tolist()} (white: exact edge)"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plan_exposure(repeats: int) -> dict:
    """Plan time and exposure per cover mode on lwall_watched (see the module docstring)."""
    world = load_world("lwall_watched")
    omap = ObstacleMap.from_world(world)
    obs, goal = tuple(world.observers), world.goal("north_east")
    rate_field(ObstacleMap.from_world(world), obs, DetectionModel())  # warm-up (numba load)
    fresh = ObstacleMap.from_world(world)
    fresh.distance  # noqa: B018 (built before the clock starts)
    t0 = time.perf_counter()
    rate_field(fresh, obs, DetectionModel())
    t_rate = time.perf_counter() - t0
    modes = [CoverMode.NONE, CoverMode.WALL, CoverMode.SIGHT, CoverMode.BOTH, "priced"]
    cfgs = {m: PlannerConfig(cost=cover_cost(m), observers=obs) for m in modes[:4]}
    # the wall search, paying for the exposure samples at a weight too small to steer it:
    # the per-edge price of the term alone
    cfgs["priced"] = PlannerConfig(cost=cover_cost(CoverMode.BOTH, 1e-9), observers=obs)
    times: dict = {m: [] for m in modes}
    res = {m: plan(omap, world.start, goal, cfgs[m]) for m in modes}  # warm-up (and compile)
    for r in range(repeats):
        for m in modes[r % len(modes) :] + modes[: r % len(modes)]:
            out = plan(omap, world.start, goal, cfgs[m], now=time.perf_counter)
            times[m].append(out.plan_time)
    vis = Visibility.of(omap, obs)
    samples = {}
    for m in modes:
        t = res[m].trajectory.times(0.02)
        samples[m] = (t, res[m].trajectory.sample(t)[0])
    rows = []
    for m in modes:
        e = trajectory_exposure(vis, DetectionModel(), *samples[m], samples[CoverMode.NONE])
        med = float(np.median(times[m]))
        rows.append({
            "cover": getattr(m, "value", m), "w_seen": cfgs[m].cost.w_seen,
            "rho_c": cfgs[m].cost.rho_c,
            "plan_ms_median": 1e3 * med, "plan_ms_best": 1e3 * float(min(times[m])),
            "expansions": res[m].expansions, "us_per_expansion": 1e6 * med / res[m].expansions,
            "exposure": e.to_dict(),
        })  # fmt: skip
    by = {r["cover"]: r for r in rows}
    return {
        "scene": "lwall_watched", "goal": "north_east", "repeats": repeats,
        "rate_field_ms": 1e3 * t_rate, "rows": rows,
        "sight_over_wall_plan_time": by["sight"]["plan_ms_median"] / by["wall"]["plan_ms_median"],
        "both_over_wall_plan_time": by["both"]["plan_ms_median"] / by["wall"]["plan_ms_median"],
        "sight_over_wall_us_per_expansion": by["sight"]["us_per_expansion"]
        / by["wall"]["us_per_expansion"],
        "priced_over_wall_plan_time": by["priced"]["plan_ms_median"]
        / by["wall"]["plan_ms_median"],
    }  # fmt: skip


def print_planner(p: dict) -> None:
    print(f"rate field (sweep + ball + rate, fresh map): {p['rate_field_ms']:.1f} ms")
    for r in p["rows"]:
        e = r["exposure"]
        print(
            f"cover {r['cover']:6s} w_seen {r['w_seen']:5.1g} plan {r['plan_ms_median']:6.1f} ms "
            f"median / {r['plan_ms_best']:6.1f} best, {r['expansions']:5d} expansions "
            f"({r['us_per_expansion']:5.1f} us each); T {e['duration']:.2f} s, seen "
            f"{e['time_visible']:.2f} s, Lambda {e['integrated_rate']:.3f}, "
            f"P {e['p_detect']:.2f}"
        )
    print(
        f"plan time sight / wall {p['sight_over_wall_plan_time']:.2f}, both / wall "
        f"{p['both_over_wall_plan_time']:.2f}, per expansion sight / wall "
        f"{p['sight_over_wall_us_per_expansion']:.2f}; the wall search priced with the "
        f"exposure samples / without {p['priced_over_wall_plan_time']:.2f}"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="bench_visibility", description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--random", type=int, default=8, help="random observers in the L-wall cage")
    ap.add_argument("--quick", action="store_true", help="5 repeats, 2 random observers")
    ap.add_argument("--plan", action="store_true", help="also the planner with exposure")
    ap.add_argument("--plan-only", action="store_true", help="only the planner with exposure")
    args = ap.parse_args(argv)
    if args.quick:
        args.repeats, args.random = 5, 2
    planner = plan_exposure(args.repeats) if args.plan or args.plan_only else None
    if planner is not None:
        print_planner(planner)
    if args.plan_only:
        RESULTS.mkdir(exist_ok=True)
        out = RESULTS / "visibility.json"
        old = json.loads(out.read_text()) if out.exists() else {}
        out.write_text(json.dumps({**old, "planner": planner}, indent=1))
        return 0
    rows = []
    lwall = load_world("lwall_cage")
    omap = ObstacleMap.from_world(lwall, vehicle_radius=RADIUS)
    sentry = load_world("lwall_watched").observers[0]
    for ob in [sentry, *random_observers(lwall, omap, args.random, seed=3)]:
        rows.append({"scene": "lwall_cage", **measure(omap, ob, args.repeats)})
    for name in shipped_worlds():
        world = load_world(name)
        if not world.observers or name == "lwall_watched":
            continue
        m = ObstacleMap.from_world(world, vehicle_radius=RADIUS)
        for ob in world.observers:
            rows.append({"scene": name, **measure(m, ob, args.repeats)})
    for r in rows:
        print(
            f"{r['scene']:13s} {r['observer']:10s} sweep {r['sweep_ms_best']:5.2f} ms best / "
            f"{r['sweep_ms_median']:5.2f} median ({r['voxels_per_ns']:.3f} voxels/ns), ball "
            f"{r['ball_ms_best']:5.2f} / {r['ball_ms_median']:5.2f} ms, "
            f"exact {r['exact_ms']:6.0f} ms, disagree "
            f"{100 * r['disagreement']:.2f} % (seen {100 * r['seen_share_exact']:.0f} %)"
        )
    lw = [r for r in rows if r["scene"] == "lwall_cage"]
    summary = {
        "grid": list(omap.grid.shape),
        "voxels": int(np.prod(omap.grid.shape)),
        "lwall_sweep_ms_median_of_medians": float(np.median([r["sweep_ms_median"] for r in lw])),
        "lwall_ball_ms_median": float(np.median([r["ball_ms_median"] for r in lw])),
        "lwall_ball_ms_best": float(min(r["ball_ms_best"] for r in lw)),
        "lwall_disagreement_max": float(max(r["disagreement"] for r in lw)),
        "all_disagreement_max": float(max(r["disagreement"] for r in rows)),
        "all_disagreement_median": float(np.median([r["disagreement"] for r in rows])),
    }
    print(json.dumps(summary, indent=1))
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "visibility.json").write_text(
        json.dumps({"summary": summary, "rows": rows, "planner": planner}, indent=1)
    )
    plot(omap, sentry, RESULTS / "visibility.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
