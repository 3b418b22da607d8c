"""Map messages: decode and rebuild time per cloud size, and message -> composed map latency.

    python -m benchmarks.run maps        (or: python -m benchmarks.bench_maps [--quick])

The L-wall world (0.1 m voxels) is the base; clouds of 10k and 100k points uniform in its
volume, seeded, sent in ENU (frame ``map``, a configured transform) so every stage is paid:
  decode_pointcloud2 / decode_xyz_f32   protocol/pointcloud.py through map_payload's checks
  apply                                 MapLayers.apply: ENU -> NED, crop, per-voxel dedup, budget
  compose                               a new ObstacleMap: points, KD-tree, voxels, distance field
  zenoh                                 publish (a client session) -> ZenohBridge (peer) ->
                                        MapUpdater -> ComposedMap ready; spaced so that no
                                        message waits for another's build
Median and p90 (p99 for the latency) over the repeats. Writes benchmarks/results/maps.json.
"""

from __future__ import annotations

import argparse
import json
import socket
import sys
import time
from pathlib import Path

import numpy as np

from common.world import load_world
from guidance.map_frames import Frames, FrameTransform
from guidance.map_layers import LayerConfig, MapLayers
from guidance.obstacle_map import ObstacleMap
from protocol.map_payload import PayloadKind, decode_map_payload
from protocol.pointcloud import encode_pointcloud2, encode_xyz_f32

RESULTS = Path(__file__).resolve().parent / "results"
SIZES = (10_000, 100_000)
ENU = {"rotation": "enu", "translation": [0.0, 0.0, 0.0]}


def _summary(xs, q=90) -> dict:
    xs = np.asarray(xs) * 1e3
    return {"median_ms": float(np.median(xs)), f"p{q}_ms": float(np.percentile(xs, q)),
            "n": len(xs)}


def _timed(f, repeats):
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        f()
        out.append(time.perf_counter() - t0)
    return out


def stages(base: ObstacleMap, n: int, rng, repeats: int) -> dict:
    tf = FrameTransform.parse(ENU)
    ned = rng.uniform(base.bounds_min, base.bounds_max, (n, 3))
    enu = (ned - tf.translation) @ tf.rotation
    p2, raw = encode_pointcloud2(enu, frame_id="map"), encode_xyz_f32(enu)
    layers = MapLayers(base, [LayerConfig("m", budget=10**6)], Frames.parse({"map": ENU}))
    cloud = decode_map_payload(p2, PayloadKind.POINTCLOUD2, n)
    layers.apply("m", cloud.points, "map", 0.0)
    return {
        "points": n,
        "decode_pointcloud2": _summary(_timed(
            lambda: decode_map_payload(p2, PayloadKind.POINTCLOUD2, n), repeats)),
        "decode_xyz_f32": _summary(_timed(
            lambda: decode_map_payload(raw, PayloadKind.XYZ_F32, n, "map"), repeats)),
        "apply": _summary(_timed(lambda: layers.apply("m", cloud.points, "map", 0.0), repeats)),
        "compose": _summary(_timed(layers.compose, repeats)),
        "layer_points": int(layers.stats()["m"].points),
    }  # fmt: skip


def latency(base: ObstacleMap, n: int, rng, messages: int, period: float) -> dict:
    import zenoh

    from service.map_updater import MapUpdater
    from service.zenoh_bridge import MapSubscription, ZenohBridge
    from service.zenoh_session import ZenohSettings, session_config

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    sub = MapSubscription("bench/map", LayerConfig("m", budget=10**6))
    layers = MapLayers(base, [sub.layer], Frames.parse({"map": ENU}))
    ready = {}
    updater = MapUpdater(layers, on_ready=lambda c: ready.setdefault(c.version, c.built_at))
    updater.start()
    bridge = ZenohBridge(ZenohSettings(mode="peer", connect=(), listen=(f"tcp/127.0.0.1:{port}",)),
                         "bench", [sub], on_map=updater.submit)
    bridge.start()
    sent = []
    try:
        bridge.ready.wait(10)
        with zenoh.open(session_config(connect=[f"tcp/127.0.0.1:{port}"])) as client:
            pub = client.declare_publisher("bench/map")
            deadline = time.monotonic() + 10
            while not pub.matching_status.matching and time.monotonic() < deadline:
                time.sleep(0.01)
            for _ in range(messages):
                payload = encode_pointcloud2(rng.uniform(base.bounds_min, base.bounds_max,
                                                         (n, 3)), frame_id="map")  # fmt: skip
                sent.append(time.monotonic())
                pub.put(payload)
                time.sleep(period)
            deadline = time.monotonic() + 10
            while len(ready) < messages and time.monotonic() < deadline:
                time.sleep(0.01)
    finally:
        bridge.close()
        updater.close()
    lat = [ready[k + 1] - t for k, t in enumerate(sent) if k + 1 in ready]
    return {"points": n, "received": len(lat), "sent": messages, **_summary(lat, 99)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bench_maps", description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats and messages")
    args = parser.parse_args(argv if argv is not None else [])
    rng = np.random.default_rng(2026)
    base = ObstacleMap.from_world(load_world("lwall_cage"), resolution=0.1)
    repeats = 3 if args.quick else 9
    rows = []
    for n in SIZES:
        row = stages(base, n, rng, repeats)
        row["zenoh_to_composed"] = latency(base, n, rng, 5 if args.quick else 20,
                                           0.25 if n < 50_000 else 0.6)  # fmt: skip
        rows.append(row)
        print(f"maps: {n} points: " + ", ".join(
            f"{k} {v['median_ms']:.1f} ms" for k, v in row.items() if isinstance(v, dict)),
            flush=True)  # fmt: skip
    RESULTS.mkdir(exist_ok=True)
    out = RESULTS / "maps.json"
    out.write_text(json.dumps({"world": "lwall_cage", "resolution_m": 0.1, "sizes": rows},
                              indent=2))
    print(f"maps: wrote {out}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
