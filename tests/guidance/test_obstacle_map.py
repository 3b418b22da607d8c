"""The shared obstacle map: KD-tree, occupancy and distance field agree with geometry."""

import numpy as np
import pytest

from common.world import load_world
from guidance.errors import InvalidInputError
from guidance.obstacle_map import ObstacleMap, sample_box_surface


def test_distance_field_matches_exact_box_distance():
    world = load_world("lwall_cage")
    m = ObstacleMap.from_world(world, resolution=0.1, vehicle_radius=0.2)
    rng = np.random.default_rng(0)
    p = rng.uniform(world.bounds.min + 0.2, world.bounds.max - 0.2, size=(500, 3))
    exact = np.min([b.distance(p) for b in world.obstacles], axis=0)
    field = m.distance_at(p)
    # Voxel-centre distances are within a voxel diagonal of the exact distance.
    assert np.all(np.abs(field - exact) <= np.sqrt(3) * 0.1 + 1e-6)
    # clearance is conservative: where it says free, the sphere really is clear.
    free = m.is_free(p)
    assert np.all(exact[free] > 0.2)


def test_nearest_point_is_on_the_obstacle():
    world = load_world("box_room")
    m = ObstacleMap.from_world(world, resolution=0.05)
    d, q = m.nearest([[0.3, 1.2, -1.2]])
    assert d[0] == pytest.approx(0.3, abs=0.03)
    assert q[0][0] == pytest.approx(0.0)


def test_empty_map_and_bad_input():
    m = ObstacleMap(np.zeros((0, 3)), [0, 0, -1], [1, 1, 0])
    d, q = m.nearest([0.5, 0.5, -0.5])
    assert np.isinf(d[0]) and np.isnan(q).all()
    assert m.is_free([[0.5, 0.5, -0.5]])[0]
    assert not m.is_free([[2.0, 0.5, -0.5]])[0]  # outside the grid is never free
    with pytest.raises(InvalidInputError, match="points"):
        ObstacleMap([[np.nan, 0, 0]], [0, 0, -1], [1, 1, 0])
    with pytest.raises(InvalidInputError, match="bounds"):
        ObstacleMap(np.zeros((0, 3)), [0, 0, 0], [1, 1, 0])


def test_surface_samples_cover_every_face():
    pts = sample_box_surface([0, 0, 0], [1, 2, 3], 0.25)
    for axis, (lo, hi) in enumerate([(0, 1), (0, 2), (0, 3)]):
        assert np.any(pts[:, axis] == lo) and np.any(pts[:, axis] == hi)
    assert np.all((pts >= 0) & (pts <= [1, 2, 3]))
