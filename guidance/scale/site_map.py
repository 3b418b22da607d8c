"""``SiteMap``: the global map of a site: every point (``PointStore``) and coarse cells
(``CoarseMap``), the two a ``LocalWindow`` and the coarse route read.

    smap = SiteMap(points, bounds_min, bounds_max, coarse_resolution=1.0, d_cap=8.0)
    smap.merge_scan(points) -> VoxelBox     points appended, coarse cells and distances updated
    smap.free_rate(config)                  the route's (free, rate) cells, kept per config until
                                            the next merge that changed a cell

Memory at the 200 m site (5 million points): 60 MB of float32 points, 10 MB of bucket starts,
6 MB of coarse cells; nothing grows with the volume at 0.1 m.
"""

from __future__ import annotations

import numpy as np

from guidance.obstacle_map import Grid, VoxelBox
from guidance.scale.coarse import CoarseMap
from guidance.scale.route import RouteConfig, cell_rates
from guidance.scale.store import PointStore
from guidance.validate import as_array, positive


class SiteMap:
    """Points + coarse cells over a site's bounds (see the module docstring)."""

    def __init__(self, points, bounds_min, bounds_max, *, coarse_resolution: float = 1.0,
                 d_cap: float = 8.0):
        self.bounds_min = as_array("bounds_min", bounds_min, (3,))
        self.bounds_max = as_array("bounds_max", bounds_max, (3,))
        grid = Grid.covering(self.bounds_min, self.bounds_max,
                             positive("coarse_resolution", coarse_resolution))
        self.store = PointStore(points, grid)
        self.coarse = CoarseMap.from_counts(grid, self.store.cell_counts(), d_cap)
        self.version = 0  # counts merges that changed a coarse cell
        self._rates: dict = {}

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self.bounds_min, self.bounds_max

    @property
    def nbytes(self) -> int:
        return self.store.nbytes + self.coarse.nbytes

    def merge_scan(self, points) -> VoxelBox:
        """A scan (K, 3) NED m into the store and the coarse cells; the coarse cells' box whose
        distances may have fallen (empty when the scan only saw known cells)."""
        box = self.coarse.add_flat(self.store.add(points))
        if not box.is_empty:
            self.version += 1
            self._rates.clear()
        return box

    def free_rate(self, config: RouteConfig) -> tuple[np.ndarray, np.ndarray]:
        if config not in self._rates:
            self._rates = {config: cell_rates(self.coarse, config)}
        return self._rates[config]
