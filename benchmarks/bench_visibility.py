"""Visibility fields per observer: the compiled sweep against the exact voxel traversal.

    python -m benchmarks.run visibility        (or: python -m benchmarks.bench_visibility [--quick])

Scenes: the L-wall cage (122 x 61 x 30 voxels at 0.1 m) with the ``lwall_watched`` sentry and
seeded random free observers, and every shipped scene that lists observers. Per observer, side
by side in one run: the sweep alone (``raw_field(..., band=None)``), the field as the planner
gets it (``ball_field``: ``visibility_field`` without the memo; sweep, exact shadow edges,
ball) now and before (``--before REV``, default main at 4ad4c0b, run on a ``git archive`` of
that commit in a subprocess), and the exact traversal (the oracle, every free voxel, on
numba's threads); CPU time of the calling thread (best and median of ``--repeats`` after a
warm-up; the wall time's median too, which the shared machine's load spreads), and the share
of free voxels where the sweep, the old field's and the new field's centre line of sight
(``raw_field``) disagree with the exact traversal on "seen" (V >= 0.5), with the voxels
re-cast exactly. Writes benchmarks/results/visibility.json, visibility_times.png (the times
and disagreements per L-wall observer) and visibility.png (one horizontal slice of the
sentry's sweep, field and exact traversal, with the disagreeing voxels).

The planner and the MPC with the exposure cost (``--plan``, ``--plan-only``): see
benchmarks/visibility_plan.py; written under "planner" and "mpc" in visibility.json.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

import numpy as np

from common.world import Observer, load_world, shipped_worlds
from guidance.obstacle_map import ObstacleMap
from guidance.visibility import SEEN, disagreement, exact_field, raw_field
from guidance.visibility.field import EDGE_BAND, ball_field

from .visibility_plan import mpc_exposure, plan_exposure, print_mpc, print_planner

RESULTS = Path(__file__).resolve().parent / "results"
REPO = Path(__file__).resolve().parents[1]
RADIUS = 0.25
BEFORE = "4ad4c0b"  # main before the visfield2 branch (965dd41: before visfield, a grey ball)


def random_observers(world, omap, n: int, seed: int) -> list[Observer]:
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        p = rng.uniform(world.bounds.min + 0.3, world.bounds.max - 0.3)
        if omap.clearance(p)[0] > 0:
            out.append(Observer(p, name=f"random{len(out)}"))
    return out


def cpu_timed(fn, repeats: int) -> tuple[dict, object]:
    """CPU time of this thread (best, median) and wall time (median), ms, after a warm-up."""
    out = fn()
    cpu, wall = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.thread_time()
        out = fn()
        cpu.append(time.thread_time() - c0)
        wall.append(time.perf_counter() - t0)
    ms = {"best": 1e3 * min(cpu), "median": 1e3 * float(np.median(cpu)),
          "wall_median": 1e3 * float(np.median(wall))}  # fmt: skip
    return ms, out


def measure(omap: ObstacleMap, ob: Observer, repeats: int) -> dict:
    free = ~omap.occupied
    sweep_ms, S = cpu_timed(lambda: raw_field(omap, ob, band=None), repeats)
    field_ms, _ = cpu_timed(lambda: ball_field(omap, ob), repeats)
    V = raw_field(omap, ob)
    t0 = time.perf_counter()
    E = exact_field(omap, ob)
    t_exact = time.perf_counter() - t0
    n = int(np.prod(omap.grid.shape))
    lo, hi = EDGE_BAND
    return {
        "observer": ob.name,
        "position": np.round(ob.position, 3).tolist(),
        "sweep_ms": sweep_ms,
        "field_ms": field_ms,
        "exact_ms": 1e3 * t_exact,
        "voxels_per_ns": n / (sweep_ms["best"] * 1e6),
        "cast": int((free & (S > lo) & (S < hi)).sum()),
        "disagreement": disagreement(V, E, free),
        "sweep_disagreement": disagreement(S, E, free),
        "seen_share_exact": float((E[free] >= SEEN).mean()),
    }


# The old field, run on a checkout of the commit before (its own modules, its own numba cache)
_BEFORE_RUN = """
import json, sys, time
import numpy as np
from common.world import Observer, load_world
from guidance.obstacle_map import ObstacleMap
from guidance.visibility import disagreement, exact_field, raw_field
from guidance.visibility.ball import ball_visibility
job = json.loads(sys.argv[1])
rows = []
for world, positions in job["scenes"]:
    omap = ObstacleMap.from_world(load_world(world), vehicle_radius=job["radius"])
    free = ~omap.occupied
    for p in positions:
        ob = Observer(np.array(p))
        field = lambda: ball_visibility(raw_field(omap, ob), omap.vehicle_radius, omap.resolution)
        field()
        cpu, wall = [], []
        for _ in range(job["repeats"]):
            t0, c0 = time.perf_counter(), time.thread_time()
            field()
            cpu.append(time.thread_time() - c0)
            wall.append(time.perf_counter() - t0)
        d = disagreement(raw_field(omap, ob), exact_field(omap, ob), free)
        rows.append({"best": 1e3 * min(cpu), "median": 1e3 * float(np.median(cpu)),
                     "wall_median": 1e3 * float(np.median(wall)), "disagreement": d})
