"""The obstacle map shared by the MPC, the corridor generator and the planner.

One map holds:
    points      (M, 3) obstacle points, NED metres (a point cloud, or box surfaces sampled)
    tree        a ``scipy.spatial.cKDTree`` over ``points``: nearest-obstacle queries
                (the MPC's attraction term (4.3), corridor cropping)
    occupied    a boolean voxel grid over the flight volume: a voxel is occupied when a point
                falls in it (or, from a world file, when it lies inside a box)
    distance    float32 Euclidean distance field (``scipy.ndimage.distance_transform_edt``):
                metres from each voxel centre to the nearest occupied voxel centre

The vehicle radius is applied in one place, ``clearance``: what the planner and the
collision checks use is ``distance - radius - half_diagonal``, where half a voxel diagonal
accounts for an obstacle surface lying anywhere in its voxel (conservative, never optimistic).
Outside the grid everything counts as not free.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from guidance.errors import InvalidInputError
from guidance.validate import as_array, positive
from protocol.world import World


@dataclass(frozen=True)
class Grid:
    """A regular voxel grid: voxel (i, j, k) has its centre at origin + (i, j, k + 0.5) * res."""

    origin: np.ndarray  # (3,) NED metres of the grid's min corner
    resolution: float  # metres per voxel edge
    shape: tuple[int, int, int]

    @staticmethod
    def covering(lo: np.ndarray, hi: np.ndarray, resolution: float) -> Grid:
        shape = np.maximum(np.ceil((hi - lo) / resolution - 1e-9).astype(int), 1)
        return Grid(origin=np.asarray(lo, float), resolution=float(resolution), shape=tuple(int(s) for s in shape))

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
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3) if np.size(points) else np.zeros((0, 3))
        pts = as_array("points", pts, (None, 3))
        lo = as_array("bounds_min", bounds_min, (3,))
        hi = as_array("bounds_max", bounds_max, (3,))
        if np.any(hi <= lo):
            raise InvalidInputError(f"bounds: max {hi.tolist()} must exceed min {lo.tolist()} on every axis")
        self.resolution = positive("resolution", resolution)
        radius = float(vehicle_radius)
        if not np.isfinite(radius) or radius < 0:
            raise InvalidInputError(f"vehicle_radius: must be a finite number >= 0, got {vehicle_radius!r}")
        self.vehicle_radius = radius
        self.bounds_min, self.bounds_max = lo, hi
        self.grid = Grid.covering(lo, hi, self.resolution)
        self.points = pts
        self.tree = cKDTree(pts) if len(pts) else None
        occupied = np.zeros(self.grid.shape, dtype=bool) if solid is None else solid.copy()
        if occupied.shape != self.grid.shape:
            raise InvalidInputError(f"solid: expected shape {self.grid.shape}, got {occupied.shape}")
        if len(pts):
            idx = self.grid.index(pts)
            idx = idx[self.grid.inside(idx)]
            occupied[idx[:, 0], idx[:, 1], idx[:, 2]] = True
        self.occupied = occupied
        self.distance = self._distance_field(occupied)

    # ---------------------------------------------------------------- construction
    def _distance_field(self, occupied: np.ndarray) -> np.ndarray:
        if not occupied.any():
            big = float(np.linalg.norm(self.bounds_max - self.bounds_min))
            return np.full(self.grid.shape, big, dtype=np.float32)
        return ndimage.distance_transform_edt(~occupied, sampling=self.resolution).astype(np.float32)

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
        return cls(points, world.bounds.min, world.bounds.max, resolution=resolution,
                   vehicle_radius=vehicle_radius, solid=solid)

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
        p = np.atleast_2d(np.asarray(p, dtype=np.float64))
        u = (p - self.grid.origin) / self.resolution - 0.5
        out = np.full(len(p), -np.inf)
        inside = np.all((p >= self.bounds_min) & (p <= self.bounds_max), axis=1)
        if inside.any():
            out[inside] = ndimage.map_coordinates(self.distance, u[inside].T, order=1, mode="nearest")
        return out

    def clearance(self, p) -> np.ndarray:
        """Conservative free distance for the vehicle's body: > 0 means the sphere is clear."""
        return self.distance_at(p) - self.vehicle_radius - self.grid.half_diagonal

    def is_free(self, p) -> np.ndarray:
        return self.clearance(p) > 0.0


def sample_box_surface(lo, hi, spacing: float) -> np.ndarray:
    """Points on the six faces of the box [lo, hi], at most ``spacing`` apart."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    axes = [np.linspace(lo[a], hi[a], max(int(np.ceil((hi[a] - lo[a]) / spacing)) + 1, 2)) for a in range(3)]
    faces = []
    for a in range(3):
        b, c = [k for k in range(3) if k != a]
        gb, gc = np.meshgrid(axes[b], axes[c], indexing="ij")
        for v in (lo[a], hi[a]):
            f = np.empty((gb.size, 3))
            f[:, a], f[:, b], f[:, c] = v, gb.ravel(), gc.ravel()
            faces.append(f)
    return np.unique(np.concatenate(faces), axis=0)
