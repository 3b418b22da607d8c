"""Map layers: per-voxel dedup and the point budget against a brute-force LRU of voxels, the
world kept under every layer, frames into NED against the world's boxes, refusals counted with
the last good map kept, and the composition against a map built directly."""

from collections import OrderedDict

import numpy as np
import pytest
from scipy.spatial import cKDTree

from common.world import load_world
from guidance.map_frames import AXES, Frames, FrameTransform, UnknownFrameError
from guidance.map_layers import LayerConfig, LayerMode, MapLayers, MapRefused, changed_box
from guidance.obstacle_map import ObstacleMap, sample_box_surface

WORLD = load_world("lwall_cage")
RNG = np.random.default_rng(11)


@pytest.fixture(scope="module")
def base():
    return ObstacleMap.from_world(WORLD, resolution=0.1)


def cloud(n, lo=(0.5, 0.5, -2.5), hi=(11.5, 5.5, -0.2)):
    return RNG.uniform(lo, hi, size=(n, 3))


def lru_reference(clouds, voxel, budget):
    """The points a budgeted, voxel-deduplicated ADD layer should hold, oldest first."""
    kept = OrderedDict()
    for c in clouds:
        for p in c:
            k = tuple(np.floor(p / voxel).astype(int))
            kept.pop(k, None)
            kept[k] = p
        while len(kept) > budget:
            kept.popitem(last=False)
    return np.array(list(kept.values()))


def test_add_layer_is_an_lru_of_voxels_with_a_budget(base):
    layers = MapLayers(base, [LayerConfig("scan", LayerMode.ADD, budget=3000, voxel=0.2)])
    clouds = [cloud(1500) for _ in range(4)] + [cloud(1500)[:700]]
    for c in clouds:
        layers.apply("scan", c, "tacguide_ned", now=1.0)
    np.testing.assert_array_equal(layers.points("scan"), lru_reference(clouds, 0.2, 3000))


@pytest.mark.parametrize("mode", list(LayerMode))
def test_the_same_map_forever_keeps_one_copy(base, mode):
    layers = MapLayers(base, [LayerConfig("m", mode, budget=10**6)])
    same = cloud(20000)
    counts = {layers.apply("m", same, "tacguide_ned", float(k)).layer_points for k in range(20)}
    voxels = {tuple(v) for v in np.floor(same / 0.1).astype(int)}
    assert counts == {len(voxels)}
    assert layers.stats()["m"].accepted == 20


def test_replace_keeps_the_latest_cloud_and_never_the_worlds_boxes(base):
    layers = MapLayers(base, [LayerConfig("full", LayerMode.REPLACE, budget=1000, voxel=0.05)])
    first = layers.compose()
    np.testing.assert_array_equal(first.occupied, base.occupied)
    layers.apply("full", cloud(600), "tacguide_ned", 1.0)
    second = cloud(1500)
    change = layers.apply("full", second, "tacguide_ned", 2.0)
    assert change.layer_points == 1000 and change.dropped == change.kept - 1000
    np.testing.assert_array_equal(layers.points("full"), lru_reference([second], 0.05, 1000))
    layers.apply("full", np.zeros((0, 3)), "tacguide_ned", 3.0)  # an empty map replaces it
    empty = layers.compose()
    np.testing.assert_array_equal(empty.occupied, base.occupied)  # the boxes are all still there
    np.testing.assert_array_equal(empty.points, base.points)


def test_the_composition_is_the_map_of_the_union(base):
    layers = MapLayers(base, [LayerConfig("a", LayerMode.ADD), LayerConfig("b")])
    layers.apply("a", cloud(3000), "tacguide_ned", 1.0)
    layers.apply("b", cloud(2000), "tacguide_ned", 1.0)
    m = layers.compose()
    union = np.concatenate([base.points, layers.points("a"), layers.points("b")])
    direct = ObstacleMap(union, base.bounds_min, base.bounds_max, resolution=0.1,
                         solid=base.solid)
    np.testing.assert_array_equal(m.distance, direct.distance)
    np.testing.assert_array_equal(m.points, union)
    assert m is not layers.compose()  # a fresh object every time: the caller swaps it in
    box = changed_box(base, m)
    diff = np.argwhere(base.occupied != m.occupied)
    assert box.lo == tuple(diff.min(0)) and box.hi == tuple(diff.max(0) + 1)


