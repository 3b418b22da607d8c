"""Maps arriving during a flight (issue 11 "Performance"): what they cost the daemon's tick.

    python -m benchmarks.run map_ticks [--phase-s 10] [--quick]

The daemon as ``tacguide run`` runs it, in this process (service/daemon/runner.py's loop, the
DaemonZenoh plugin, its map updater thread, a zenoh client session), flying ``tacguide sitl``
(a process) back and forth between two waypoints of the L-wall cage; ``tacguide zenoh-router``
(a process) on 127.0.0.1; a mapper process (``publish`` below) sends the world's own surfaces,
resampled to 10k or 100k points and jittered by 2 mm per message, as PointCloud2 replacing the
map at 10 Hz: the obstacles do not move, every message still pays decode, compose (points,
KD-tree, voxels, distance field) and the swap. Phases in one run, side by side: no maps | 10k
at 10 Hz | no maps | 100k at 10 Hz | no maps | 100k at 10 Hz with the updater's pacing off
(``[zenoh] map_min_interval_s`` 0) | no maps.

    map -> tick    the mapper's send time (the PointCloud2 header stamp, time.time()) to the end
                   of the first tick flown on the map that includes it (median, p99); a message
                   a newer one superseded while a build ran is counted, not timed
    build          the updater's compose() per map in flight (ComposedMap.build_s; the apply
                   before it, frame and per-voxel dedup, is not in it)
    tick           the DaemonCore tick compute (core.figures["compute"]) per phase, over the
                   ticks flown in state ``flying`` (a stale-pose tick brakes and computes nothing),
                   and every tick's start lateness (core.figures["late"]): a starved loop
    stages         decode and rebuild per 100k points, out of flight (bench_maps.stages)
Writes benchmarks/results/map_ticks.json and map_ticks.png.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from benchmarks.bench_maps import stages
from common.world import load_world
from guidance.obstacle_map import ObstacleMap

RESULTS = Path(__file__).resolve().parent / "results"
REPO = Path(__file__).resolve().parents[1]
SIZES = (10_000, 100_000)
WAYPOINTS = ((1.5, 3.0, -1.0), (5.4, 0.4, -1.0))  # the start and the open goal, in turn


def _port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _spawn(args: list[str]) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "service.cli", *args], cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _wait_line(p: subprocess.Popen, text: str, timeout: float) -> None:
    """Read ``p``'s output until a line contains ``text`` (a reader thread: bounded)."""
    found = threading.Event()

    def read():
        for line in p.stdout:
            if text in line:
                found.set()
    threading.Thread(target=read, daemon=True).start()
    if not found.wait(timeout):
        raise TimeoutError(f"no line with {text!r} in {timeout} s")


def surface_cloud(world, n: int, rng) -> np.ndarray:
    """``n`` points on the world's box surfaces (area-weighted), NED m."""
    from guidance.obstacle_map import sample_box_surface

    dense = np.concatenate([sample_box_surface(b.min, b.max, 0.02) for b in world.obstacles])
    return dense[rng.choice(len(dense), n, replace=len(dense) < n)]


class Recorder:
    """A runner plugin beside DaemonZenoh: each tick's compute with the phase it fell in; each
    map message's stamp and phase; for each map swapped in, the end of the first tick after
    it (wall clock, as the publisher's stamp)."""

    def __init__(self, zen):
        self.zen = zen
        self.phase = "warm-up"
        self.ticks: list[tuple[str, str, float, float]] = []  # phase, state, compute, late
        self.latency: list[tuple[str, float]] = []  # (phase, s from send to the tick's end)
        self.builds: list[tuple[str, float]] = []
        self.received: dict[float, tuple[float, str]] = {}  # received_at -> (stamp, phase)
        self.events: list[dict] = []
        self._pending: tuple[float, str] | None = None
        self._maps = 0

    def on_map(self, msg) -> None:  # wraps the bridge's callback (a zenoh thread)
        if msg.cloud is not None:
            self.received[msg.received_at] = (msg.cloud.stamp, self.phase)

    def messages(self, phase: str) -> int:
        return sum(p == phase for _, p in list(self.received.values()))

    def poll(self, core, now, ticked) -> None:
        if ticked:
            self.ticks.append((self.phase, core.state.value, core.figures["compute"].values[-1],
                               core.figures["late"].values[-1]))
            if self._pending is not None:
                stamp, phase = self._pending
                self.latency.append((phase, time.time() - stamp))
                self._pending = None
        if self.zen.maps_applied != self._maps:  # DaemonZenoh swapped one in (polled first)
            self._maps = self.zen.maps_applied
            cm = self.zen.updater.latest
            self._pending = self.received.get(cm.newest_received_at)
            self.builds.append((self.phase, cm.build_s))


