"""Corridor generation on the L-wall scene: SDP path vs greedy vs the full unpruned SDP.

    python -m benchmarks.run corridor        (or: python -m benchmarks.bench_corridor [--quick])

Clouds of 1k, 5k, 20k and 100k points on the L-wall's surfaces (area-weighted uniform
samples, seeded). For each size, regions at the same positions near the corner:
  sdp     generate_region(method="sdp"): crop, nearest 64 + cuts, Clarabel direct, planes, repair
  greedy  generate_region(method="greedy"): plane-only
  full    the SDP on every point with cvxpy + Clarabel (no crop, no pruning), as in the thesis
          (skipped when the previous size predicts more than ~10 s per solve)
Reports time per region (median / p90 / max over 3 passes of 30 positions), planes, region
volume, the depth the thesis's tangent polytope (before repair) lets cropped points in, the
map build and update times at 100k, and both methods' volume in the closed box room.
Writes benchmarks/results/corridor.json and corridor.png.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from common.world import load_world
from guidance.corridor import Method, generate_region
from guidance.corridor.discrimination import solve_cvxpy
from guidance.corridor.ellipsoid import sample_boundary
from guidance.corridor.planes import ellipsoid_planes
from guidance.corridor.polytope import depth_inside, volume
from guidance.corridor.pruning import box_points, vehicle_points
from guidance.obstacle_map import ObstacleMap

RESULTS = Path(__file__).resolve().parent / "results"
RADIUS = 0.25
BOX_HALF = 2.0
SIZES = (1_000, 5_000, 20_000, 100_000)
FULL_LIMIT_S = 10.0
REPEATS = 3  # timing passes over the positions


def surface_cloud(world, n: int, rng: np.random.Generator) -> np.ndarray:
    """n points uniform on the surfaces of the world's boxes (area-weighted)."""
    faces = []
    for box in world.obstacles:
        ext = box.max - box.min
        for a in range(3):
            b, c = [k for k in range(3) if k != a]
            for v in (box.min[a], box.max[a]):
                faces.append((a, b, c, v, box, ext[b] * ext[c]))
    area = np.array([f[5] for f in faces])
    which = rng.choice(len(faces), size=n, p=area / area.sum())
    pts = np.empty((n, 3))
    for i, (a, b, c, v, box, _) in enumerate(faces):
        k = which == i
        pts[k, a] = v
        pts[k, b] = rng.uniform(box.min[b], box.max[b], k.sum())
        pts[k, c] = rng.uniform(box.min[c], box.max[c], k.sum())
    return pts


def positions_near_corner(world, rng: np.random.Generator, n: int) -> np.ndarray:
    """Free positions (clearance > radius + 0.1 m from the boxes) within 1.5 m of the corner."""
    corner = np.array([6.4, 4.2, -0.9])
    out = []
    while len(out) < n:
        p = corner + rng.uniform([-1.5, -1.5, -0.6], [1.5, 1.5, 0.6])
        if min(b.distance(p)[0] for b in world.obstacles) > RADIUS + 0.1:
            out.append(p)
    return np.array(out)


def stats(values) -> dict:
    v = np.asarray(values, float)
    return {
        "median": float(np.median(v)),
        "p90": float(np.percentile(v, 90)),
        "max": float(v.max()),
        "n": int(len(v)),
    }


def thesis_depth(region, points: np.ndarray) -> float:
    """How deep (m) the cropped obstacle points (those the SDP saw) lie inside the thesis's
    tangent polytope: 14 planes from Algorithms 2-3, no repair, no radius."""
    e = region.ellipsoid
    A, b = ellipsoid_planes(e, sample_boundary(e, 3, 5), 5)
    reach = region.box_half + region.vehicle_radius
    seen = points[np.max(np.abs(points - region.position), axis=1) <= reach]
    return float(max(depth_inside(A, b, seen, 0.0).max(), 0.0))


def full_solve(points: np.ndarray, p: np.ndarray) -> float:
    t = time.perf_counter()
    rel = points - p
    d_min = float(np.min(np.linalg.norm(rel, axis=1)))
    sol = solve_cvxpy(
        vehicle_points(min(RADIUS, 0.5 * d_min)),
        np.vstack([rel, box_points(-(BOX_HALF + RADIUS), BOX_HALF + RADIUS)]),
    )
    if not sol.ok:
        raise RuntimeError(f"full solve failed: {sol.status}")
    return time.perf_counter() - t