@pytest.mark.parametrize("rotation", ["enu", "flu", [0.9238795, 0.0, 0.0, 0.3826834]])
def test_a_cloud_in_another_frame_lands_on_the_worlds_boxes(base, rotation):
    tf = FrameTransform.parse({"rotation": rotation, "translation": [2.0, -1.0, 0.5]})
    frames = Frames.parse({"map": {"rotation": rotation, "translation": [2.0, -1.0, 0.5]}})
    ned = np.unique(np.concatenate([sample_box_surface(b.min, b.max, 0.1)
                                    for b in WORLD.obstacles]), axis=0)
    in_map = (ned - tf.translation) @ tf.rotation  # R'(p - t): the same surfaces seen in "map"
    assert not np.allclose(in_map, ned)
    layers = MapLayers(base, [LayerConfig("m", voxel=0.01)], frames)
    layers.apply("m", in_map, "map", 1.0)
    landed = layers.points("m")
    on_box = np.min([b.distance(landed) for b in WORLD.obstacles], axis=0)
    assert on_box.max() < 1e-9  # every point on a box surface ...
    gap, _ = cKDTree(landed).query(ned)
    assert gap.max() < 0.02  # ... and every surface sample kept (within its 1 cm voxel)


def test_refusals_are_counted_and_leave_the_layer_as_it_was(base):
    layers = MapLayers(base, [LayerConfig("m")])
    layers.apply("m", cloud(500), "tacguide_ned", 1.0)
    good, version = layers.points("m").copy(), layers.version
    bad = cloud(10)
    bad[4, 1] = np.nan
    for points, frame, reason in [
        (cloud(10), "lidar", "frame_id 'lidar' has no configured transform"),
        (bad, "tacguide_ned", "NaN or infinite"),
        (np.zeros((4, 2)), "tacguide_ned", "expected shape (N, 3)"),
    ]:
        with pytest.raises(MapRefused, match=reason.replace("(", r"\(").replace(")", r"\)")):
            layers.apply("m", points, frame, 2.0)
    stats = layers.stats()["m"]
    assert stats.refused == 3 and "expected shape" in stats.last_reason and stats.accepted == 1
    np.testing.assert_array_equal(layers.points("m"), good)
    assert layers.version == version
    with pytest.raises(MapRefused, match="layer 'other' is not configured"):
        layers.apply("other", cloud(3), "tacguide_ned", 2.0)


def test_points_far_outside_the_volume_are_cropped(base):
    layers = MapLayers(base, [LayerConfig("m", crop_margin=1.0)])
    far = np.array([[100.0, 2.0, -1.0], [12.9, 3.0, -1.0], [14.0, 3.0, -1.0]])
    change = layers.apply("m", far, "tacguide_ned", 1.0)
    assert change.cropped == 2 and change.layer_points == 1


def test_bad_frames_and_layers_are_named():
    with pytest.raises(UnknownFrameError):
        Frames().to_ned("map", np.zeros((1, 3)))
    with pytest.raises(ValueError, match="not a proper rotation"):
        FrameTransform.parse({"rotation": np.diag([1.0, 1.0, -1.0]).tolist()})
    with pytest.raises(ValueError, match="axes 'nwu'"):
        FrameTransform.parse("nwu")
    with pytest.raises(ValueError, match="world's NED frame"):
        Frames.parse({"tacguide_ned": "enu"})
    with pytest.raises(ValueError, match="budget"):
        LayerConfig("x", budget=0)
    with pytest.raises(ValueError, match="mode 'merge'"):
        LayerConfig("x", mode="merge")
    np.testing.assert_array_equal(AXES["enu"] @ AXES["enu"], np.eye(3))