def _fly(cfg, world, controller) -> Recorder:
    """The daemon's loop in this process until ``controller(recorder, stop_fn)`` returns."""
    from service.commands.run import build_core
    from service.daemon.runner import run_daemon
    from service.daemon.warmup import warm_up
    from service.daemon.zenoh_link import DaemonZenoh
    from service.sitl_runner import parse_udp_url

    events: list[dict] = []

    async def serve() -> Recorder:
        loop = asyncio.get_running_loop()
        core = build_core(cfg, world, None, loop.time())
        warm = threading.Event()
        core.warm = warm
        threading.Thread(target=warm_up, args=(core, warm, events.append), daemon=True).start()
        zen = DaemonZenoh(cfg, core.stack.omap, (world.bounds.min, world.bounds.max))
        rec = Recorder(zen)
        forward = zen.bridge._on_map  # the updater's submit: record the stamp, then hand over
        zen.bridge._on_map = lambda m: (rec.on_map(m), forward(m))
        zen.start()
        stop = asyncio.Event()
        ctl = threading.Thread(target=controller, args=(
            rec, events, lambda: loop.call_soon_threadsafe(stop.set)), daemon=True)
        ctl.start()
        try:
            await run_daemon(core, parse_udp_url(cfg.mavlink.url, "mavlink.url"), stop=stop,
                             log=events.append, plugins=(zen, rec))
        finally:
            await asyncio.to_thread(zen.close)
        rec.events = events
        return rec

    return asyncio.run(serve())