def bench_size(
    world, n: int, positions: np.ndarray, rng, run_full: bool, n_full: int, rows_done: int
) -> dict:
    pts = surface_cloud(world, n, rng)

    class Cloud:  # what generate_region reads from an ObstacleMap (finite points, a radius)
        points, vehicle_radius = pts, RADIUS

    row: dict = {"points": n}
    for method in (Method.SDP, Method.GREEDY):
        generate_region(Cloud, positions[0], method=method, box_half=BOX_HALF)  # warm
        # Timing passes first, with nothing in between (a quality check over every point
        # between calls evicts the cloud from the caches and doubles the time at 100k).
        times = []
        for _ in range(REPEATS):
            for p in positions:
                t = time.perf_counter()
                generate_region(Cloud, p, method=method, box_half=BOX_HALF)
                times.append(time.perf_counter() - t)
        planes, vols, depth, cuts, repair, tdepth = [], [], [], [], [], []
        for p in positions:
            r = generate_region(Cloud, p, method=method, box_half=BOX_HALF)
            if not r.ok:
                raise RuntimeError(f"{method.value} failed at {p}: {r.reason}")
            planes.append(r.n_planes)
            vols.append(volume(r.A, r.b, p))
            depth.append(float(depth_inside(r.A, r.b, pts, RADIUS).max()))
            cuts.append(r.n_cuts)
            repair.append(r.n_repair)
            if method is Method.SDP:
                tdepth.append(thesis_depth(r, pts))
        row[method.value] = {
            "time_s": stats(times),
            "planes": stats(planes),
            "volume_m3": stats(vols),
            "max_inflated_depth_m": float(max(depth)),
            "cut_rounds": stats(cuts),
            "repair_planes": stats(repair),
        }
        if tdepth:
            row[method.value]["thesis_polytope_depth_m"] = stats(tdepth)
        print(
            f"  {n:>7} {method.value:>6}: median {1e3 * np.median(times):7.2f} ms  p90 "
            f"{1e3 * np.percentile(times, 90):7.2f} ms  planes {np.median(planes):4.0f}  "
            f"volume {np.median(vols):6.2f} m^3  worst inflated depth {max(depth):+.1e} m",
            flush=True,
        )
    if run_full:
        if not rows_done:
            full_solve(pts, positions[0])  # warm cvxpy's first canonicalisation
        times = [full_solve(pts, p) for p in positions[:n_full]]
        row["full"] = {"time_s": stats(times)}
        print(
            f"  {n:>7}   full: median {1e3 * np.median(times):7.1f} ms (cvxpy+Clarabel, all)",
            flush=True,
        )
    else:
        row["full"] = {
            "skipped": f"predicted > {FULL_LIMIT_S:.0f} s per solve from the previous size"
        }
        print(f"  {n:>7}   full: skipped (predicted > {FULL_LIMIT_S:.0f} s per solve)", flush=True)
    row["ratio_sdp_over_greedy"] = (
        row["sdp"]["time_s"]["median"] / row["greedy"]["time_s"]["median"]
    )
    if "time_s" in row["full"]:
        row["ratio_full_over_sdp"] = (
            row["full"]["time_s"]["median"] / row["sdp"]["time_s"]["median"]
        )
    return row


def bench_map_build(world, rng, n: int = 100_000, reps: int = 5) -> dict:
    """ObstacleMap build (points, KD-tree, occupancy, EDT) and incremental updates at n points."""
    pts = surface_cloud(world, n, rng)
    times = []
    for _ in range(reps):
        t = time.perf_counter()
        m = ObstacleMap(
            pts, world.bounds.min, world.bounds.max, resolution=0.1, vehicle_radius=RADIUS
        )
        times.append(time.perf_counter() - t)
    add, rem, tree = [], [], []
    for _ in range(reps):
        c = rng.uniform(world.bounds.min + 0.5, world.bounds.max - 0.5)
        t = time.perf_counter()
        m.add_points(c + rng.normal(scale=0.1, size=(200, 3)))
        add.append(time.perf_counter() - t)
        t = time.perf_counter()
        m.remove_points_in_box(c - 0.3, c + 0.3)
        rem.append(time.perf_counter() - t)
        t = time.perf_counter()
        _ = m.tree  # the lazy KD-tree rebuild after the two updates
        tree.append(time.perf_counter() - t)
    out = {
        "points": n,
        "grid": list(m.grid.shape),
        "build_s": stats(times),
        "add_200_points_s": stats(add),
        "remove_box_s": stats(rem),
        "kdtree_rebuild_s": stats(tree),
    }
    print(
        f"  map at {n} points: build median {1e3 * np.median(times):.1f} ms "
        f"(grid {m.grid.shape}); add 200 points {1e3 * np.median(add):.1f} ms; remove a box "
        f"{1e3 * np.median(rem):.1f} ms; KD-tree rebuild {1e3 * np.median(tree):.1f} ms",
        flush=True,
    )
    return out


