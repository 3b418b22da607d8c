"""MapUpdater and a mapper that republishes the same map: an unchanged REPLACE cloud is not
built again (the demo's publisher sends its map once a second; each build cost a distance
transform that held the GIL against the tick), while any change, an ADD layer's clouds and a
refused cloud are handled as before. The reference for "built" is the updater's own hand-over:
``take`` returns a new ComposedMap exactly when a build happened."""

import time

import numpy as np
import pytest

from common.world import load_world
from guidance.map_frames import NED_FRAME, Frames
from guidance.map_layers import LayerConfig, LayerMode, MapLayers
from guidance.obstacle_map import ObstacleMap, sample_box_surface
from protocol.pointcloud import PointCloud
from service.map_updater import MapUpdater
from service.zenoh_bridge import MapMessage

WORLD = load_world("lwall_cage")


def wait_handled(updater: MapUpdater, n: int, timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while updater.handled < n:
        if time.monotonic() > deadline:
            pytest.fail(f"{n} messages not handled within {timeout} s ({updater.handled})")
        time.sleep(0.01)


def message(layer: str, points, frame=NED_FRAME) -> MapMessage:
    return MapMessage(layer, f"t/map/{layer}", time.monotonic(),
                      cloud=PointCloud(np.asarray(points, float), frame_id=frame))


@pytest.fixture
def updater():
    base = ObstacleMap.from_world(WORLD, resolution=0.1)
    frames = Frames.parse({"other": {"rotation": "ned", "translation": [0.0, 0.0, 0.0]}})
    u = MapUpdater(MapLayers(base, [LayerConfig("replace", LayerMode.REPLACE),
                                    LayerConfig("add", LayerMode.ADD)], frames))
    u.start()
    yield u
    assert u.close()


def test_the_same_replace_cloud_is_built_once_and_a_change_is_built(updater):
    post = sample_box_surface([2.0, 1.0, -1.5], [2.3, 1.3, 0.0], 0.05)
    sent = 0
    for _ in range(3):  # one at a time: each is its own pass of the worker
        updater.submit(message("replace", post))
        sent += 1
        wait_handled(updater, sent)
        if sent == 1:
            first = updater.take()
            assert first is not None and first.map.tree is not None  # the tree built off tick
    assert updater.take() is None and updater.unchanged == 2  # no build for the repeats
    moved = post + [0.5, 0.0, 0.0]
    updater.submit(message("replace", moved))
    wait_handled(updater, sent + 1)
    second = updater.take()
    assert second is not None and second.version > first.version
    assert len(second.map.points) == len(first.map.points)  # replaced, not added
    pts = updater.layers.points("replace")  # the moved post's (its x is 2.5..2.8 m), only
    assert len(pts) and pts[:, 0].min() >= 2.5 - 1e-9 and pts[:, 0].max() <= 2.8 + 1e-9


def test_add_clouds_and_other_frames_are_never_taken_for_repeats(updater):
    post = sample_box_surface([2.0, 1.0, -1.5], [2.3, 1.3, 0.0], 0.05)
    for i in range(2):
        updater.submit(message("add", post))
        wait_handled(updater, i + 1)
        assert updater.take() is not None  # an ADD cloud always builds
    updater.submit(message("replace", post))
    wait_handled(updater, 3)
    assert updater.take() is not None
    updater.submit(message("replace", post, frame="other"))  # same numbers, another frame
    wait_handled(updater, 4)
    assert updater.take() is not None and updater.unchanged == 0


def test_a_refused_cloud_is_refused_every_time(updater):
    bad = np.array([[1.0, 2.0, np.nan]])
    for i in range(2):
        updater.submit(message("replace", bad))
        wait_handled(updater, i + 1)
    assert updater.layer_stats()["replace"].refused == 2 and updater.unchanged == 0
