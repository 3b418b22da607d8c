"""``tacguide demo``'s work: fly the scenes, write each out/<scene>/, print the table.

    run_demo(scenes, out, baseline=True, jobs=2, say=print) -> [(meta, scene_dir)]
    summary_table(results) -> str

Flights are independent (own ports, own processes), so ``jobs`` of them fly side by side;
two on this 2-core machine (docs/decisions.md has the measurement). ``tacguide warm`` runs
first: on a fresh numba cache every daemon and SITL would otherwise compile the same kernels at
once (over 2 min, past the setup bound here) and a kernel met first mid-flight stalls its ticks.
"""

from __future__ import annotations

import concurrent.futures
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

from common.world import load_world
from service.demo.flights import REPO, fly
from service.demo.metrics import MetricsError
from service.demo.picture import overview, scene_picture
from service.demo.record import describe, merge, recompute
from service.demo.scenes import KINDS, REPO_WORLDS, flights

SETUP_TIMEOUT_S = 90.0  # link, warm-up (from the cache `tacguide warm` filled), takeoff, plan
WARM_TIMEOUT_S = 900.0  # a cold cache: ~105 s here alone, ~3 min beside another job


def run_demo(scenes, out: Path, *, baseline: bool = True, jobs: int = 2, say=print):
    todo = [(s, k, c) for s in scenes for k, c in flights(s) if baseline or k == "tactical"]
    dirs = {}
    for s in scenes:
        d = out / s.name
        d.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(REPO / REPO_WORLDS / f"{s.world}.json", d / "world.json")
        dirs[s.name] = d
    flown: dict[str, dict] = {s.name: {} for s in scenes}
    t0 = time.monotonic()
    _warm(say)
    with concurrent.futures.ThreadPoolExecutor(max_workers=jobs) as pool:
        futs = {pool.submit(fly, s, k, c, dirs[s.name], dirs[s.name] / "world.json",
                            SETUP_TIMEOUT_S + s.time_limit_s): (s, k) for s, k, c in todo}
        for n, fut in enumerate(concurrent.futures.as_completed(futs), 1):
            s, k = futs[fut]
            f = fut.result()
            flown[s.name][k] = f
            say(f"[{n}/{len(todo)}] {s.name} {k}: {_progress(s, f)} "
                f"(wall {f.wall_s:.0f} s, {time.monotonic() - t0:.0f} s in)", flush=True)
    results = []
    for s in scenes:
        d = dirs[s.name]
        order = {k: flown[s.name][k] for k in KINDS if k in flown[s.name]}
        meta = describe(s, f"{REPO_WORLDS}/{s.world}.json", order)
        try:
            meta = merge(meta, recompute(meta, d))
        except MetricsError as exc:
            say(f"{s.name}: no figures: {exc}", flush=True)
            meta["error"] = str(exc)
        (d / "metrics.json").write_text(json.dumps(meta, indent=1) + "\n")
        if "error" not in meta:
            scene_picture(meta, d)
        results.append((meta, d))
    good = [(m, d) for m, d in results if "error" not in m]
    if good:
        overview(good, out / "demo_overview.png")
    return results


def _warm(say) -> None:
    """``tacguide warm`` in a child process, its progress lines (its first at once) passed
    through."""
    try:
        run = subprocess.run([sys.executable, "-m", "service.cli", "warm"], cwd=REPO,
                             timeout=WARM_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        say(f"tacguide warm: not done in {WARM_TIMEOUT_S:.0f} s; the flights compile what is "
            "left", flush=True)
        return
    if run.returncode != 0:
        say(f"tacguide warm: exit status {run.returncode}; the flights compile what is left",
            flush=True)


def _progress(scene, f) -> str:
    from service.demo.metrics import flight_metrics

    if f.outcome != "done":
        return f"NOT done ({f.outcome}); see {f.daemon_log}"
    try:
        world = load_world(f.tlog.parent / "world.json")
        m = flight_metrics(world, world.goal(scene.goal_name), f.tlog, f.sitl_log,
                           f.daemon_log, scene.time_limit_s)
    except MetricsError as exc:
        return f"done, but {exc}"
    got = f"reached in {m['time_to_goal_s']:.1f} s" if m["reached"] else "NOT reached"
    seen = "" if "exposure" not in m else f", seen {m['exposure']['time_visible']:.1f} s"
    return (f"{got}, path {m['path_m']:.1f} m, cover {100 * m['cover_fraction']:.0f} %{seen}, "
            f"collisions {m['collisions']}")


COLUMNS = (("scene", 13), ("flight", 9), ("reached", 7), ("time s", 6), ("path m", 6),
           ("clear m", 7), ("cover %", 7), ("cover s", 7), ("mean d m", 8), ("coll", 4),
           ("tick med/p99/max ms", 19), ("miss", 4), ("plan ms", 7), ("corr p99 ms", 11))


def summary_table(results) -> str:
    head = " | ".join(name.ljust(w) for name, w in COLUMNS)
    lines = [head, "-" * len(head)]
    for meta, _ in results:
        for kind, f in meta["flights"].items():
            m = f.get("metrics")
            if m is None:
                lines.append(f"{meta['scene']:13} | {kind:9} | no figures: {meta.get('error')}")
                continue
            tk = m["ticks"]
            cells = (meta["scene"], kind, "yes" if m["reached"] else "NO",
                     "-" if m["time_to_goal_s"] is None else f"{m['time_to_goal_s']:.2f}",
                     f"{m['path_m']:.2f}", f"{m['min_clearance_m']:.2f}",
                     f"{100 * m['cover_fraction']:.0f}", f"{m['cover_s']:.2f}",
                     f"{m['mean_obstacle_distance_m']:.2f}", str(m["collisions"]),
                     f"{tk['compute_median_ms']:.0f}/{tk['compute_p99_ms']:.0f}/"
                     f"{tk['compute_max_ms']:.0f}", str(tk["misses"]), _plan_ms(m["planner"]),
                     "-" if m["corridor"] is None else f"{m['corridor']['p99_ms']:.1f}")
            lines.append(" | ".join(c.ljust(w) for c, (_, w) in zip(cells, COLUMNS, strict=True)))
    return "\n".join(lines)


def _plan_ms(planner: dict) -> str:
    """The plans' ms, first to last ("-": none logged, or an old log without them)."""
    ms = [f"{v:.0f}" for v in planner["ms"] if v is not None]
    return "+".join(ms) if ms else "-"