def run(phase_s: float, quick: bool, progress=print) -> dict:
    from service.daemon.config import DaemonConfig, Waypoint

    world = load_world("lwall_cage")
    rng = np.random.default_rng(2026)
    tmp = Path(tempfile.mkdtemp(prefix="bench_map_ticks_"))
    clouds = {}
    for n in SIZES:
        clouds[n] = tmp / f"cloud_{n}.npy"
        np.save(clouds[n], surface_cloud(world, n, rng))
    port, zport = _port(), _port()
    endpoint = f"tcp/127.0.0.1:{zport}"
    # "-unpaced": the same maps with the updater's pacing off (min_interval 0), side by side
    phases = ["none", "10k", "none", "100k", "none", "100k-unpaced", "none"]
    legs = int(len(phases) * phase_s / 4.0) + 6  # a leg is ~4 s: flying all the way through
    cfg = DaemonConfig()
    wps = tuple(Waypoint(goal=WAYPOINTS[k % 2], hold_s=0.3) for k in range(1, legs + 1))
    cfg = replace(cfg, mavlink=replace(cfg.mavlink, url=f"udpout:127.0.0.1:{port}"),
                  mission=replace(cfg.mission, waypoints=wps),
                  zenoh=replace(cfg.zenoh, enabled=True, mode="client", vehicle="bench",
                                connect=(endpoint,), listen=()))
    load_start = os.getloadavg()[0]
    router = _spawn(["zenoh-router", "--listen", endpoint])
    sitl = _spawn(["sitl", "--world", "lwall_cage", "--mavlink", f"udpin:127.0.0.1:{port}"])
    publishers: list[subprocess.Popen] = []

    def controller(rec: Recorder, events: list, stop) -> None:
        try:
            end = time.monotonic() + 240
            while not any(e.get("event") == "state" and e.get("to") == "flying"
                          for e in list(events)):
                if time.monotonic() > end:
                    raise TimeoutError("the daemon is not flying after 240 s")
                time.sleep(0.1)
            for name in phases:
                pub = None
                rec.zen.updater.min_interval = 0.0 if name.endswith("-unpaced") else \
                    cfg.zenoh.map_min_interval_s
                if name != "none":
                    size = int(name.split("-")[0][:-1]) * 1000
                    pub = subprocess.Popen(
                        [sys.executable, "-m", "benchmarks.bench_map_ticks", "--publish",
                         str(clouds[size]), endpoint, "bench", "10"], cwd=REPO,
                        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
                    publishers.append(pub)
                    _wait_line(pub, "cloud 1:", 60)
                rec.phase = name
                progress(f"  map_ticks: phase {name} ({phase_s:g} s)")
                time.sleep(phase_s)
                rec.phase = "between"
                if pub is not None:
                    pub.kill()
                    pub.wait(timeout=5)
                    time.sleep(1.0)  # the last builds land outside the next phase
        finally:
            stop()

    try:
        _wait_line(router, "ready", 60)
        _wait_line(sitl, "ready", 240)
        rec = _fly(cfg, world, controller)
    finally:
        for p in (*publishers, sitl, router):
            if p.poll() is None:
                p.kill()
                p.wait(timeout=5)
    out = summarise(rec, phases, world, rng, 3 if quick else 9)
    out["load_average_1min"] = [round(load_start, 2), round(os.getloadavg()[0], 2)]
    out["phase_s"] = phase_s
    return out


def _stats(xs_s) -> dict:
    xs = np.asarray(xs_s, float) * 1e3
    if not len(xs):
        return {"n": 0}
    return {"n": int(len(xs)), "median_ms": round(float(np.median(xs)), 2),
            "p99_ms": round(float(np.percentile(xs, 99)), 2),
            "max_ms": round(float(xs.max()), 2)}


def summarise(rec: Recorder, phases, world, rng, repeats: int) -> dict:
    names = list(dict.fromkeys(phases))
    ticks = {p: [c for ph, st, c, _ in rec.ticks if ph == p and st == "flying"] for p in names}
    late = {p: [x for ph, _, _, x in rec.ticks if ph == p] for p in names}
    by_size = {}
    for name in ("10k", "100k", "100k-unpaced"):
        lat = [x for ph, x in rec.latency if ph == name]
        sent = rec.messages(name)
        by_size[name] = {"map_to_tick": _stats(lat), "messages": sent, "timed": len(lat),
                         "superseded": sent - len(lat),
                         "build": _stats([b for ph, b in rec.builds if ph == name]),
                         "raw_map_to_tick_s": [round(x, 4) for x in lat]}
    base = ObstacleMap.from_world(world, resolution=0.1)
    out_of_flight = stages(base, 100_000, rng, repeats)
    state = [e for e in rec.events if e.get("event") == "state"]
    return {"phases": phases, "tick": {p: _stats(v) for p, v in ticks.items()},
            "tick_late": {p: _stats(v) for p, v in late.items()},
            "ticks_in_phase": {p: len(v) for p, v in late.items()},
            "raw_tick_ms": {p: [round(v * 1e3, 3) for v in vs] for p, vs in ticks.items()},
            "maps": by_size, "stages_100k": out_of_flight,
            "states": [(e.get("to"), e.get("reason")) for e in state][-6:],
            "misses": next((e.get("misses") for e in rec.events
                            if e.get("event") == "summary"), None)}


def plot(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b, c) = plt.subplots(1, 3, figsize=(16, 4.8),
                                  gridspec_kw={"width_ratios": [1.2, 1.2, 0.8]})
    names = [p for p in dict.fromkeys(result["phases"])]
    data = [result["raw_tick_ms"][p] for p in names]
    a.boxplot(data, whis=(1, 99), showfliers=False)
    labels = []
    for p in names:
        t = result["tick"][p]
        head = "no maps" if p == "none" else f"{p.replace('-', ' points, 10 Hz, ')}" \
            if p.endswith("-unpaced") else f"{p} points, 10 Hz"
        labels.append(f"{head}\nmedian {t.get('median_ms', 0):.0f}, p99 "
                      f"{t.get('p99_ms', 0):.0f} ms\n({t['n']} ticks)")
    a.set_xticks(range(1, len(names) + 1), labels, fontsize=8)
    a.set_ylabel("tick compute while flying, ms")
    a.set_title("DaemonCore tick (whiskers 1-99 %)")
    for name, colour in (("10k", "tab:blue"), ("100k", "tab:red"), ("100k-unpaced", "0.4")):
        xs = np.sort(np.asarray(result["maps"][name]["raw_map_to_tick_s"]) * 1e3)
        if len(xs):
            m = result["maps"][name]["map_to_tick"]
            b.plot(xs, np.arange(1, len(xs) + 1) / len(xs), color=colour,
                   label=f"{name} points: median {m['median_ms']:.0f}, p99 {m['p99_ms']:.0f} ms")
    b.set_xlabel("map message sent -> first tick flown on it, ms")
    b.set_ylabel("fraction of messages")
    b.set_title("Map latency into the daemon (through a router)")
    b.legend(loc="lower right")
    b.grid(alpha=0.3)
    st = result["stages_100k"]
    parts = [("decode", st["decode_pointcloud2"]["median_ms"]),
             ("apply", st["apply"]["median_ms"]), ("compose", st["compose"]["median_ms"])]
    parts += [(f"compose\n{n}, flying", result["maps"][n]["build"].get("median_ms", 0))
              for n in ("10k", "100k")]
    c.bar(range(len(parts)), [v for _, v in parts],
          color=["0.6", "0.6", "0.6", "tab:blue", "tab:red"])
    c.set_xticks(range(len(parts)), [k for k, _ in parts], fontsize=8)
    for i, (_, v) in enumerate(parts):
        c.annotate(f"{v:.0f}", (i, v), ha="center", va="bottom", fontsize=8)
    c.set_ylabel("ms (median)")
    c.set_title("Per map: 100k out of flight (grey), in flight", fontsize=10)
    load = result.get("load_average_1min")
    if load:
        fig.suptitle(f"Maps at 10 Hz into the flying daemon; machine load {load[0]:.0f}-"
                     f"{load[1]:.0f} on 2 cores", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def publish(path: str, endpoint: str, vehicle: str, rate: float) -> int:
    """The mapper of the benchmark (its own process): the cloud in ``path`` at ``rate`` Hz on
    the daemon's replace key, each message jittered by a fresh 2 mm (seeded), as a real mapper's
    scans differ, so that no message is the unchanged cloud the updater skips."""
    import zenoh

    from protocol.pointcloud import encode_pointcloud2
    from service.zenoh_session import session_config

    points, rng = np.load(path), np.random.default_rng(7)
    encoding = zenoh.Encoding.APPLICATION_CDR.with_schema("sensor_msgs/msg/PointCloud2")
    with zenoh.open(session_config([endpoint], [])) as session:
        pub = session.declare_publisher(f"tacguide/{vehicle}/map/replace")
        t0, k = time.monotonic(), 0
        while True:
            cloud = points + rng.normal(0.0, 0.002, points.shape)
            pub.put(encode_pointcloud2(cloud, frame_id="tacguide_ned", stamp=time.time()),
                    encoding=encoding)
            k += 1
            print(f"cloud {k}: {len(cloud)} points", flush=True)
            time.sleep(max(0.0, t0 + k / rate - time.monotonic()))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="bench_map_ticks", description=__doc__.splitlines()[0])
    ap.add_argument("--phase-s", type=float, default=10.0, help="s per phase")
    ap.add_argument("--quick", action="store_true", help="5 s phases, fewer repeats")
    ap.add_argument("--publish", nargs=4, metavar=("FILE", "ENDPOINT", "VEHICLE", "HZ"),
                    help=argparse.SUPPRESS)  # the benchmark's own mapper process
    args = ap.parse_args(argv or [])
    if args.publish:
        return publish(*args.publish[:3], float(args.publish[3]))
    phase_s = 5.0 if args.quick else args.phase_s
    result = run(phase_s, args.quick)
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "map_ticks.json").write_text(json.dumps(result, indent=1))
    plot(result, RESULTS / "map_ticks.png")
    for p, t in result["tick"].items():
        print(f"map_ticks: tick [{p}] compute {t}, late {result['tick_late'][p]}")
    for n, m in result["maps"].items():
        print(f"map_ticks: {n}: map->tick {m['map_to_tick']}, build {m['build']}, "
              f"{m['timed']}/{m['messages']} timed ({m['superseded']} superseded)")
    s = result["stages_100k"]
    print(f"map_ticks: per 100k points out of flight: decode {s['decode_pointcloud2']}, "
          f"apply {s['apply']}, compose {s['compose']}")
    print(f"map_ticks: wrote {RESULTS / 'map_ticks.json'} and .png")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
