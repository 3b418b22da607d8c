"""Scale: memory and time of the site map, the window and the coarse-then-fine plan, by site size.

    python -m benchmarks.run scale        (or: python -m benchmarks.bench_scale [--quick])

Sites from ``guidance.scenarios.site.generate_site`` (seed 1) of 25, 50, 100 and 200 m square,
30 m tall, sampled at the density of 5 million points over the 200 m site. Each size runs in its
own process (so its resident memory is its own) and reports:
  rss_mb            peak resident memory of that process (VmHWM), and the maps' own bytes
  build             SiteMap: the points bucketed by 1 m cell, coarse occupancy and distances
  merge             a 100k-point scan into the SiteMap (80k re-seen points near the vehicle,
                    jittered 2 cm, and 20k on a new 2 m object in the air): median of 5, and
                    the least (``*_least_s``: the machine's load shows in the median)
  window_scan       the part of that scan inside the window, into the window's ObstacleMap
  scroll            a window re-centred and refilled (one ObstacleMap build): median of 5
  route             the coarse route start -> goal (150 m apart at 200 m, the far corner below)
  plan              route + local goal + the cover-seeking planner in the window: median of 3
  corridor          generate_region in the window at 20 points of the fine plan, against the
                    same in the L-wall cage at 20 points of its plan: per point the least of 3
                    calls, then median and p90 over the points
  tick              GuidanceStack ticks over 20 s of a linear-model flight toward the goal on
                    the scrolling window (scale/fly.py's SiteGuidance: window rebuilds and inline
                    plans included), against 20 s of the L-wall cage's "hidden" flight, a tick
                    of each in turn: wall median and p90, the parts' (plan, region, cost, mpc)
                    median and mean
Writes benchmarks/results/scale.json and scale.png.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
SIZES = (25.0, 50.0, 100.0, 200.0)
POINTS_AT_200 = 5_000_000
START = np.array([4.0, 4.0, -3.0])
ROUTE_M = 150.0
FLIGHT_S = 20.0  # s of flight for the tick figures


def _rss_mb(key: str = "VmHWM") -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(key + ":"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def _median_time(f, repeats: int) -> tuple[float, object]:
    """Median wall time of f(i), i = 0 .. repeats - 1 (the least goes to ``_LEAST``), and the
    last result."""
    times, out = [], None
    for i in range(repeats):
        t0 = time.perf_counter()
        out = f(i)
        times.append(time.perf_counter() - t0)
    _LEAST.append(float(np.min(times)))
    return float(np.median(times)), out


_LEAST: list[float] = []  # the least time of each _median_time call, in call order


def _per_call(f, items, passes: int = 3) -> dict:
    """Per item the least of ``passes`` calls (a loaded machine preempts single calls for
    ~10 ms), then the median and p90 over the items (ms)."""
    best = np.full(len(items), np.inf)
    for _ in range(passes):
        for i, item in enumerate(items):
            t0 = time.perf_counter()
            f(item)
            best[i] = min(best[i], time.perf_counter() - t0)
    ms = 1e3 * best
    return {"median": float(np.median(ms)), "p90": float(np.percentile(ms, 90)), "n": len(ms)}


def _ticks(flights) -> list[dict]:
    """FLIGHT_S of the linear model under each (tick, model, start) of ``flights``, their ticks
    interleaved (so the machine's load falls on all alike): per flight the median and p90 ms of
    the tick's wall time, and the median and mean of its parts (GuidanceOutput.timing)."""
    from guidance.model import N_STATE, POS

    xs, rows = [], [[] for _ in flights]
    for _, _, start in flights:
        x = np.zeros(N_STATE)
        x[POS] = start
        xs.append(x)
    for k in range(int(round(FLIGHT_S / 0.1))):
        for i, (tick, model, _) in enumerate(flights):
            t0 = time.perf_counter()
            out = tick(xs[i], k * 0.1)
            tm = out.timing
            rows[i].append((time.perf_counter() - t0, tm.plan, tm.region, tm.cost, tm.mpc))
            xs[i] = model.Ad @ xs[i] + model.Bd @ out.u + model.w_bar
    names = ("wall", "plan", "region", "cost", "mpc")
    stats = []
    for r in rows:
        ms = 1e3 * np.array(r)
        stats.append({"median": float(np.median(ms[:, 0])),
                      "p90": float(np.percentile(ms[:, 0], 90)),
                      "parts_median": dict(zip(names, np.median(ms, 0).tolist(), strict=True)),
                      "parts_mean": dict(zip(names, ms.mean(0).tolist(), strict=True))})
    return stats


def _goal(site, start: np.ndarray) -> np.ndarray:
    """A free point (3 m up, 2 m from everything) ROUTE_M from the start along the diagonal,
    or the far corner when the site is smaller."""
    direction = np.array([1.0, 1.0, 0.0]) / np.sqrt(2.0)
    far = site.size - 4.0
    reach = min(ROUTE_M, (far - start[0]) * np.sqrt(2.0))
    want = start + reach * direction
    rng = np.random.default_rng(0)
    for radius in np.arange(0.0, 20.0, 0.5):
        cand = want + np.c_[rng.uniform(-radius, radius, (64, 2)), np.zeros(64)]
        cand[:, :2] = np.clip(cand[:, :2], 2.0, site.size - 2.0)
        ok = site.distance(cand) > 2.0
        if ok.any():
            return cand[np.flatnonzero(ok)[0]]
    raise RuntimeError("no free goal found")


def _scan(site, smap, at: np.ndarray, k: int, rng) -> np.ndarray:
    """100k points: 80k stored points near ``at`` re-seen with 2 cm noise, 20k on a new
    2 m cube hanging 6 m up (moved each scan, so every scan has new cells)."""
    near = smap.store.in_box(at - [15, 15, 10], at + [15, 15, 1])
    seen = near[rng.integers(0, len(near), 80_000)] + rng.normal(0, 0.02, (80_000, 3))
    centre = at + np.array([3.0 + k, -2.0, -3.0])
    new = centre + rng.uniform(-1.0, 1.0, (20_000, 3))
    return np.concatenate([seen, new])


def one(size: float) -> dict:
    """Every figure for one site size (run in a fresh process)."""
    from common.world import load_world
    from guidance.corridor import generate_region
    from guidance.obstacle_map import ObstacleMap
    from guidance.planner.plan import plan
    from guidance.scale.fly import SiteFlightConfig, SiteGuidance
    from guidance.scale.hierarchy import FarConfig, plan_far
    from guidance.scale.site_map import SiteMap
    from guidance.scale.window import LocalWindow
    from guidance.scenarios.lwall import LwallConfig
    from guidance.scenarios.site import generate_site
    from guidance.stack import GuidanceStack

    out: dict = {"size_m": size, "rss_start_mb": _rss_mb("VmRSS")}
    # warm the compiled kernels on a small site first (numba's cache load, not our time)
    small = generate_site(1, 25.0)
    smap_w = SiteMap(small.sample(50_000, 1), *small.bounds)
    win_w = LocalWindow(smap_w.store, small.bounds)
    plan_far(smap_w, win_w, START, np.array([20.0, 20.0, -3.0]))
    del smap_w, win_w

    t0 = time.perf_counter()
    site = generate_site(1, size)
    n = int(round(POINTS_AT_200 * (size / 200.0) ** 2))
    points = site.sample(n, 1)
    out["generate_s"] = time.perf_counter() - t0
    out["points"] = len(points)
    out["spacing_m"] = site.spacing(n)
    t0 = time.perf_counter()
    smap = SiteMap(points, *site.bounds)
    out["build_s"] = time.perf_counter() - t0
    del points
    out["map_mb"] = smap.nbytes / 2**20
    out["coarse_cells"] = int(np.prod(smap.coarse.grid.shape))
    out["dense_voxels_at_0.1"] = int(np.prod(np.ceil((site.bounds[1] - site.bounds[0]) / 0.1)))

    win = LocalWindow(smap.store, site.bounds)
    win.place(START)
    out["window_points"] = len(win.omap.points)
    out["window_voxels"] = int(np.prod(win.omap.grid.shape))
    goal = _goal(site, START)
    out["route_straight_m"] = float(np.linalg.norm(goal - START))
    config = FarConfig()
    smap.free_rate(config.route)  # the per-map cell rates, kept until the next merge
    out["plan_s"], far = _median_time(
        lambda i: plan_far(smap, win, START + [0, 0, -0.1 * i], goal, config,
                           now=time.perf_counter), 3)
    out["plan_least_s"] = _LEAST[-1]
    out.update(route_s=far.route_time, fine_s=far.fine_time, route_m=far.route.length,
               route_expansions=far.route.expansions, route_status=far.route.status.value,
               fine_status=None if far.fine is None else far.fine.status.value,
               fine_expansions=None if far.fine is None else far.fine.expansions)
    if far.ok:
        tr = far.fine.trajectory
        at = tr.sample(np.linspace(0, tr.duration, 20))[0]
        b = (win.omap.bounds_min, win.omap.bounds_max)
        generate_region(win.omap, at[0], bounds=b, timer=None)  # the KD-tree's lazy build
        out["corridor_window_ms"] = _per_call(
            lambda p: generate_region(win.omap, p, bounds=b, timer=None), at)
    world = load_world("lwall_cage")
    cage = ObstacleMap.from_world(world)
    cplan = plan(cage, world.start, world.goal("hidden"))
    tr = cplan.trajectory
    at = tr.sample(np.linspace(0, tr.duration, 20))[0]
    b = (cage.bounds_min, cage.bounds_max)
    generate_region(cage, at[0], bounds=b, timer=None)
    out["corridor_cage_ms"] = _per_call(lambda p: generate_region(cage, p, bounds=b, timer=None),
                                        at)
    # the tick: 20 s of flight toward the goal on the window, against the L-wall cage's flight
    guide = SiteGuidance(smap, SiteFlightConfig())
    guide.set_goal(goal, START, 0.0)
    stack = GuidanceStack(world, LwallConfig().stack)
    stack.set_goal(world.goal("hidden"), 0.0)
    out["tick_window_ms"], out["tick_cage_ms"] = _ticks(
        [(guide.tick, guide.stack.model, START), (stack.tick, stack.model, world.start)])
    out["flight_windows"] = guide.scrolls
    # the scans last: their new objects (dense clouds) would sit by the flights above
    rng = np.random.default_rng(1)
    scans = [_scan(site, smap, START, k, rng) for k in range(5)]
    out["merge_s"], _ = _median_time(lambda i: smap.merge_scan(scans[i]), 5)
    out["merge_least_s"] = _LEAST[-1]
    out["window_scan_s"], _ = _median_time(lambda i: win.add_points(scans[i]), 5)
    shifts = [np.r_[np.clip(START[:2] + [4.0 * (i + 1), 2.0 * i], 4.0, size - 4.0), START[2]]
              for i in range(5)]
    out["scroll_s"], _ = _median_time(lambda i: win.place(shifts[i]), 5)
    out["scroll_least_s"] = _LEAST[-1]
    out["rss_mb"] = _rss_mb("VmHWM")
    return out


def plot(runs: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    size = [r["size_m"] for r in runs]
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.2))
    a.plot(size, [r["rss_mb"] for r in runs], "o-", label="peak RSS (process)")
    a.plot(size, [r["map_mb"] for r in runs], "s-", label="SiteMap arrays")
    a.plot(size, [r["dense_voxels_at_0.1"] * 5 / 2**20 for r in runs], "x--",
           label="one dense 0.1 m grid (5 B/voxel, not built)")
    a.axhline(1536, color="r", lw=0.8, ls=":", label="goal 1.5 GB")
    a.set(xlabel="site side (m)", ylabel="MB", yscale="log", title="memory")
    a.legend(fontsize=8)
    for key, label in (("build_s", "global map build"), ("merge_s", "100k scan merge"),
                       ("scroll_s", "window scroll"), ("route_s", "coarse route"),
                       ("plan_s", "plan (route + window)")):
        b.plot(size, [r.get(key) or np.nan for r in runs], "o-", label=label)
    for key, label in (("corridor_window_ms", "corridor (median)"),
                       ("corridor_cage_ms", "corridor in the cage"),
                       ("tick_window_ms", "tick (median)"), ("tick_cage_ms", "tick in the cage")):
        b.plot(size, [1e-3 * r[key]["median"] if key in r else np.nan for r in runs],
               "^--" if "cage" in key else "^-", label=label)
    b.axhline(1.0, color="r", lw=0.8, ls=":")
    b.axhline(0.02, color="r", lw=0.8, ls=":")
    b.set(xlabel="site side (m)", ylabel="s", yscale="log", title="time")
    b.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="bench_scale", description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="sites of 25 and 50 m only")
    ap.add_argument("--one", type=float, help=argparse.SUPPRESS)  # a child: one size, JSON out
    ap.add_argument("--out", default=str(RESULTS / "scale.json"))
    args = ap.parse_args(argv)
    if args.one is not None:
        print(json.dumps(one(args.one)))
        return 0
    sizes = SIZES[:2] if args.quick else SIZES
    runs = []
    for size in sizes:
        print(f"  scale: site {size:.0f} m ...", flush=True)
        proc = subprocess.run([sys.executable, "-m", "benchmarks.bench_scale", "--one",
                               str(size)], capture_output=True, text=True, timeout=1800)
        if proc.returncode != 0:
            print(f"bench_scale: site {size} m failed:\n{proc.stderr[-2000:]}", file=sys.stderr)
            return 1
        r = json.loads(proc.stdout.strip().splitlines()[-1])
        runs.append(r)
        corridor = r.get("corridor_window_ms", {}).get("median", float("nan"))
        print(f"  scale: {size:4.0f} m  {r['points']:>9,} pts  rss {r['rss_mb']:7.1f} MB  "
              f"build {r['build_s']:.2f} s  merge {1e3 * r['merge_s']:.1f} "
              f"(least {1e3 * r['merge_least_s']:.1f}) ms  scroll "
              f"{1e3 * r['scroll_s']:.0f} ms  route {r['route_straight_m']:.0f} m "
              f"{1e3 * (r['route_s'] or 0):.0f} ms  plan {1e3 * r['plan_s']:.0f} ms "
              f"({r['fine_status']})  corridor median {corridor:.2f} "
              f"vs cage {r['corridor_cage_ms']['median']:.2f} ms  tick median "
              f"{r['tick_window_ms']['median']:.1f} vs cage {r['tick_cage_ms']['median']:.1f} ms",
              flush=True)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"runs": runs}, indent=1))
    plot(runs, out.with_suffix(".png"))
    print(f"wrote {out} and {out.with_suffix('.png')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
