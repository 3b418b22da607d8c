"""Site windows built beside the tick: what a build costs the thread that ticks.

    python -m benchmarks.bench_site_window [--phase-s 10] [--rounds 3]

The process test's site (tests/service/test_site_flight_process.py: seed 4, 30 m) in a
``site_core`` (the daemon's stack on a SitePilot). On this thread: ``GuidanceStack.tick``
every 20 ms (holding: MPC and corridor) and a 1 ms sleep loop on a second thread; on a third,
``SitePilot.build`` back to back (window, KD-tree, side distance, route) at five places along
the diagonal. Phases in one run, side by side, repeated ``--rounds`` times:

    scipy        the distance transforms as main had them (scipy.ndimage, per slice for the side
                 distance), the builder at the process's priority
    numba        guidance/edt.py's nogil kernels (what the daemon runs)
    numba+nice   and the builder at nice +5 (service/daemon/site_source.py ``lower_priority``)
    no builds    the reference

Printed per phase: tick median / p99 / max ms, the sleep loop's wake-up gap p99 / max ms (a
thread that holds the interpreter lock shows as a gap), builds done and their median ms.

    python -m benchmarks.bench_site_window --stages

Each part of a build alone on this thread (four windows), with the sleep loop's longest gap
during it: store.in_box, newest_per_voxel, the ObstacleMap (raster and 3D EDT), the KD-tree,
the side distance, the planner's connectivity labels; the EDTs as scipy and as the kernels.
"""

from __future__ import annotations

import argparse
import threading
import time

import numpy as np
from scipy import ndimage

from common.world import parse_world
from guidance.model import N_STATE, POS
from guidance.obstacle_map import ObstacleMap
from guidance.planner import cover_field
from guidance.planner.heuristic import _labels, traversable
from guidance.scale.window import newest_per_voxel
from guidance.scenarios.site import generate_site, site_world
from service.daemon.config import DaemonConfig, SiteSection
from service.daemon.site_source import BUILD_NICE, lower_priority, site_core

START, GOAL = (2.5, 2.5, -2.5), (27.5, 27.5, -3.0)
PLACES = [(8, 6, -2.5), (12, 10, -3), (16, 16, -2.5), (20, 22, -3), (24, 25, -2.5)]
NUMBA_FIELD, NUMBA_SIDE = ObstacleMap._distance_field, cover_field._side_distance


def scipy_field(self, occupied):  # main's ObstacleMap._distance_field (1a8a41b)
    if not occupied.any():
        return NUMBA_FIELD(self, occupied)
    d, idx = ndimage.distance_transform_edt(~occupied, sampling=self.resolution,
                                            return_indices=True)
    return d.astype(np.float32), idx.astype(np.int32, copy=False)


def scipy_side(omap):  # main's cover_field._side_distance
    occ = omap.occupied
    out = np.full(occ.shape, cover_field.side_cap(omap))
    for k in np.flatnonzero(occ.any(axis=(0, 1))):
        out[:, :, k] = ndimage.distance_transform_edt(~occ[:, :, k], sampling=omap.resolution)
    return out