def bench_box_room(n_pos: int) -> dict:
    """Volume and planes of both methods in the closed box room (walls only, 5 cm samples)."""
    world = load_world("box_room")
    m = ObstacleMap.from_world(world, resolution=0.1, vehicle_radius=RADIUS, surface_spacing=0.05)
    rng = np.random.default_rng(7)
    p = rng.uniform(world.bounds.min + 0.3, world.bounds.max - 0.3, size=(n_pos, 3))
    out = {"points": len(m.points)}
    for method in (Method.SDP, Method.GREEDY):
        vols, planes, times = [], [], []
        for q in p:
            r = generate_region(m, q, method=method, box_half=BOX_HALF)
            vols.append(volume(r.A, r.b, q))
            planes.append(r.n_planes)
            times.append(r.timing["total"])
        out[method.value] = {
            "volume_m3": stats(vols),
            "planes": stats(planes),
            "time_s": stats(times),
        }
        print(
            f"  box_room {method.value:>6}: volume {np.median(vols):.2f} m^3 (free space for the "
            f"centre {np.prod(world.bounds.max - world.bounds.min - 2 * RADIUS):.2f}), planes "
            f"{np.median(planes):.0f}, median {1e3 * np.median(times):.2f} ms",
            flush=True,
        )
    return out


def draw(results: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = results["sizes"]
    n = [r["points"] for r in rows]
    fig, ax = plt.subplots(1, 3, figsize=(14, 4.2))
    for key, style in (("sdp", "o-"), ("greedy", "s-"), ("full", "^--")):
        xs = [r["points"] for r in rows if "time_s" in r[key]]
        med = [1e3 * r[key]["time_s"]["median"] for r in rows if "time_s" in r[key]]
        p90 = [1e3 * r[key]["time_s"]["p90"] for r in rows if "time_s" in r[key]]
        (line,) = ax[0].plot(xs, med, style, label=f"{key} median")
        ax[0].plot(xs, p90, ":", color=line.get_color(), label=f"{key} p90")
    ax[0].axhline(20, color="grey", lw=0.8)
    ax[0].axhline(2, color="grey", lw=0.8)
    ax[0].set(
        xscale="log",
        yscale="log",
        xlabel="obstacle points",
        ylabel="ms per region",
        title="time per region (targets at 20k: 20 ms sdp, 2 ms greedy)",
    )
    ax[0].legend(fontsize=7)
    for key in ("sdp", "greedy"):
        ax[1].plot(n, [r[key]["volume_m3"]["median"] for r in rows], "o-", label=key)
        ax[2].plot(n, [r[key]["planes"]["median"] for r in rows], "o-", label=key)
    ax[1].set(xscale="log", xlabel="obstacle points", ylabel="m^3", title="region volume (median)")
    ax[1].set_ylim(bottom=0)
    ax[2].set_ylim(bottom=0)
    ax[2].set(
        xscale="log",
        xlabel="obstacle points",
        ylabel="planes",
        title="planes incl. the local box's 6 (median)",
    )
    ax[1].legend()
    ax[2].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bench_corridor", description=__doc__.splitlines()[0])
    parser.add_argument(
        "--quick", action="store_true", help="fewer positions and sizes (development)"
    )
    args = parser.parse_args(argv if argv is not None else [])
    world = load_world("lwall_cage")
    rng = np.random.default_rng(2026)
    n_pos = 8 if args.quick else 30
    positions = positions_near_corner(world, rng, n_pos)
    sizes = SIZES[:3] if args.quick else SIZES
    print(
        f"corridor: L-wall scene, {n_pos} positions near the corner, radius {RADIUS} m, "
        f"box +-{BOX_HALF} m",
        flush=True,
    )
    rows, full_s = [], 0.0
    for n in sizes:
        predicted = full_s * n / rows[-1]["points"] if rows else 0.0
        row = bench_size(
            world,
            n,
            positions,
            rng,
            run_full=predicted <= FULL_LIMIT_S,
            n_full=3 if n >= 20_000 else 5,
            rows_done=len(rows),
        )
        if "time_s" in row["full"]:
            full_s = row["full"]["time_s"]["median"]
        rows.append(row)
    results = {
        "scene": "lwall_cage",
        "radius_m": RADIUS,
        "box_half_m": BOX_HALF,
        "positions": n_pos,
        "sizes": rows,
        "map": bench_map_build(world, rng),
        "box_room": bench_box_room(n_pos),
    }
    RESULTS.mkdir(exist_ok=True)
    out = RESULTS / "corridor.json"
    out.write_text(json.dumps(results, indent=2))
    draw(results, RESULTS / "corridor.png")
    print(f"corridor: wrote {out} and corridor.png", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
