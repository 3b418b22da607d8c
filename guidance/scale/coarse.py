"""``CoarseMap``: occupancy and a capped distance bound on coarse cells over a whole site.

    cmap = CoarseMap.from_counts(grid, counts, d_cap=8.0)
    cmap.add_cells(idx)          new occupied cells (K, 3): distances lowered in a padded block
    cmap.add_flat(flat)          the same by flat cell index (what PointStore.add returns)
    cmap.lower_bound(p)          metres: no obstacle point is nearer than this to p (K,)

Symbols
    res         coarse cell edge (m), 1 m by default: 200 x 200 x 31 cells over the 200 m site
                (1.2 million: 1.2 MB of occupancy, 5 MB of distances, against 120 million
                voxels at 0.1 m)
    D(c)        float32 metres from cell c's centre to the nearest occupied cell's centre,
                capped at d_cap (beyond it nothing the route cares about changes)
    lb(c)       max(D(c) - sqrt(3) res, 0): a point anywhere in c and an obstacle point anywhere
                in an occupied cell are each within res sqrt(3) / 2 of their centres, so their
                distance is at least D(c) - sqrt(3) res (0 in occupied cells). It holds on the
                cell's closure too, which is what a segment between neighbours' centres crosses.

Adding cells only lowers D: the new D is min(D, distance to the new cells), and the new cells
cannot change D beyond d_cap of them, so an EDT of a block padded by ceil(d_cap / res) cells
around them is exact (against a fresh capped EDT: tests/guidance/test_scale_coarse.py).
Removing cells (space seen free) is not supported: scans only add.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from guidance.errors import InvalidInputError
from guidance.obstacle_map import Grid, VoxelBox


class CoarseMap:
    """Occupancy + capped distance on a coarse grid (see the module docstring)."""

    def __init__(self, grid: Grid, occupied: np.ndarray, d_cap: float = 8.0):
        if not (np.isfinite(d_cap) and d_cap > 0):
            raise InvalidInputError(f"d_cap: expected > 0 m, got {d_cap!r}")
        occupied = np.asarray(occupied, bool)
        if occupied.shape != grid.shape:
            raise InvalidInputError(f"occupied: expected shape {grid.shape}, got {occupied.shape}")
        self.grid, self.d_cap = grid, float(d_cap)
        self.occupied = occupied.copy()
        self.distance = self._capped_edt(self.occupied)

    @classmethod
    def from_counts(cls, grid: Grid, counts: np.ndarray, d_cap: float = 8.0) -> CoarseMap:
        """Cells with at least one point are occupied."""
        return cls(grid, np.asarray(counts) > 0, d_cap)

    @property
    def resolution(self) -> float:
        return self.grid.resolution

    @property
    def nbytes(self) -> int:
        return self.occupied.nbytes + self.distance.nbytes

    def _capped_edt(self, occupied: np.ndarray) -> np.ndarray:
        if not occupied.any():
            return np.full(occupied.shape, self.d_cap, np.float32)
        d = ndimage.distance_transform_edt(~occupied, sampling=self.resolution)
        return np.minimum(d, self.d_cap).astype(np.float32)

    def add_cells(self, idx) -> VoxelBox:
        """Occupy cells idx (K, 3) (in range); return the box of cells whose D may have fallen."""
        idx = np.asarray(idx, np.int64).reshape(-1, 3)
        if len(idx) and not np.all(self.grid.inside(idx)):
            raise InvalidInputError("add_cells: cell indices outside the grid")
        if len(idx):
            idx = idx[~self.occupied[idx[:, 0], idx[:, 1], idx[:, 2]]]
        if len(idx) == 0:
            return VoxelBox.empty()
        self.occupied[idx[:, 0], idx[:, 1], idx[:, 2]] = True
        pad = int(np.ceil(self.d_cap / self.resolution))
        shape = np.array(self.grid.shape)
        blo = np.maximum(idx.min(0) - pad, 0)
        bhi = np.minimum(idx.max(0) + 1 + pad, shape)
        feature = np.zeros(tuple(bhi - blo), bool)
        rel = idx - blo
        feature[rel[:, 0], rel[:, 1], rel[:, 2]] = True
        box = VoxelBox(tuple(int(v) for v in blo), tuple(int(v) for v in bhi))
        d_new = ndimage.distance_transform_edt(~feature, sampling=self.resolution)
        sl = box.slices
        np.minimum(self.distance[sl], d_new.astype(np.float32), out=self.distance[sl])
        return box

    def add_flat(self, flat: np.ndarray) -> VoxelBox:
        """Occupy the cells of flat indices i ny nz + j nz + k (in range), as ``add_cells``."""
        flat = np.asarray(flat, np.int64)
        flat = flat[~self.occupied.ravel()[flat]]  # most of a scan lands in known cells
        if len(flat) == 0:
            return VoxelBox.empty()
        flat = np.unique(flat)
        return self.add_cells(np.stack(np.unravel_index(flat, self.grid.shape), axis=1))

    def cell_lower_bound(self) -> np.ndarray:
        """lb per cell (grid-shaped float32, metres)."""
        return np.maximum(self.distance - np.float32(2.0 * self.grid.half_diagonal), 0.0)

    def lower_bound(self, p) -> np.ndarray:
        """lb of the cells holding points p (K, 3); 0 outside the grid (K,)."""
        idx = self.grid.index(np.asarray(p, float))
        inside = self.grid.inside(idx)
        out = np.zeros(len(idx))
        i = idx[inside]
        d = self.distance[i[:, 0], i[:, 1], i[:, 2]].astype(float)
        out[inside] = np.maximum(d - 2.0 * self.grid.half_diagonal, 0.0)
        return out
