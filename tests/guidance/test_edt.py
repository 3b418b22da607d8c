"""guidance/edt.py against scipy.ndimage.distance_transform_edt, exactly (distances and the
nearest features' indices, bit for bit), on random grids of every density; the maps that use
it against scipy too; and the kernel releasing the interpreter lock (a thread keeps running)."""

import threading
import time

import numpy as np
import pytest
from scipy import ndimage

from guidance.edt import distance_transform, slice_distance_transform
from guidance.errors import InvalidInputError
from guidance.obstacle_map import ObstacleMap
from guidance.planner.cover_field import side_cap, side_distance


def random_grids(n, seed=0):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        shape = tuple(int(s) for s in rng.integers(1, 28, 3))
        occ = rng.random(shape) < rng.choice([0.001, 0.01, 0.1, 0.5, 0.9])
        occ[tuple(int(rng.integers(0, s)) for s in shape)] = True
        yield occ, float(rng.choice([0.1, 0.05, 0.25, 1.0, 0.3]))


def test_the_3d_transform_is_scipys_bit_for_bit_with_its_tie_breaks():
    for occ, res in random_grids(80):
        d, ft = distance_transform(~occ, res)
        d_ref, ft_ref = ndimage.distance_transform_edt(~occ, sampling=res, return_indices=True)
        assert d.dtype == np.float64 and ft.dtype == np.int32
        assert np.array_equal(d, d_ref), (occ.shape, res)
        assert np.array_equal(ft, ft_ref), (occ.shape, res)


def test_anisotropic_voxels_are_scipys_too():
    for occ, _ in random_grids(20, seed=1):
        res = (0.1, 0.3, 0.07)
        d, ft = distance_transform(~occ, res)
        d_ref, ft_ref = ndimage.distance_transform_edt(~occ, sampling=res, return_indices=True)
        assert np.array_equal(d, d_ref) and np.array_equal(ft, ft_ref)


def test_the_slice_transform_is_scipys_2d_transform_of_each_slice():
    for occ, res in random_grids(60, seed=2):
        d = slice_distance_transform(~occ, res)
        for k in range(occ.shape[2]):
            if occ[:, :, k].any():
                ref = ndimage.distance_transform_edt(~occ[:, :, k], sampling=res)
                assert np.array_equal(d[:, :, k], ref), (occ.shape, res, k)
            else:
                assert np.all(d[:, :, k] == -1.0)


def test_a_grid_with_no_feature_is_marked_not_measured():
    d, ft = distance_transform(np.ones((4, 5, 6), bool), 0.1)
    assert np.all(d == -1.0) and np.all(ft[0] == -1)


def test_the_maps_fields_are_scipys():
    rng = np.random.default_rng(3)
    pts = rng.uniform([0, 0, -3], [4, 3, 0], (300, 3))
    omap = ObstacleMap(pts, [0, 0, -3], [4, 3, 0], resolution=0.1)
    d_ref, i_ref = ndimage.distance_transform_edt(~omap.occupied, sampling=0.1,
                                                  return_indices=True)
    assert np.array_equal(omap.distance, d_ref.astype(np.float32))
    assert np.array_equal(omap.nearest_index, i_ref)
    cap, side = side_cap(omap), side_distance(omap)
    occ = omap.occupied
    for k in range(occ.shape[2]):
        ref = ndimage.distance_transform_edt(~occ[:, :, k], sampling=0.1) \
            if occ[:, :, k].any() else np.full(occ.shape[:2], cap)
        assert np.array_equal(side[:, :, k], ref)


@pytest.mark.parametrize("free, res", [(np.ones((3, 3)), 0.1), (np.ones((0, 3, 3)), 0.1),
                                       (np.ones((3, 3, 3)), 0.0), (np.ones((3, 3, 3)), -1.0)])
def test_bad_inputs_are_named(free, res):
    with pytest.raises(InvalidInputError, match="free|res"):
        distance_transform(free, res)


def test_the_kernel_releases_the_interpreter_lock():
    """While a transform of ~1M voxels runs in a thread, this thread keeps waking every ms
    (with the lock held it would wake about once: numba never hands it back)."""
    occ = np.random.default_rng(4).random((120, 120, 80)) < 0.005
    distance_transform(~occ[:8, :8, :8], 0.1)  # compiled (or loaded) first
    done = threading.Event()
    spent = []

    def run():
        t0 = time.perf_counter()
        distance_transform(~occ, 0.1)
        spent.append(time.perf_counter() - t0)
        done.set()

    worker = threading.Thread(target=run)
    worker.start()
    wakes = 0
    while not done.wait(0.001):
        wakes += 1
    worker.join(10.0)
    assert spent and spent[0] > 0.05  # long enough to tell
    assert wakes >= 10, (wakes, spent)


def test_distances_equal_a_brute_force_nearest_feature():
    """Beside scipy (above), an independent reference: the nearest feature voxel by brute force."""
    rng = np.random.default_rng(11)
    for _ in range(12):
        shape = tuple(int(s) for s in rng.integers(1, 12, 3))
        occ = rng.random(shape) < rng.choice([0.01, 0.1, 0.5])
        if not occ.any():
            continue
        d, ft = distance_transform(~occ, 0.1)
        cells = np.indices(shape).reshape(3, -1).T
        feats = np.argwhere(occ)
        brute = np.sqrt(((cells[:, None, :] - feats[None, :, :]) ** 2).sum(-1)).min(1) * 0.1
        np.testing.assert_allclose(d.ravel(), brute, rtol=0, atol=1e-12)
        assert np.all(occ[ft[0], ft[1], ft[2]])  # each index names a feature voxel