print(json.dumps(rows))
"""


def before_fields(rev: str, scenes: list, repeats: int) -> list[dict]:
    """The field at commit ``rev``: per (world, [positions]) of ``scenes``, the times and the
    disagreement, from a subprocess on a ``git archive`` of that commit."""
    job = json.dumps({"scenes": scenes, "radius": RADIUS, "repeats": repeats})
    with tempfile.TemporaryDirectory() as tmp:
        tar = Path(tmp) / "tree.tar"
        with tar.open("wb") as f:
            subprocess.run(
                ["git", "-C", str(REPO), "archive", rev, "common", "guidance"], stdout=f, check=True
            )
        with tarfile.open(tar) as t:
            t.extractall(tmp, filter="data")
        out = subprocess.run(
            [sys.executable, "-c", _BEFORE_RUN, job], cwd=tmp, env={"PYTHONPATH": tmp},
            capture_output=True, text=True, timeout=1800, check=True,
        )  # fmt: skip
    return json.loads(out.stdout)


def field_rows(args) -> tuple[list[dict], ObstacleMap, Observer]:
    """measure() on the L-wall cage's observers and every shipped scene's, with the field
    before (``args.before``) beside each."""
    lwall = load_world("lwall_cage")
    omap = ObstacleMap.from_world(lwall, vehicle_radius=RADIUS)
    sentry = load_world("lwall_watched").observers[0]
    jobs = [("lwall_cage", omap, [sentry, *random_observers(lwall, omap, args.random, seed=3)])]
    for name in shipped_worlds():
        world = load_world(name)
        if world.observers and name != "lwall_watched":
            m = ObstacleMap.from_world(world, vehicle_radius=RADIUS)
            jobs.append((name, m, list(world.observers)))
    rows = [{"scene": name, **measure(m, ob, args.repeats)} for name, m, obs in jobs for ob in obs]
    if args.before != "none":
        scenes = [(name, [ob.position.tolist() for ob in obs]) for name, m, obs in jobs]
        for r, b in zip(rows, before_fields(args.before, scenes, args.repeats), strict=True):
            r["before"] = {"rev": args.before, "field_ms": b, "disagreement": b["disagreement"]}
    return rows, omap, sentry


def print_fields(rows: list[dict]) -> None:
    print("CPU ms per observer, best / median (wall median); disagreement with the exact "
          "traversal, % of free voxels")  # fmt: skip
    for r in rows:
        b = r.get("before")
        old = (
            f"old field {b['field_ms']['best']:6.2f} / {b['field_ms']['median']:6.2f} "
            f"({b['field_ms']['wall_median']:6.2f}) {100 * b['disagreement']:.3f} %, "
            if b
            else ""
        )
        print(
            f"{r['scene']:13s} {r['observer']:10s} sweep {r['sweep_ms']['best']:5.2f} / "
            f"{r['sweep_ms']['median']:5.2f} {100 * r['sweep_disagreement']:.2f} %, {old}"
            f"new field {r['field_ms']['best']:5.2f} / {r['field_ms']['median']:5.2f} "
            f"({r['field_ms']['wall_median']:5.2f}) {100 * r['disagreement']:.3f} % "
            f"({r['cast']} cast), exact {r['exact_ms']:4.0f} ms"
        )


def plot_times(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lw = [r for r in rows if r["scene"] == "lwall_cage"]
    names = [r["observer"] for r in lw]
    x = np.arange(len(lw))
    fig, (ax, bx) = plt.subplots(2, 1, figsize=(11, 8), sharex=True)
    bars = [("sweep alone", [r["sweep_ms"]["median"] for r in lw], "tab:gray")]
    if all("before" in r for r in lw):
        bars.append(("field before", [r["before"]["field_ms"]["median"] for r in lw], "tab:red"))
    bars += [("field now", [r["field_ms"]["median"] for r in lw], "tab:green"),
             ("exact traversal (all voxels)", [r["exact_ms"] for r in lw], "tab:blue")]  # fmt: skip
    w = 0.8 / len(bars)
    for n, (label, v, c) in enumerate(bars):
        ax.bar(x + (n - (len(bars) - 1) / 2) * w, v, w, label=label, color=c)
    ax.axhline(5.0, color="k", ls="--", lw=1, label="target 5 ms")
    ax.set_yscale("log")
    ax.set_ylabel("CPU ms per observer (median)")
    ax.legend(loc="upper left", ncol=3, fontsize=8)
    ax.set_title("Visibility field per observer, L-wall cage (122 x 61 x 30 voxels at 0.1 m)")
    dis = [("sweep alone", [r["sweep_disagreement"] for r in lw], "tab:gray")]
    if all("before" in r for r in lw):
        dis.append(("field before", [r["before"]["disagreement"] for r in lw], "tab:red"))
    dis.append(("field now", [r["disagreement"] for r in lw], "tab:green"))
    w = 0.8 / len(dis)
    for n, (label, v, c) in enumerate(dis):
        bx.bar(x + (n - (len(dis) - 1) / 2) * w, 100 * np.array(v), w, label=label, color=c)
    bx.axhline(0.2, color="k", ls="--", lw=1, label="0.2 %")
    bx.set_ylabel("free voxels disagreeing with exact (%)")
    bx.set_xticks(x, names, rotation=30)
    bx.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot(omap: ObstacleMap, ob: Observer, path: Path, z: float = -1.0) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    k = int(np.floor((z - omap.grid.origin[2]) / omap.resolution))
    S, V, E = raw_field(omap, ob, band=None), raw_field(omap, ob), exact_field(omap, ob)
    free = ~omap.occupied
    ext = [omap.bounds_min[1], omap.bounds_max[1], omap.bounds_min[0], omap.bounds_max[0]]
    fig, axes = plt.subplots(1, 3, figsize=(15, 8), sharey=True)
    panels = ((S, "sweep alone (soft)"), (V, "field: exact edges (0 / 1)"), (E, "exact traversal"))
    for ax, (field, title) in zip(axes, panels, strict=True):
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
        if field is not E:
            bad = ((field >= SEEN) != (E >= SEEN)) & free
            yx = np.argwhere(bad[:, :, k])
            c = omap.grid.centres(np.c_[yx, np.full(len(yx), k)])
            ax.plot(c[:, 1], c[:, 0], "rs", ms=2, label=f"disagree ({len(yx)} voxels)")
            ax.legend(loc="upper right")
    axes[0].set_ylabel("north (m)")
    fig.suptitle(
        f"Visibility from {ob.name} at {np.round(ob.position, 2).tolist()} (white: exact edge)"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="bench_visibility", description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--random", type=int, default=8, help="random observers in the L-wall cage")
    ap.add_argument("--quick", action="store_true", help="5 repeats, 2 random observers")
    ap.add_argument("--plan", action="store_true", help="also the planner with exposure")
    ap.add_argument("--plan-only", action="store_true", help="only the planner with exposure")
    ap.add_argument("--before", default=BEFORE, help="the commit to time the old field at "
                    "(git archive, a subprocess), or 'none'")  # fmt: skip
    args = ap.parse_args(argv)
    if args.quick:
        args.repeats, args.random = 5, 2
    planner = plan_exposure(args.repeats) if args.plan or args.plan_only else None
    mpc = mpc_exposure(args.repeats) if args.plan or args.plan_only else None
    if planner is not None:
        print_planner(planner)
        print_mpc(mpc)
    if args.plan_only:
        RESULTS.mkdir(exist_ok=True)
        out = RESULTS / "visibility.json"
        old = json.loads(out.read_text()) if out.exists() else {}
        out.write_text(json.dumps({**old, "planner": planner, "mpc": mpc}, indent=1))
        return 0
    rows, omap, sentry = field_rows(args)
    print_fields(rows)
    lw = [r for r in rows if r["scene"] == "lwall_cage"]
    summary = {
        "grid": list(omap.grid.shape),
        "voxels": int(np.prod(omap.grid.shape)),
        "lwall_sweep_ms_median_of_medians": float(np.median([r["sweep_ms"]["median"] for r in lw])),
        "lwall_field_ms_max_median": float(max(r["field_ms"]["median"] for r in lw)),
        "lwall_field_ms_median_of_medians": float(np.median([r["field_ms"]["median"] for r in lw])),
        "lwall_disagreement_max": float(max(r["disagreement"] for r in lw)),
        "lwall_sweep_disagreement_max": float(max(r["sweep_disagreement"] for r in lw)),
        "all_disagreement_max": float(max(r["disagreement"] for r in rows)),
        "all_disagreement_median": float(np.median([r["disagreement"] for r in rows])),
        "all_field_ms_max_median": float(max(r["field_ms"]["median"] for r in rows)),
    }
    if all("before" in r for r in lw):
        summary["lwall_before_field_ms_median_of_medians"] = float(
            np.median([r["before"]["field_ms"]["median"] for r in lw])
        )
    print(json.dumps(summary, indent=1))
    RESULTS.mkdir(exist_ok=True)
    out = RESULTS / "visibility.json"
    old = json.loads(out.read_text()) if out.exists() else {}
    plans = {"planner": planner, "mpc": mpc} if planner is not None else {}  # else kept
    out.write_text(json.dumps({**old, "summary": summary, "rows": rows, **plans}, indent=1))
    plot(omap, sentry, RESULTS / "visibility.png")
    plot_times(rows, RESULTS / "visibility_times.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
