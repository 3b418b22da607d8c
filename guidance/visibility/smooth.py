"""The detection rate made smooth for an optimiser: blurred, with its value and gradient anywhere.

Symbols
    lambda      the observers' rate field at voxel centres, 1/s (field.rate_field)
    sigma       m, standard deviation of the Gaussian blur (``sigma`` / res voxels per axis)
    lambda_b    G_sigma * lambda, the blurred field, 1/s, on the same voxel centres
    lambda_b(p) its trilinear interpolant between voxel centres (as ``ObstacleMap.distance_at``),
                constant beyond the outer centres (nearest), so
    grad(p)     d lambda_b / dp, 1/(s m): the exact derivative of that interpolant (piecewise
                bilinear in the other two axes, continuous within a cell, zero along an axis
                clamped at the grid's edge)

Why blur: the ball field's shadow edges are a voxel or two wide, so the raw rate's gradient is
zero almost everywhere and huge at edges; a local optimiser (the MPC's exposure term,
guidance/fmpc/tactical.py) needs a slope that reaches a few decimetres into the light.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from common.world import Observer
from guidance.errors import InvalidInputError
from guidance.obstacle_map import Grid, ObstacleMap
from guidance.validate import as_array
from guidance.visibility.detection import DetectionModel
from guidance.visibility.field import observer_key, rate_field


@dataclass(frozen=True)
class SmoothRate:
    """lambda_b on ``grid``'s voxel centres (values (nx, ny, nz) float64, 1/s), blurred by
    ``sigma`` m; ``at(p)`` gives the interpolated value and gradient."""

    grid: Grid
    values: np.ndarray
    sigma: float

    def at(self, p) -> tuple[np.ndarray, np.ndarray]:
        """(lambda_b (N,) 1/s, grad (N, 3) 1/(s m)) at points p (N, 3) NED m."""
        p = as_array("p", p, (None, 3))
        shape = np.array(self.values.shape)
        u = (p - self.grid.origin) / self.grid.resolution - 0.5
        # the cell's low corner, kept one short of the last centre so that i0 + 1 exists
        i0 = np.clip(np.floor(u).astype(np.int64), 0, np.maximum(shape - 2, 0))
        f = u - i0
        inside = (f >= 0.0) & (f <= 1.0)  # outside the outer centres the value is clamped
        f = np.clip(f, 0.0, 1.0)
        i1 = np.minimum(i0 + 1, shape - 1)
        V = self.values
        c = np.empty((2, 2, 2, len(p)))  # corner values
        for a in range(2):
            ia = (i0, i1)[a][:, 0]
            for b in range(2):
                ib = (i0, i1)[b][:, 1]
                for d in range(2):
                    c[a, b, d] = V[ia, ib, (i0, i1)[d][:, 2]]
        fx, fy, fz = f[:, 0], f[:, 1], f[:, 2]
        cz = c[:, :, 0] * (1 - fz) + c[:, :, 1] * fz  # (2, 2, N) along z
        cyz = cz[:, 0] * (1 - fy) + cz[:, 1] * fy  # (2, N)
        value = cyz[0] * (1 - fx) + cyz[1] * fx
        grad = np.empty((len(p), 3))
        grad[:, 0] = cyz[1] - cyz[0]
        cxz = cz[0] * (1 - fx) + cz[1] * fx  # (2, N): x interpolated, y corners
        grad[:, 1] = cxz[1] - cxz[0]
        cxy = (c[0] * (1 - fx) + c[1] * fx)  # (2, 2, N): x interpolated, (y, z) corners
        cxy = cxy[0] * (1 - fy) + cxy[1] * fy  # (2, N): z corners
        grad[:, 2] = cxy[1] - cxy[0]
        grad = np.where(inside, grad, 0.0) / self.grid.resolution
        return value, grad


def smooth_rate(
    omap: ObstacleMap,
    observers: Sequence[Observer],
    model: DetectionModel,
    sigma: float,
) -> SmoothRate:
    """The blurred rate field of ``observers`` on ``omap`` (kept in the map's memo with the
    raw rate field: a sweep + ball per observer, then one Gaussian filter)."""
    s = float(sigma) if isinstance(sigma, (int, float)) else float("nan")
    if not np.isfinite(s) or s < 0.0:
        raise InvalidInputError(f"sigma: must be a finite number of metres >= 0, got {sigma!r}")
    obs = tuple(observers)
    key = ("rate.smooth", tuple(observer_key(ob) for ob in obs), model, omap.vehicle_radius, s)

    def make() -> SmoothRate:
        from scipy import ndimage  # here: a plan without observers never imports it

        lam = rate_field(omap, obs, model)
        if s > 0.0:
            lam = ndimage.gaussian_filter(lam, s / omap.resolution, mode="nearest")
        return SmoothRate(omap.grid, np.ascontiguousarray(lam, np.float64), s)

    return omap.memo(key, make)
