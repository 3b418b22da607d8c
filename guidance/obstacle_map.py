"""The obstacle map shared by the MPC, the corridor generator and the planner.

One map holds:
    points      (M, 3) obstacle points, NED metres (a point cloud, or box surfaces sampled)
    tree        a ``scipy.spatial.cKDTree`` over ``points``: nearest-obstacle queries
                (the MPC's attraction term (4.3), corridor cropping)
    occupied    a boolean voxel grid over the flight volume: a voxel is occupied when a point
                falls in it (or, from a world file, when it lies inside a box)
    distance    float32 Euclidean distance field (``guidance.edt.distance_transform``,
                scipy's EDT bit for bit, without scipy.ndimage's import): metres from each
                voxel centre to the nearest occupied voxel centre

The vehicle radius is applied in one place, ``clearance``: what the planner and the
collision checks use is ``distance - radius - half_diagonal``, where half a voxel diagonal
accounts for an obstacle surface lying anywhere in its voxel (conservative, never optimistic).
Outside the grid everything counts as not free.

Incremental updates (``add_points``, ``remove_points_in_box``) change occupancy and the
distance field only where they can change, and return the changed voxel box (``VoxelBox``)
so a replanner (LPA*) can find its affected edges:

    adding features only lowers distances; the voxels that change form a star-shaped set
    around the new voxels (on the segment from a changed voxel to its nearest new voxel,
    every point changes too), so the EDT to the new voxels alone is recomputed on a padded
    sub-block and the pad grows until no voxel of the block's outer layer could have changed
    (checked with a half-diagonal slack both sides, because the layer is sampled);
    removing features only raises distances, and exactly the voxels whose nearest feature
    (``nearest_index``, kept from the EDT) was removed change; their new distances come from
    an EDT of a padded sub-block, exact where the found distance is no longer than the way
    out of the block, and the pad grows until that holds for all of them.

The KD-tree is rebuilt after an update, lazily: on the first use of ``tree`` (or
``nearest``), so a burst of updates pays for one build (about 50 ms at 100k points).

``version`` counts the changes (every ``add_points`` or ``remove_points_in_box`` that changed
something): a consumer that keeps something derived from the map (``TacticalCost`` holds the
KD-tree) compares the version it built from with the map's and rebuilds when it moved, so a
change made through any path reaches it. ``points`` is read-only for that reason.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from scipy.spatial import cKDTree

from common.world import World
from guidance.edt import distance_transform
from guidance.errors import InvalidInputError
from guidance.validate import as_array, positive
from guidance.voxel_ops import interpolate


@dataclass(frozen=True)
class Grid:
    """A regular voxel grid: voxel (i, j, k) has its centre at origin + (i, j, k + 0.5) * res."""

    origin: np.ndarray  # (3,) NED metres of the grid's min corner
    resolution: float  # metres per voxel edge
    shape: tuple[int, int, int]

    @staticmethod
    def covering(lo: np.ndarray, hi: np.ndarray, resolution: float) -> Grid:
        shape = np.maximum(np.ceil((hi - lo) / resolution - 1e-9).astype(int), 1)
        return Grid(
            origin=np.asarray(lo, float),
            resolution=float(resolution),
            shape=tuple(int(s) for s in shape),
        )

    def index(self, p: np.ndarray) -> np.ndarray:
        """Integer voxel indices of points (K, 3); may be out of range."""
        return np.floor((np.atleast_2d(p) - self.origin) / self.resolution).astype(np.int64)

    def inside(self, idx: np.ndarray) -> np.ndarray:
        return np.all((idx >= 0) & (idx < np.array(self.shape)), axis=1)

    def centres(self, idx: np.ndarray) -> np.ndarray:
        return self.origin + (np.asarray(idx) + 0.5) * self.resolution

    @property
    def half_diagonal(self) -> float:
        return 0.5 * np.sqrt(3.0) * self.resolution


@dataclass(frozen=True)
class VoxelBox:
    """Voxel indices ``lo <= (i, j, k) < hi`` (``hi`` exclusive); empty when any hi <= lo."""

    lo: tuple[int, int, int]
    hi: tuple[int, int, int]

    @staticmethod
    def empty() -> VoxelBox:
        return VoxelBox((0, 0, 0), (0, 0, 0))

    @staticmethod
    def bounding(idx: np.ndarray) -> VoxelBox:
        """Smallest box holding the voxel indices idx (K, 3); empty for K = 0."""
        if len(idx) == 0:
            return VoxelBox.empty()
        return VoxelBox(tuple(int(v) for v in idx.min(0)), tuple(int(v) + 1 for v in idx.max(0)))

    @property
    def is_empty(self) -> bool:
        return any(h <= lo for lo, h in zip(self.lo, self.hi, strict=True))

    def union(self, other: VoxelBox) -> VoxelBox:
        if self.is_empty:
            return other
        if other.is_empty:
            return self
        return VoxelBox(
            tuple(min(a, b) for a, b in zip(self.lo, other.lo, strict=True)),
            tuple(max(a, b) for a, b in zip(self.hi, other.hi, strict=True)),
        )

    @property
    def slices(self) -> tuple[slice, slice, slice]:
        return tuple(slice(lo, h) for lo, h in zip(self.lo, self.hi, strict=True))


class ObstacleMap:
    """Points + KD-tree + voxel occupancy + distance field, with one vehicle radius.

    Build with ``ObstacleMap(points, bounds_min, bounds_max, ...)`` or ``from_world``.
    """

    def __init__(
        self,
        points,
        bounds_min,
        bounds_max,
        *,
        resolution: float = 0.1,
        vehicle_radius: float = 0.25,
        solid: np.ndarray | None = None,
    ) -> None:
        pts = (
            np.asarray(points, dtype=np.float64).reshape(-1, 3)
            if np.size(points)
            else np.zeros((0, 3))
        )
        pts = as_array("points", pts, (None, 3))
        lo = as_array("bounds_min", bounds_min, (3,))
        hi = as_array("bounds_max", bounds_max, (3,))
        if np.any(hi <= lo):
            raise InvalidInputError(
                f"bounds: max {hi.tolist()} must exceed min {lo.tolist()} on every axis"
            )
        self.resolution = positive("resolution", resolution)
        radius = float(vehicle_radius)
        if not np.isfinite(radius) or radius < 0:
            raise InvalidInputError(
                f"vehicle_radius: must be a finite number >= 0, got {vehicle_radius!r}"
            )
        self.vehicle_radius = radius
        self.bounds_min, self.bounds_max = lo, hi
        self.grid = Grid.covering(lo, hi, self.resolution)
        self._points = pts
        self.version = 0
        self._tree = None
        self._tree_stale = True  # built on first use: scipy.spatial costs ~0.2 s to import
        self._solid = (
            np.zeros(self.grid.shape, dtype=bool) if solid is None else np.array(solid, bool)
        )
        if self._solid.shape != self.grid.shape:
            raise InvalidInputError(
                f"solid: expected shape {self.grid.shape}, got {self._solid.shape}"
            )
        occupied = self._solid.copy()
        if len(pts):
            idx = self.grid.index(pts)
            idx = idx[self.grid.inside(idx)]
            occupied[idx[:, 0], idx[:, 1], idx[:, 2]] = True
        self.occupied = occupied
        self.distance, self.nearest_index = self._distance_field(occupied)
        self._memo: dict = {}

    def memo(self, key, make):
        """A value derived from this map (the planner's rate fields, say), computed by
        ``make()`` once and kept until the map changes (``add_points``,
        ``remove_points_in_box``). ``key`` must be hashable and name everything besides the
        map that the value depends on. At most 8 values are kept."""
        if key not in self._memo:
            if len(self._memo) >= 8:
                self._memo.pop(next(iter(self._memo)))
            self._memo[key] = make()
        return self._memo[key]

    @property
    def points(self) -> np.ndarray:
        """(M, 3) obstacle points, NED m (change them through ``add_points`` or
        ``remove_points_in_box``, which count ``version``)."""
        return self._points

    @property
    def solid(self) -> np.ndarray:
        """Voxels occupied whatever the points say (box interiors of a world), a copy."""
        return self._solid.copy()

    @property
    def tree(self) -> cKDTree | None:
        """The KD-tree over ``points`` (None when there are none), rebuilt after updates."""
        if self._tree_stale:
            from scipy.spatial import cKDTree

            self._tree = cKDTree(self.points) if len(self.points) else None
            self._tree_stale = False
        return self._tree

    # ---------------------------------------------------------------- construction
    @property
    def _empty_distance(self) -> float:
        """The distance reported everywhere when nothing is occupied: the grid's diagonal."""
        return float(np.linalg.norm(self.bounds_max - self.bounds_min))

    def _distance_field(self, occupied: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distance field (float32, metres), nearest occupied voxel (3, *shape) int32 (-1: none)."""
        if not occupied.any():
            return (
                np.full(self.grid.shape, self._empty_distance, dtype=np.float32),
                np.full((3, *self.grid.shape), -1, dtype=np.int32),
            )
        d, idx = distance_transform(~occupied, self.resolution)  # scipy's values, nogil
        return d.astype(np.float32), idx.astype(np.int32, copy=False)

    @classmethod
    def from_world(
        cls,
        world: World,
        *,
        resolution: float = 0.1,
        vehicle_radius: float = 0.25,
        surface_spacing: float | None = None,
    ) -> ObstacleMap:
        """Map of a world file: box surfaces sampled as points, box interiors solid.

        ``surface_spacing`` (default: the resolution) is the spacing of the surface samples.
        A walled world (``world.walls``) adds its bounds' faces as obstacles too.
        """
        spacing = positive("surface_spacing", surface_spacing or resolution)
        boxes = list(world.obstacles)
        pts = [sample_box_surface(b.min, b.max, spacing) for b in boxes]
        if world.walls:
            pts.append(sample_box_surface(world.bounds.min, world.bounds.max, spacing))
        points = np.concatenate(pts) if pts else np.zeros((0, 3))
        grid = Grid.covering(world.bounds.min, world.bounds.max, positive("resolution", resolution))
        solid = np.zeros(grid.shape, dtype=bool)
        ii, jj, kk = np.indices(grid.shape)
        centres = grid.centres(np.stack([ii, jj, kk], axis=-1).reshape(-1, 3))
        for box in boxes:
            solid |= box.contains(centres).reshape(grid.shape)
        return cls(
            points,
            world.bounds.min,
            world.bounds.max,
            resolution=resolution,
            vehicle_radius=vehicle_radius,
            solid=solid,
        )

    # ---------------------------------------------------------------- incremental updates
    def add_points(self, points) -> VoxelBox:
        """Add obstacle points (K, 3), NED metres; return the box of voxels whose state changed.

        Occupancy and distances change only near the new voxels (see the module docstring);
        points outside the grid go into the KD-tree only.
        """
        pts = (
            np.asarray(points, dtype=np.float64).reshape(-1, 3)
            if np.size(points)
            else np.zeros((0, 3))
        )
        pts = as_array("points", pts, (None, 3))
        if len(pts) == 0:
            return VoxelBox.empty()
        self._points = np.concatenate([self._points, pts])
        self._tree_stale = True
        self.version += 1  # the points changed even where the voxels did not
        idx = self.grid.index(pts)
        idx = np.unique(idx[self.grid.inside(idx)], axis=0)
        if len(idx):
            idx = idx[~self.occupied[idx[:, 0], idx[:, 1], idx[:, 2]]]
        if len(idx) == 0:
            return VoxelBox.empty()
        self.occupied[idx[:, 0], idx[:, 1], idx[:, 2]] = True
        self._memo.clear()
        return self._lower_distances(idx)

    def remove_points_in_box(self, lo, hi) -> VoxelBox:
        """Remove every obstacle point in [lo, hi] (NED metres) and clear the solid voxels whose
        centres lie there; return the box of voxels whose state changed."""
        lo = as_array("lo", lo, (3,))
        hi = as_array("hi", hi, (3,))
        if np.any(hi < lo):
            raise InvalidInputError(
                f"box: hi {hi.tolist()} must be >= lo {lo.tolist()} on every axis"
            )
        inside_box = np.all((self.points >= lo) & (self.points <= hi), axis=1)
        if inside_box.any():
            self._points = self._points[~inside_box]
            self._tree_stale = True
            self.version += 1
        shape = np.array(self.grid.shape)
        ilo = np.clip(self.grid.index(lo)[0], 0, shape)
        ihi = np.clip(self.grid.index(hi)[0] + 1, 0, shape)
        if np.any(ihi <= ilo):
            return VoxelBox.empty()
        box = VoxelBox(tuple(int(v) for v in ilo), tuple(int(v) for v in ihi))
        sl = box.slices
        ii = np.stack(
            np.meshgrid(*[np.arange(a, b) for a, b in zip(ilo, ihi, strict=True)], indexing="ij"),
            -1,
        )
        centres = self.grid.centres(ii.reshape(-1, 3))
        cleared = np.all((centres >= lo) & (centres <= hi), axis=1).reshape(ii.shape[:3])
        self._solid[sl] &= ~cleared
        occ = self._solid[sl].copy()
        if len(self.points):
            pidx = self.grid.index(self.points)
            pidx = pidx[np.all((pidx >= ilo) & (pidx < ihi), axis=1)] - ilo
            occ[pidx[:, 0], pidx[:, 1], pidx[:, 2]] = True
        removed = self.occupied[sl] & ~occ
        if not removed.any():
            return VoxelBox.empty()
        self.occupied[sl] = occ
        self.version += 1
        self._memo.clear()
        return self._raise_distances(np.argwhere(removed) + ilo)

    def _block(self, lo: np.ndarray, hi: np.ndarray, pad: int) -> tuple[np.ndarray, np.ndarray]:
        shape = np.array(self.grid.shape)
        return np.maximum(lo - pad, 0), np.minimum(hi + pad, shape)

    def _lower_distances(self, new: np.ndarray) -> VoxelBox:
        """New occupied voxels ``new`` (K, 3): lower the distances they reach."""
        lo, hi = new.min(0), new.max(0) + 1
        shape = np.array(self.grid.shape)
        slack = 2.0 * self.grid.half_diagonal
        pad = max(int(np.ceil(1.0 / self.resolution)), 2)
        while True:
            blo, bhi = self._block(lo, hi, pad)
            feature = np.zeros(tuple(bhi - blo), dtype=bool)
            rel = new - blo
            feature[rel[:, 0], rel[:, 1], rel[:, 2]] = True
            d_new, i_new = distance_transform(~feature, self.resolution)
            sl = tuple(slice(a, b) for a, b in zip(blo, bhi, strict=True))
            old = self.distance[sl]
            if np.all(blo == 0) and np.all(bhi == shape):
                break
            if not self._outer_layer_may_change(d_new, old, blo, bhi, slack):
                break
            pad *= 2
        changed = d_new.astype(np.float32) < old
        old[changed] = d_new[changed]
        for a in range(3):
            self.nearest_index[a][sl][changed] = i_new[a][changed] + blo[a]
        return VoxelBox.bounding(np.argwhere(changed) + blo)

    def _outer_layer_may_change(self, d_new, old, blo, bhi, slack: float) -> bool:
        shape = np.array(self.grid.shape)
        for a in range(3):
            for side, at_edge in ((0, blo[a] == 0), (-1, bhi[a] == shape[a])):
                if at_edge:
                    continue
                if np.any(np.take(d_new, side, axis=a) < np.take(old, side, axis=a) + slack):
                    return True
        return False

    def _raise_distances(self, removed: np.ndarray) -> VoxelBox:
        """Voxels ``removed`` (K, 3) are free now: recompute every voxel that pointed at one."""
        was_removed = np.zeros(self.grid.shape, dtype=bool)
        was_removed[removed[:, 0], removed[:, 1], removed[:, 2]] = True
        ni = self.nearest_index
        stale = was_removed[ni[0], ni[1], ni[2]] & (ni[0] >= 0)
        stale_idx = np.argwhere(stale)
        changed_box = VoxelBox.bounding(stale_idx)
        if not self.occupied.any():
            self.distance[stale] = self._empty_distance
            ni[:, stale] = -1
            return changed_box
        lo, hi = stale_idx.min(0), stale_idx.max(0) + 1
        shape = np.array(self.grid.shape)
        pad = max(int(np.ceil(0.5 / self.resolution)), 2)
        while True:
            blo, bhi = self._block(lo, hi, pad)
            sl = tuple(slice(a, b) for a, b in zip(blo, bhi, strict=True))
            occ = self.occupied[sl]
            rel = stale_idx - blo
            whole = bool(np.all(blo == 0) and np.all(bhi == shape))
            if occ.any():
                d_blk, i_blk = distance_transform(~occ, self.resolution)
                d_s = d_blk[rel[:, 0], rel[:, 1], rel[:, 2]]
                if whole or np.all(d_s <= self._way_out(stale_idx, blo, bhi)):
                    break
                need = int(np.ceil(d_s.max() / self.resolution)) + 1
            elif whole:  # unreachable: occupied.any() was checked
                raise AssertionError("no occupied voxel in the whole grid")
            else:
                need = 2 * pad
            pad = max(2 * pad, need)
        self.distance[stale] = d_s
        for a in range(3):
            ni[a][stale] = i_blk[a][rel[:, 0], rel[:, 1], rel[:, 2]] + blo[a]
        return changed_box

    def _way_out(self, idx: np.ndarray, blo: np.ndarray, bhi: np.ndarray) -> np.ndarray:
        """Metres from voxels idx (K, 3) to the nearest voxel outside the block (inf: grid edge)."""
        shape = np.array(self.grid.shape)
        out = np.full(len(idx), np.inf)
        for a in range(3):
            if blo[a] > 0:
                out = np.minimum(out, (idx[:, a] - blo[a] + 1) * self.resolution)
            if bhi[a] < shape[a]:
                out = np.minimum(out, (bhi[a] - idx[:, a]) * self.resolution)
        return out

    # ---------------------------------------------------------------- queries
    def nearest(self, p) -> tuple[np.ndarray, np.ndarray]:
        """Distance (K,) and nearest obstacle point (K, 3) for points p (K, 3) or (3,).

        With no obstacle points the distance is +inf and the point is NaN.
        """
        p = np.atleast_2d(np.asarray(p, dtype=np.float64))
        if self.tree is None:
            return np.full(len(p), np.inf), np.full((len(p), 3), np.nan)
        d, i = self.tree.query(p)
        return d, self.points[i]

    def distance_at(self, p) -> np.ndarray:
        """Distance field at points (K, 3) by trilinear interpolation; -inf outside the grid."""
        return self.field_at(self.distance, p)

    def field_at(self, field: np.ndarray, p) -> np.ndarray:
        """A grid-shaped ``field`` at points (K, 3) by trilinear interpolation between voxel
        centres (as the planner's kernels sample it); -inf outside the grid."""
        p = np.atleast_2d(np.asarray(p, dtype=np.float64))
        u = (p - self.grid.origin) / self.resolution - 0.5
        out = np.full(len(p), -np.inf)
        inside = np.all((p >= self.bounds_min) & (p <= self.bounds_max), axis=1)
        if inside.any():
            out[inside] = interpolate(field, u[inside])
        return out

    def clearance(self, p) -> np.ndarray:
        """Conservative free distance for the vehicle's body: > 0 means the sphere is clear."""
        return self.distance_at(p) - self.vehicle_radius - self.grid.half_diagonal

    def is_free(self, p) -> np.ndarray:
        return self.clearance(p) > 0.0


def sample_box_surface(lo, hi, spacing: float) -> np.ndarray:
    """Points on the six faces of the box [lo, hi], at most ``spacing`` apart."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    axes = [
        np.linspace(lo[a], hi[a], max(int(np.ceil((hi[a] - lo[a]) / spacing)) + 1, 2))
        for a in range(3)
    ]
    faces = []
    for a in range(3):
        b, c = [k for k in range(3) if k != a]
        gb, gc = np.meshgrid(axes[b], axes[c], indexing="ij")
        for v in (lo[a], hi[a]):
            f = np.empty((gb.size, 3))
            f[:, a], f[:, b], f[:, c] = v, gb.ravel(), gc.ravel()
            faces.append(f)
    return np.unique(np.concatenate(faces), axis=0)
