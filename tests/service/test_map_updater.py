"""MapUpdater's pacing: with ``min_interval`` the builds start at least that far apart while
messages arrive faster, every build holds the newest cloud received before it began, and the
last map is the last message's (nothing applied is lost, only superseded). Real threads, every
wait bounded."""

from __future__ import annotations

import time

import numpy as np
import pytest

from common.world import load_world
from guidance.map_layers import LayerConfig, MapLayers
from guidance.obstacle_map import ObstacleMap
from protocol.pointcloud import PointCloud
from service.map_updater import MapUpdater
from service.zenoh_bridge import MapMessage

WORLD = load_world("lwall_cage")


def cloud(k: int) -> PointCloud:
    """k + 1 points on a line in free space: each message's map has its own point count."""
    pts = np.column_stack([np.linspace(1.0, 2.0, k + 1), np.full(k + 1, 1.0),
                           np.full(k + 1, -1.0)])
    return PointCloud(points=pts, frame_id="tacguide_ned")


def test_builds_are_paced_and_the_newest_cloud_wins():
    base = ObstacleMap.from_world(WORLD, resolution=0.2)
    layers = MapLayers(base, [LayerConfig("replace", voxel=0.01)])
    built = []
    updater = MapUpdater(layers, min_interval=0.4, on_ready=lambda c: built.append(
        (c.built_at - c.build_s, c.layers["replace"].points, c.newest_received_at)))
    updater.start()
    sent = []
    try:
        t_end = time.monotonic() + 2.0
        k = 0
        while time.monotonic() < t_end:  # 20 Hz for 2 s
            now = time.monotonic()
            updater.submit(MapMessage("replace", "k", now, cloud(k)))
            sent.append((now, k + 1))
            k += 1
            time.sleep(0.05)
        deadline = time.monotonic() + 10.0
        while (not built or built[-1][1] != sent[-1][1]) and time.monotonic() < deadline:
            time.sleep(0.02)
    finally:
        assert updater.close()
    assert built and built[-1][1] == sent[-1][1]  # the last message's map is the last map
    starts = [b[0] for b in built]
    assert np.all(np.diff(starts) >= 0.4 - 0.02), np.diff(starts)
    assert len(built) <= 2.0 / 0.4 + 2 < len(sent)  # paced, far fewer builds than messages
    for _, points, newest in built:  # each holds the newest message sent before it began
        before = [n for t, n in sent if t <= newest]
        assert points == before[-1]


def test_a_negative_interval_is_refused():
    base = ObstacleMap.from_world(WORLD, resolution=0.2)
    with pytest.raises(ValueError, match="min_interval"):
        MapUpdater(MapLayers(base, [LayerConfig("replace")]), min_interval=-1.0)
