"""guidance.voxel_ops against independent references: the labels and the interpolation against
scipy.ndimage (whose import they replace on the plan path); the distance transform is
tests/guidance/test_edt.py's."""

import numpy as np
import pytest
from scipy import ndimage

from guidance.voxel_ops import interpolate, label26


def _grids(seed: int, n: int):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        shape = tuple(int(s) for s in rng.integers(1, 14, 3))
        occ = rng.random(shape) < rng.choice([0.002, 0.03, 0.3, 0.8])
        yield rng, shape, occ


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
