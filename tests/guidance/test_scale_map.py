"""The scale-out's maps against brute force: the site's geometry and samples, the point store's
box query, the coarse distance bound and its incremental update, the window as a plain
ObstacleMap (guidance/scale, guidance/scenarios/site.py)."""

import numpy as np
import pytest
from scipy import ndimage
from scipy.spatial import cKDTree

from guidance.errors import InvalidInputError
from guidance.obstacle_map import Grid, ObstacleMap
from guidance.scale.coarse import CoarseMap
from guidance.scale.site_map import SiteMap
from guidance.scale.store import PointStore
from guidance.scale.window import LocalWindow
from guidance.scenarios.site import generate_site
from tests.guidance.scale_site import N_POINTS, SEED, small_points, small_site


@pytest.fixture(scope="module")
def site():
    return small_site()


@pytest.fixture(scope="module")
def points():
    return small_points()


def test_site_is_seeded_and_has_every_kind(site):
    again = generate_site(SEED, 30.0, block=14.0, street=6.0, border=4.0)
    assert np.array_equal(site.boxes, again.boxes) and np.array_equal(site.trees, again.trees)
    assert {"building", "wall", "trunk"} <= set(site.kinds)
    lo, hi = site.bounds
    assert np.all(site.boxes[:, 0] >= lo) and np.all(site.boxes[:, 1] <= hi)


def test_samples_lie_on_the_surfaces_and_cover_them(site, points):
    assert abs(len(points) - N_POINTS) < 0.05 * N_POINTS
    # every sample is on a solid's surface (distance 0 to the union, float32 rounding aside)
    assert site.distance(points[::7]).max() < 1e-4
    # and every surface point has a sample within max_gap: points drawn on the ground
    rng = np.random.default_rng(0)
    ground = np.c_[rng.uniform(0, site.size, (500, 2)), np.zeros(500)]
    on_ground = site.distance(ground - [0, 0, 1e-3]) > 1e-3 - 1e-9  # not under a box
    d, _ = cKDTree(points).query(ground[on_ground])
    assert d.max() <= site.max_gap(N_POINTS) + 1e-4


def test_site_distance_matches_a_brute_force_on_boxes(site):
    rng = np.random.default_rng(1)
    p = rng.uniform(*site.bounds, (300, 3))
    want = np.maximum(-p[:, 2], 0.0)
    for lo, hi in site.boxes:
        want = np.minimum(want, np.linalg.norm(np.clip(p, lo, hi) - p, axis=1))
    for c in site.trees:
        want = np.minimum(want, np.maximum(np.linalg.norm(p - c[:3], axis=1) - c[3], 0.0))
    assert np.allclose(site.distance(p), want, atol=1e-12)


def test_store_box_query_equals_a_mask_before_and_after_scans(site, points):
    grid = Grid.covering(*site.bounds, 1.0)
    store = PointStore(points, grid, compact_at=10**9)
    rng = np.random.default_rng(2)
    scan = rng.uniform(*site.bounds, (5000, 3)).astype(np.float32)
    everything = points
    for stage in ("sorted", "pending", "compacted"):
        if stage == "pending":
            store.add(scan)
            everything = np.concatenate([points, scan])
        if stage == "compacted":
            store.compact()
        assert len(store) == len(everything)
        for _ in range(5):
            lo = rng.uniform(site.bounds[0], site.bounds[1] - 5)
            hi = lo + rng.uniform(0.5, 12, 3)
            got = store.in_box(lo, hi)
            want = everything[np.all((everything >= lo) & (everything <= hi), axis=1)]
            assert sorted(map(tuple, got)) == sorted(map(tuple, want.astype(float)))


def test_store_cell_keys_match_the_grids_index(site, points):
    grid = Grid.covering(*site.bounds, 1.0)
    store = PointStore(np.zeros((0, 3)), grid)
    rng = np.random.default_rng(6)
    # points on cell faces and outside the grid too
    pts = np.concatenate([points[:5000], np.round(points[5000:6000]),
                          rng.uniform(site.bounds[0] - 3, site.bounds[1] + 3, (1000, 3))])
    pts = pts.astype(np.float32)
    keys, inside = store._keys(pts)
    idx = grid.index(pts)
    assert np.array_equal(inside, grid.inside(idx))
    want = np.ravel_multi_index(tuple(idx[inside].T), grid.shape)
    assert np.array_equal(keys[inside], want) and np.all(keys[~inside] == -1)
    assert store.add(pts).tolist() == want.tolist() and store.dropped == int((~inside).sum())


def _capped(occ, res, cap):
    return np.minimum(ndimage.distance_transform_edt(~occ, sampling=res), cap)