class Bench:
    def __init__(self):
        site = generate_site(4, 30.0, block=14.0, street=6.0, border=4.0)
        world = parse_world(site_world(site, "site4", START, {"far": GOAL}))
        core = site_core(DaemonConfig(site=SiteSection(enabled=True)), world, inline=False,
                         plan_inline=False)
        self.pilot, self.stack = core.stack, core.stack.stack
        self.x = np.zeros(N_STATE)
        self.x[POS] = START
        self.stack.hold(np.array(START), 0.0)
        self.now = 0.0
        for p in PLACES[:2]:  # compiled, cached
            self.build(p)
        self.ticks(2.0)

    def build(self, p):
        return self.pilot.build(np.array(p, float), np.array(GOAL), np.array([0.7, 0.7]))

    def ticks(self, seconds: float) -> np.ndarray:
        out, end = [], time.perf_counter() + seconds
        while time.perf_counter() < end:
            self.now += 0.05
            t0 = time.perf_counter()
            self.stack.tick(self.x, self.now)
            out.append(time.perf_counter() - t0)
            time.sleep(0.02)
        return np.array(out) * 1e3

    def phase(self, name: str, seconds: float) -> None:
        scipy = name == "scipy"
        ObstacleMap._distance_field = scipy_field if scipy else NUMBA_FIELD
        cover_field._side_distance = scipy_side if scipy else NUMBA_SIDE
        stop, gaps, builds = threading.Event(), [], []

        def builder():
            if name.endswith("nice"):
                lower_priority(BUILD_NICE)
            i = 0
            while not stop.is_set():
                t0 = time.perf_counter()
                self.build(PLACES[i % len(PLACES)])
                builds.append(time.perf_counter() - t0)
                i += 1

        def prober():
            last = time.perf_counter()
            while not stop.is_set():
                time.sleep(0.001)
                now = time.perf_counter()
                gaps.append(now - last)
                last = now

        threads = [threading.Thread(target=prober)]
        if name != "no builds":
            threads.append(threading.Thread(target=builder))
        for t in threads:
            t.start()
        t = self.ticks(seconds)
        stop.set()
        for th in threads:
            th.join()
        g, b = np.array(gaps) * 1e3, np.array(builds) * 1e3
        print(f"{name:11s} tick {np.median(t):5.1f} / {np.percentile(t, 99):5.1f} / "
              f"{t.max():5.1f} ms | gap {np.percentile(g, 99):5.1f} / {g.max():5.1f} ms | "
              f"{len(b):3d} builds, median {np.median(b) if len(b) else 0.0:4.0f} ms", flush=True)


def stages(bench: Bench) -> None:
    win, store = bench.pilot.window, bench.pilot.smap.store
    rows: dict[str, list] = {}
    gaps, stop = [], threading.Event()

    def prober():
        last = time.perf_counter()
        while not stop.is_set():
            time.sleep(0.001)
            now = time.perf_counter()
            gaps.append((now, now - last))
            last = now

    def stage(name, f, *args):
        t0 = time.perf_counter()
        out = f(*args)
        t1 = time.perf_counter()
        g = [d for t, d in gaps if t0 <= t <= t1 + 0.05 and t - d <= t1]
        rows.setdefault(name, []).append(((t1 - t0) * 1e3, max(g, default=0.0) * 1e3))
        return out

    th = threading.Thread(target=prober)
    th.start()
    for p in PLACES[1:]:
        lo, hi = win.box(win.snapped(np.array(p, float)))
        pts = stage("store.in_box", store.in_box, lo, hi)
        pts = stage("newest_per_voxel", newest_per_voxel, pts, lo, hi, 0.1)
        om = stage("ObstacleMap", ObstacleMap, pts, lo, hi)
        stage("3D EDT, kernels", NUMBA_FIELD, om, om.occupied)
        stage("3D EDT, scipy", scipy_field, om, om.occupied)
        stage("KD-tree", getattr, om, "tree")
        stage("side distance, kernels", NUMBA_SIDE, om)
        stage("side distance, scipy", scipy_side, om)
        stage("planner labels", lambda m: _labels(traversable(m)), om)
        time.sleep(0.05)
    stop.set()
    th.join()
    for name, v in rows.items():
        v = np.array(v)
        print(f"{name:24s} median {np.median(v[:, 0]):6.1f} ms, max {v[:, 0].max():6.1f} | "
              f"longest gap {v[:, 1].max():5.1f} ms", flush=True)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(prog="bench_site_window", description=__doc__.splitlines()[0])
    ap.add_argument("--phase-s", type=float, default=10.0)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--stages", action="store_true", help="time each part of a build instead")
    args = ap.parse_args(argv)
    bench = Bench()
    if args.stages:
        stages(bench)
        return
    for _ in range(args.rounds):
        for name in ("scipy", "numba", "numba+nice"):
            bench.phase(name, args.phase_s)
    bench.phase("no builds", args.phase_s)


if __name__ == "__main__":
    main()
