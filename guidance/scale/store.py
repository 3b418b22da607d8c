"""``PointStore``: every obstacle point of a site, bucketed by coarse cell, for window fills.

    store = PointStore(points, grid)     points (N, 3) NED m; grid a coarse ``Grid`` (1 m, say)
    store.in_box(lo, hi)                 (K, 3) float64: the points with lo <= p <= hi
    store.add(points)                    a scan's points, appended (no sort: O(K)); their cells
    store.cell_counts()                  points per coarse cell (the coarse occupancy's source)

Layout: ``sorted`` (N, 3) float32 ordered by the flat cell index i ny nz + j nz + k, and
``starts`` (cells + 1) int64 with the points of cell c at sorted[starts[c]:starts[c + 1]]. A box
of cells is then one contiguous run per (i, j) column, so a 16 x 16 x 8 m window reads about 300
slices, never the whole store. Scans go to ``pending`` arrays, searched by a plain mask, and are
sorted in (``compact``) once they pass ``compact_at`` points: a 100k-point scan costs an append,
not a 5M-point sort.

float32 coordinates: 15 um at 200 m (half the memory of float64; the 0.1 m voxels never see it).
Points outside the grid are dropped and counted (``dropped``).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from guidance.errors import InvalidInputError
from guidance.obstacle_map import Grid
from guidance.validate import as_array


def _points(name: str, points) -> np.ndarray:
    pts = np.asarray(points, dtype=np.float32)
    if pts.size == 0:
        return np.zeros((0, 3), np.float32)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise InvalidInputError(f"{name}: expected shape (N, 3), got {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise InvalidInputError(f"{name}: NaN or infinite coordinates")
    return pts


@njit(cache=True, nogil=True)
def _cell_keys(pts, origin, res, shape):
    """Flat cell index and inside flag per point, in one pass (Grid.index's arithmetic:
    floor((p - origin) / res) in float64)."""
    n = pts.shape[0]
    keys = np.empty(n, np.int64)
    inside = np.empty(n, np.bool_)
    for r in range(n):
        ok = True
        key = 0
        for a in range(3):
            i = np.int64(np.floor((np.float64(pts[r, a]) - origin[a]) / res))
            if i < 0 or i >= shape[a]:
                ok = False
            key = key * shape[a] + i
        keys[r] = key if ok else -1
        inside[r] = ok
    return keys, inside


class PointStore:
    """Points bucketed by the cells of ``grid`` (see the module docstring)."""

    def __init__(self, points, grid: Grid, compact_at: int = 1_000_000):
        if not isinstance(grid, Grid):
            raise InvalidInputError(f"grid: expected a Grid, got {type(grid).__name__}")
        self.grid = grid
        self.compact_at = int(compact_at)
        self.dropped = 0
        self.n_cells = int(np.prod(grid.shape))
        self._pending: list[np.ndarray] = []
        self._sort(_points("points", points))

    def _keys(self, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(flat cell index (-1 outside), inside mask) of points."""
        return _cell_keys(pts, self.grid.origin, self.grid.resolution,
                          np.array(self.grid.shape, np.int64))

    def _sort(self, pts: np.ndarray) -> None:
        keys, inside = self._keys(pts)
        self.dropped += int((~inside).sum())
        keys, pts = keys[inside], pts[inside]
        order = np.argsort(keys, kind="stable")
        self.sorted = pts[order]
        counts = np.bincount(keys, minlength=self.n_cells)
        self.starts = np.zeros(self.n_cells + 1, np.int64)
        np.cumsum(counts, out=self.starts[1:])

    def __len__(self) -> int:
        return len(self.sorted) + sum(len(p) for p in self._pending)

    @property
    def nbytes(self) -> int:
        return self.sorted.nbytes + self.starts.nbytes + sum(p.nbytes for p in self._pending)

    def add(self, points) -> np.ndarray:
        """Append a scan (K, 3); return the flat cell indices of the points kept (those inside
        the grid)."""
        pts = _points("points", points)
        keys, inside = self._keys(pts)
        if not inside.all():  # the usual scan lies in the site: no copy
            self.dropped += int((~inside).sum())
            pts, keys = pts[inside], keys[inside]
        if len(pts):
            self._pending.append(pts)
        if sum(len(p) for p in self._pending) >= self.compact_at:
            self.compact()
        return keys

    def compact(self) -> None:
        """Sort the pending scans into the buckets."""
        if self._pending:
            self._sort(np.concatenate([self.sorted, *self._pending]))
            self._pending = []

    def cell_counts(self) -> np.ndarray:
        """Points per cell, grid-shaped int64 (pending scans included)."""
        counts = np.diff(self.starts)
        for p in self._pending:
            counts = counts + np.bincount(self._keys(p)[0], minlength=self.n_cells)
        return counts.reshape(self.grid.shape)

    def in_box(self, lo, hi) -> np.ndarray:
        """Every stored point with lo <= p <= hi (NED m), float64 (K, 3)."""
        lo = as_array("lo", lo, (3,))
        hi = as_array("hi", hi, (3,))
        shape = np.array(self.grid.shape)
        ilo = np.clip(self.grid.index(lo)[0], 0, shape - 1)
        ihi = np.clip(self.grid.index(hi)[0], 0, shape - 1)
        _, ny, nz = self.grid.shape
        ii, jj = np.meshgrid(np.arange(ilo[0], ihi[0] + 1), np.arange(ilo[1], ihi[1] + 1),
                             indexing="ij")
        col = (ii.ravel() * ny + jj.ravel()) * nz
        a, b = self.starts[col + ilo[2]], self.starts[col + ihi[2] + 1]
        parts = [self.sorted[s:e] for s, e in zip(a.tolist(), b.tolist(), strict=True) if e > s]
        parts += self._pending
        if not parts:
            return np.zeros((0, 3))
        pts = np.concatenate(parts)
        keep = np.all((pts >= lo) & (pts <= hi), axis=1)
        return pts[keep].astype(np.float64)