def test_coarse_distance_update_equals_a_fresh_capped_edt():
    rng = np.random.default_rng(3)
    grid = Grid.covering(np.zeros(3), np.array([40.0, 30.0, 12.0]), 1.0)
    occ = rng.random(grid.shape) < 0.01
    cmap = CoarseMap(grid, occ, d_cap=5.0)
    assert np.allclose(cmap.distance, _capped(occ, 1.0, 5.0), atol=1e-5)
    for _ in range(3):
        new = rng.integers(0, grid.shape, (20, 3))
        prev = cmap.distance.copy()
        box = cmap.add_cells(new)
        occ[new[:, 0], new[:, 1], new[:, 2]] = True
        fresh = _capped(occ, 1.0, 5.0)
        assert np.allclose(cmap.distance, fresh, atol=1e-5)
        assert np.array_equal(cmap.occupied, occ)
        outside = np.ones(grid.shape, bool)
        outside[box.slices] = False  # nothing changes beyond the returned box
        assert np.array_equal(prev[outside], cmap.distance[outside])
    with pytest.raises(InvalidInputError):
        cmap.add_cells([[99, 0, 0]])


def test_coarse_lower_bound_never_exceeds_the_distance_to_the_points(site, points):
    smap = SiteMap(points, *site.bounds)
    rng = np.random.default_rng(4)
    p = rng.uniform(*site.bounds, (4000, 3))
    lb = smap.coarse.lower_bound(p)
    d, _ = cKDTree(points).query(p)
    assert np.all(lb <= d + 1e-6)
    assert np.mean(lb > 0) > 0.3  # and it is not vacuous


def test_scan_merge_updates_store_and_coarse_cells(site, points):
    smap = SiteMap(points, *site.bounds)
    lb = smap.coarse.cell_lower_bound()
    open_cell = np.argwhere(lb >= 2.0)[0]  # a new obstacle (a crane's hook) in open air
    at = smap.coarse.grid.centres(open_cell[None])[0]
    rng = np.random.default_rng(5)
    scan = rng.uniform(at - 0.4, at + 0.4, (2000, 3))
    before = smap.coarse.lower_bound([at])[0]
    box = smap.merge_scan(scan)
    assert not box.is_empty and smap.version == 1
    assert smap.coarse.lower_bound([at])[0] == 0.0 < before
    d, _ = cKDTree(np.concatenate([points, scan])).query(at + [2.5, 0, 0])
    assert smap.coarse.lower_bound([at + [2.5, 0, 0]])[0] <= d
    assert len(smap.store) == len(points) + len(scan)
    again = smap.merge_scan(scan)  # nothing new: no coarse change
    assert again.is_empty and smap.version == 1


def test_window_is_the_obstacle_map_of_its_points_and_scrolls(site, points):
    smap = SiteMap(points, *site.bounds)
    win = LocalWindow(smap.store, site.bounds, half=(4.0, 4.0, 3.0), edge=1.5)
    p = np.array([10.0, 12.0, -3.0])
    omap = win.place(p)
    lo, hi = omap.bounds_min, omap.bounds_max
    inside = points[np.all((points >= lo) & (points <= hi), axis=1)].astype(float)
    direct = ObstacleMap(inside, lo, hi, resolution=0.1, vehicle_radius=0.25)
    assert np.array_equal(omap.distance, direct.distance)
    assert np.array_equal(omap.occupied, direct.occupied)
    assert not win.follow(p + [0.5, 0, 0])  # well inside: no scroll
    assert win.follow(p + [3.0, 0, 0]) and win.version == 2  # 1 m from the north face
    assert np.all(win.contains(p + [3.0, 0, 0], 1.5))
    # a face on the site's own bounds never scrolls
    win.place([1.0, 12.0, -3.0])
    assert not win.near_edge([0.3, 12.0, -3.0])
    # a scan in the window lands in its map
    box = win.add_points([[1.5, 12.0, -3.0]])
    assert not box.is_empty and win.omap.clearance([1.5, 12.0, -3.0])[0] < 0


def test_window_keeps_the_newest_point_of_each_voxel(site, points):
    from guidance.scale.window import newest_per_voxel

    rng = np.random.default_rng(7)
    lo, hi = np.array([5.0, 5.0, -4.0]), np.array([9.0, 8.0, 0.5])
    pts = np.concatenate([points[np.all((points >= lo) & (points <= hi), axis=1)],
                          rng.uniform([6, 6, -3], [6.3, 6.3, -2.7], (3000, 3))]).astype(float)
    got = newest_per_voxel(pts, lo, hi, 0.1)
    newest = {}
    for i, p in enumerate(pts):  # brute force: the last point of each voxel wins
        key = tuple(np.minimum(np.floor((p - lo) / 0.1).astype(int), [40, 30, 45]))
        newest[key] = i
    assert np.array_equal(got, pts[sorted(newest.values())])
    # the dense 0.3 m cube of 3000 points keeps one point in each voxel it touches (4^3 at most)
    cube = np.all((got >= [6, 6, -3]) & (got <= [6.3, 6.3, -2.7]), axis=1)
    assert cube.sum() <= 64
