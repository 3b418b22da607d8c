"""``LocalWindow``: a dense ``ObstacleMap`` around the vehicle that scrolls as it flies.

    win = LocalWindow(store, bounds, half=(6, 6, 4), resolution=0.1, vehicle_radius=0.25)
    win.place(p)            build the window centred near p (filled from the store)
    win.follow(p) -> bool   re-centre when p is within ``edge`` m of an inner face; True if moved
    win.add_points(scan)    the scan's points inside the window, into the ObstacleMap (its own
                            incremental occupancy and EDT update)

The window is an ordinary ``ObstacleMap`` over [centre - half, centre + half] cut to the site's
``bounds``, so the corridor, the MPC terms and the motion-primitive planner use it unchanged.
Its centre snaps to ``snap`` m steps so the voxels of every window lie on one lattice: the same
point falls in the same voxel whichever window holds it. Its faces on the site's own bounds
never trigger a scroll (there is nothing beyond). A scroll rebuilds the map (one EDT of the
window): the previous window is kept untouched, so a consumer holding it keeps a consistent map
(``version`` counts the windows built). With ``dedup`` (the default) the window keeps the newest
point of each of its voxels, as MapLayers does for the daemon's maps: the occupancy and the
distance field are the same, and a dense cloud (a scan of a near object: thousands of points a
voxel) no longer reaches the KD-tree and the corridor's crop, whose cost grows with the points.
"""

from __future__ import annotations

import numpy as np

from guidance.errors import InvalidInputError
from guidance.obstacle_map import Grid, ObstacleMap
from guidance.scale.store import PointStore
from guidance.validate import as_array


class LocalWindow:
    """A scrolling dense map over a ``PointStore`` (see the module docstring)."""

    def __init__(self, store: PointStore, bounds, *, half=(6.0, 6.0, 4.0),
                 resolution: float = 0.1, vehicle_radius: float = 0.25, edge: float = 2.0,
                 snap: float = 1.0, dedup: bool = True):
        if not isinstance(store, PointStore):
            raise InvalidInputError(f"store: expected a PointStore, got {type(store).__name__}")
        self.store = store
        self.site_lo = as_array("bounds[0]", bounds[0], (3,))
        self.site_hi = as_array("bounds[1]", bounds[1], (3,))
        self.half = as_array("half", half, (3,))
        if np.any(self.half <= 0) or not (resolution > 0) or not (snap > 0):
            raise InvalidInputError(f"half {self.half.tolist()}, resolution {resolution}, snap "
                                    f"{snap}: expected > 0")
        if not 0 <= edge < float(self.half.min()):
            raise InvalidInputError(f"edge: expected 0 <= edge < min(half), got {edge!r}")
        self.resolution, self.vehicle_radius = float(resolution), float(vehicle_radius)
        self.edge, self.snap, self.dedup = float(edge), float(snap), bool(dedup)
        self.omap: ObstacleMap | None = None
        self.centre: np.ndarray | None = None
        self.version = 0

    def box(self, centre) -> tuple[np.ndarray, np.ndarray]:
        """The window's bounds around a (snapped) centre, cut to the site."""
        lo = np.maximum(centre - self.half, self.site_lo)
        hi = np.minimum(centre + self.half, self.site_hi)
        return lo, hi

    def snapped(self, p) -> np.ndarray:
        return self.site_lo + np.round((np.asarray(p, float) - self.site_lo) / self.snap) \
            * self.snap

    def place(self, p) -> ObstacleMap:
        """Build the window around p (NED m) and return its map."""
        p = as_array("p", p, (3,))
        centre = self.snapped(p)
        lo, hi = self.box(centre)
        if np.any(hi - lo < 2 * self.resolution):
            raise InvalidInputError(f"p {p.tolist()}: the window would be empty (site bounds "
                                    f"{self.site_lo.tolist()} .. {self.site_hi.tolist()})")
        points = self.store.in_box(lo, hi)
        if self.dedup:
            points = newest_per_voxel(points, lo, hi, self.resolution)
        self.omap = ObstacleMap(points, lo, hi, resolution=self.resolution,
                                vehicle_radius=self.vehicle_radius)
        self.centre = centre
        self.version += 1
        return self.omap

    def near_edge(self, p, omap: ObstacleMap | None = None) -> bool:
        """True when p is within ``edge`` m of a window face that is not a site face (of
        ``omap``, a window this one built: by default the latest)."""
        omap = omap or self.omap
        if omap is None:
            return True
        p = np.asarray(p, float)
        lo, hi = omap.bounds_min, omap.bounds_max
        low = (p - lo < self.edge) & (lo > self.site_lo + 1e-9)
        high = (hi - p < self.edge) & (hi < self.site_hi - 1e-9)
        return bool(np.any(low | high) or np.any(p < lo) or np.any(p > hi))

    def follow(self, p) -> bool:
        """Re-centre on p when it nears an inner face; True when the window moved."""
        if not self.near_edge(p):
            return False
        self.place(p)
        return True

    def contains(self, p, margin: float = 0.0) -> np.ndarray:
        """Points (K, 3) inside the window's bounds shrunk by margin."""
        p = np.atleast_2d(np.asarray(p, float))
        return np.all((p >= self.omap.bounds_min + margin) & (p <= self.omap.bounds_max - margin),
                      axis=1)

    def add_points(self, points):
        """Put a scan's points that lie in the window into its map; the changed ``VoxelBox``."""
        pts = np.asarray(points, float).reshape(-1, 3)
        return self.omap.add_points(pts[self.contains(pts)])


def newest_per_voxel(points: np.ndarray, lo, hi, resolution: float) -> np.ndarray:
    """The last point (in array order: the store's newest last) of each voxel of the grid over
    [lo, hi] (the faces at hi count as one more layer), in their original order."""
    if len(points) == 0:
        return points
    grid = Grid.covering(np.asarray(lo, float), np.asarray(hi, float), resolution)
    dims = np.array(grid.shape) + 1
    idx = np.clip(grid.index(points), 0, dims - 1)
    keys = (idx[:, 0] * dims[1] + idx[:, 1]) * dims[2] + idx[:, 2]
    _, first_of_reversed = np.unique(keys[::-1], return_index=True)
    return points[np.sort(len(keys) - 1 - first_of_reversed)]
