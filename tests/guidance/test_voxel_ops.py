"""guidance.voxel_ops against independent references: the distance transform against a brute
force over every feature voxel, the labels and the interpolation against scipy.ndimage (whose
import they replace on the plan path)."""

import numpy as np
import pytest
from scipy import ndimage

from guidance.voxel_ops import feature_transform, interpolate, label26


def _grids(seed: int, n: int):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        shape = tuple(int(s) for s in rng.integers(1, 14, 3))
        occ = rng.random(shape) < rng.choice([0.002, 0.03, 0.3, 0.8])
        yield rng, shape, occ


def test_distance_transform_equals_a_brute_force_nearest_feature():
    for rng, shape, occ in _grids(0, 40):
        if not occ.any():
            occ[tuple(int(rng.integers(0, s)) for s in shape)] = True
        res = float(rng.uniform(0.05, 0.5))
        d, idx = feature_transform(~occ, res)
        cells = np.indices(shape).reshape(3, -1).T
        feats = np.argwhere(occ)
        brute = np.sqrt(((cells[:, None, :] - feats[None, :, :]) ** 2).sum(-1)).min(1) * res
        np.testing.assert_allclose(d.ravel(), brute, rtol=0, atol=1e-12)
        assert idx.dtype == np.int32 and np.all(occ[idx[0], idx[1], idx[2]])
        # the index names a feature at exactly that distance (ties may pick another than scipy)
        own = np.sqrt(((idx.reshape(3, -1).T - cells) ** 2).sum(1)) * res
        np.testing.assert_allclose(own, brute, rtol=0, atol=1e-12)


def test_distance_transform_without_features_is_infinite_and_matches_scipy_distances():
    d, idx = feature_transform(np.ones((4, 3, 2), bool), 0.1)
    assert np.all(np.isinf(d)) and np.all(idx == -1)
    for _, _, occ in _grids(1, 10):
        if occ.any():
            ref = ndimage.distance_transform_edt(~occ, sampling=0.1)
            np.testing.assert_array_equal(feature_transform(~occ, 0.1)[0], ref)


def test_labels_equal_scipy_26_connected_labelling():
    for rng, shape, _ in _grids(2, 40):
        mask = rng.random(shape) < rng.uniform(0.1, 0.7)
        ref, _ = ndimage.label(mask, structure=np.ones((3, 3, 3), bool))
        np.testing.assert_array_equal(label26(mask), ref)


def test_diagonal_neighbours_join_and_a_gap_splits():
    mask = np.zeros((3, 3, 3), bool)
    mask[0, 0, 0] = mask[1, 1, 1] = mask[2, 2, 2] = True  # corner to corner: one component
    assert label26(mask).max() == 1
    mask[1, 1, 1] = False
    assert sorted(np.unique(label26(mask))) == [0, 1, 2]


@pytest.mark.parametrize("seed", [3, 4])
def test_interpolation_equals_map_coordinates_nearest_order_one(seed):
    rng = np.random.default_rng(seed)
    for shape in [(1, 1, 1), (1, 5, 2), (6, 4, 3), (9, 2, 7)]:
        f = rng.normal(size=shape)
        u = rng.uniform(-1.5, np.array(shape) + 0.5, size=(200, 3))
        u[:8] = np.floor(u[:8])  # on voxel centres too
        ref = ndimage.map_coordinates(f, u.T, order=1, mode="nearest")
        np.testing.assert_allclose(interpolate(f, u), ref, rtol=0, atol=1e-12)
