"""Incremental map updates agree with a full rebuild, and report the voxels they changed."""

import numpy as np
import pytest

from common.world import load_world
from guidance.errors import InvalidInputError
from guidance.obstacle_map import ObstacleMap, VoxelBox

LO, HI = np.array([0.0, 0.0, -2.0]), np.array([4.0, 3.0, 0.0])


def _rebuilt(m: ObstacleMap) -> ObstacleMap:
    return ObstacleMap(
        m.points,
        m.bounds_min,
        m.bounds_max,
        resolution=m.resolution,
        vehicle_radius=m.vehicle_radius,
        solid=m._solid,
    )


def _assert_same_as_rebuild(m: ObstacleMap) -> None:
    full = _rebuilt(m)
    assert np.array_equal(m.occupied, full.occupied)
    np.testing.assert_allclose(m.distance, full.distance, rtol=0, atol=1e-6)
    # The kept nearest-feature index points at an occupied voxel at exactly that distance.
    if m.occupied.any():
        ni = m.nearest_index
        assert np.all(m.occupied[ni[0], ni[1], ni[2]])
        ii = np.indices(m.grid.shape)
        d = np.sqrt(sum((ni[a] - ii[a]) ** 2 for a in range(3))) * m.resolution
        np.testing.assert_allclose(d, m.distance, atol=1e-5)
    assert len(m.points) == (0 if m.tree is None else m.tree.n)


def _box_of_differences(before: np.ndarray, after: np.ndarray) -> VoxelBox:
    return VoxelBox.bounding(np.argwhere(before != after))


def _contains(outer: VoxelBox, inner: VoxelBox) -> bool:
    return inner.is_empty or (
        all(a <= b for a, b in zip(outer.lo, inner.lo, strict=True))
        and all(a >= b for a, b in zip(outer.hi, inner.hi, strict=True))
    )


def test_random_adds_and_removals_equal_full_rebuild():
    rng = np.random.default_rng(3)
    m = ObstacleMap(rng.uniform(LO, HI, size=(60, 3)), LO, HI, resolution=0.1)
    for step in range(24):
        before_d, before_o = m.distance.copy(), m.occupied.copy()
        if step % 2 == 0:
            centre = rng.uniform(LO, HI)
            cluster = centre + rng.normal(scale=0.15, size=(rng.integers(1, 40), 3))
            change = m.add_points(cluster)
        else:
            c = rng.uniform(LO, HI)
            change = m.remove_points_in_box(
                c - rng.uniform(0.1, 0.8, 3), c + rng.uniform(0.1, 0.8, 3)
            )
        _assert_same_as_rebuild(m)
        # The returned box covers every voxel whose occupancy or distance changed.
        assert _contains(change, _box_of_differences(before_d, m.distance))
        assert _contains(change, _box_of_differences(before_o, m.occupied))


def test_updates_touch_only_a_bounded_region():
    world = load_world("lwall_cage")
    m = ObstacleMap.from_world(world, resolution=0.1)
    change = m.add_points([[2.0, 1.0, -1.0]])
    _assert_same_as_rebuild(m)
    # A new point lowers distances only where it is nearer than the old nearest obstacle:
    # within the old distance of its own voxel (about 4 m here, from the L wall at x = 6).
    assert not change.is_empty
    reach = m.resolution * (np.array(change.hi) - np.array(change.lo))
    assert np.all(reach <= 2 * (4.0 + m.resolution) + 1e-9)
    assert np.prod(reach) < 0.5 * np.prod(world.bounds.max - world.bounds.min)
    change = m.remove_points_in_box([1.9, 0.9, -1.1], [2.1, 1.1, -0.9])
    _assert_same_as_rebuild(m)
    assert not change.is_empty


def test_removing_a_solid_box_clears_its_interior_and_matches_rebuild():
    world = load_world("lwall_cage")
    m = ObstacleMap.from_world(world, resolution=0.1)
    leg = world.obstacles[1]
    m.remove_points_in_box(leg.min - 0.01, leg.max + 0.01)
    _assert_same_as_rebuild(m)
    centre = 0.5 * (leg.min + leg.max) + np.array([0.5, 0.0, 0.0])
    assert m.distance_at(centre)[0] > 0.15
    assert m.is_free([[7.8, 4.4, -0.8]])[0]


def test_empty_map_grows_and_empties_again():
    m = ObstacleMap(np.zeros((0, 3)), LO, HI, resolution=0.2)
    change = m.add_points([[1.0, 1.0, -1.0], [3.0, 2.0, -0.5]])
    _assert_same_as_rebuild(m)
    assert change.lo == (0, 0, 0) and change.hi == m.grid.shape  # every distance fell
    m.remove_points_in_box(LO, HI)
    _assert_same_as_rebuild(m)
    assert m.tree is None and not m.occupied.any()
    assert m.nearest(np.array([1.0, 1.0, -1.0]))[0][0] == np.inf


def test_no_op_updates_and_bad_input():
    m = ObstacleMap([[1.0, 1.0, -1.0]], LO, HI, resolution=0.1)
    assert m.add_points(np.zeros((0, 3))).is_empty
    assert m.add_points([[1.0, 1.0, -1.0]]).is_empty  # its voxel was occupied already
    assert m.remove_points_in_box([3.0, 2.0, -0.5], [3.5, 2.5, -0.1]).is_empty
    assert m.remove_points_in_box([10.0, 10.0, 1.0], [11.0, 11.0, 2.0]).is_empty  # off the grid
    with pytest.raises(InvalidInputError, match="points"):
        m.add_points([[np.nan, 0.0, 0.0]])
    with pytest.raises(InvalidInputError, match="hi"):
        m.remove_points_in_box([1.0, 1.0, 1.0], [0.0, 0.0, 0.0])
