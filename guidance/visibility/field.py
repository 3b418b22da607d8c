"""Visibility fields of observers on an ``ObstacleMap``'s voxel grid, and sampling them.

Contents:
    raw_field(omap, ob)             sweep (sweep.py), its shadow edges re-cast exactly: every
                                    free voxel the sweep leaves in EDGE_BAND gets the exact
                                    traversal's answer (exact.refine_bits), the rest the
                                    sweep's "seen" (V >= SEEN): float32 0 / 1
    ball_field(omap, ob)            raw_field then ball (ball.py, the map's vehicle
                                    radius), on the bits between them: float32 (nx, ny, nz)
                                    of 0 / 1
    visibility_field(omap, ob)      ball_field, kept in the map's memo until the map changes
    exact_field(omap, ob)           the oracle: Amanatides-Woo per voxel centre, from the
                                    observer's true position, no ball (exact.py)
    Visibility.at(p)                (K, N) trilinear samples of each observer's field at p
    Visibility.rate_field(model)    lambda at every voxel centre (1/s), the per-voxel cost a
                                    planner can sample
    rate_field(omap, obs, model)    the same, float64 and kept in the map's memo (the planner's
                                    exposure cost samples it)
    disagreement(a, b, free)        fraction of free voxels where "seen" (>= SEEN) differs
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from common.world import Observer
from guidance.errors import InvalidInputError
from guidance.obstacle_map import Grid, ObstacleMap
from guidance.validate import as_array
from guidance.visibility.ball import ball_of_bits, unpack_bits
from guidance.visibility.detection import SEEN, DetectionModel
from guidance.visibility.exact import exact_visibility, refine_bits
from guidance.visibility.sweep import sweep_visibility


def observer_voxel(grid: Grid, observer: Observer) -> tuple[int, int, int]:
    """The voxel holding the observer; an observer outside the grid is refused."""
    idx = grid.index(observer.position)
    if not grid.inside(idx)[0]:
        raise InvalidInputError(
            f"observer {observer.name or ''} at {observer.position.tolist()} lies outside the "
            f"map grid (origin {grid.origin.tolist()}, shape {list(grid.shape)}): the sweep "
            "needs the observer's voxel"
        )
    return tuple(int(v) for v in idx[0])


# The sweep's values strictly inside this band are re-cast exactly: the first-order scheme
# smears shadow edges with distance (docs/decisions.md "Exact shadow edges").
EDGE_BAND = (0.3, 0.7)


def _sweep(omap: ObstacleMap, observer: Observer) -> tuple[np.ndarray, np.ndarray]:
    """(u, V): the observer's eye in voxel units and the sweep's soft field from it."""
    observer_voxel(omap.grid, observer)
    u = (observer.position - omap.grid.origin) / omap.resolution
    return u, sweep_visibility(~omap.occupied, u[0], u[1], u[2])


def _seen_bits(omap: ObstacleMap, observer: Observer, band) -> np.ndarray:
    """raw_field's "seen" set as ball.py's bits."""
    u, V = _sweep(omap, observer)
    # 0 / 1 outside the band too: the sweep's tails far into shadow and light are its
    # smearing, not partial sight
    lo, hi, scale = float(band[0]), float(band[1]), 1.0 / omap.resolution
    return refine_bits(V, omap.occupied, omap.distance, scale, *u, lo, hi, np.float32(SEEN))[0]


def raw_field(omap: ObstacleMap, observer: Observer, band=EDGE_BAND) -> np.ndarray:
    """Line of sight of the vehicle's centre (no ball), float32: 1 seen, 0 hidden, by the
    sweep's level set SEEN, the voxels it leaves in ``band`` (lo, hi) re-cast exactly;
    ``band=None``: the sweep alone, soft (in [0, 1])."""
    if band is None:
        return _sweep(omap, observer)[1]
    return unpack_bits(_seen_bits(omap, observer, band), omap.grid.shape[2])


def ball_field(omap: ObstacleMap, observer: Observer) -> np.ndarray:
    """Line of sight to the vehicle's whole ball (radius ``omap.vehicle_radius``), float32
    0 / 1: ``ball_visibility(raw_field(omap, observer), ...)`` without unpacking between."""
    bits = _seen_bits(omap, observer, EDGE_BAND)
    return ball_of_bits(bits, omap.grid.shape[2], omap.vehicle_radius, omap.resolution)


def visibility_field(omap: ObstacleMap, observer: Observer) -> np.ndarray:
    """ball_field, kept in the map's memo until the map changes (about 3-4 ms on the L-wall
    cage: docs/decisions.md "Visibility field with margin")."""
    key = ("visibility", tuple(observer.position.tolist()), omap.vehicle_radius)
    return omap.memo(key, lambda: ball_field(omap, observer))


def exact_field(omap: ObstacleMap, observer: Observer) -> np.ndarray:
    """1 where a voxel centre is in exact line of sight of the observer, else 0 (float32)."""
    u = (observer.position - omap.grid.origin) / omap.resolution
    return exact_visibility(omap.occupied, u[0], u[1], u[2])


def disagreement(a: np.ndarray, b: np.ndarray, free: np.ndarray) -> float:
    """Fraction of free voxels where a and b disagree on "seen" (value >= SEEN)."""
    return float((((a >= SEEN) != (b >= SEEN)) & free).sum() / max(int(free.sum()), 1))


@dataclass(frozen=True)
class Visibility:
    """Each observer's field on one grid: fields (K, nx, ny, nz) float32, 0 / 1 at voxel
    centres (``at`` interpolates between them)."""

    grid: Grid
    observers: tuple[Observer, ...]
    fields: np.ndarray

    @staticmethod
    def of(omap: ObstacleMap, observers: Sequence[Observer]) -> Visibility:
        obs = tuple(observers)
        for ob in obs:
            if not isinstance(ob, Observer):
                raise InvalidInputError(f"observers: expected Observer instances, got {ob!r}")
        fields = (
            np.stack([visibility_field(omap, ob) for ob in obs])
            if obs
            else np.zeros((0, *omap.grid.shape), np.float32)
        )
        return Visibility(omap.grid, obs, fields)

    def at(self, p) -> np.ndarray:
        """(K, N) line of sight at points p (N, 3), NED m: trilinear between voxel centres
        (as ``ObstacleMap.distance_at``), nearest voxel beyond the grid's outer centres."""
        from scipy import ndimage  # here: a plan without observers never imports it

        p = as_array("p", p, (None, 3))
        u = ((p - self.grid.origin) / self.grid.resolution - 0.5).T
        out = np.empty((len(self.observers), len(p)))
        for k in range(len(self.observers)):
            out[k] = ndimage.map_coordinates(self.fields[k], u, order=1, mode="nearest")
        return np.clip(out, 0.0, 1.0)

    def rate_field(self, model: DetectionModel) -> np.ndarray:
        """lambda (1/s) at every voxel centre, float64 (nx, ny, nz)."""
        idx = np.indices(self.grid.shape).reshape(3, -1).T
        centres = self.grid.centres(idx)
        v = self.fields.reshape(len(self.observers), -1).astype(float)
        return model.rate(self.observers, centres, v).reshape(self.grid.shape)


def observer_key(ob: Observer) -> tuple:
    """Everything that shapes an observer's rate, hashable (a memo key)."""
    if not isinstance(ob, Observer):
        raise InvalidInputError(f"observers: expected Observer instances, got {ob!r}")
    fov = None if ob.fov_direction is None else (*ob.fov_direction.tolist(), ob.fov_half_angle)
    return (tuple(ob.position.tolist()), ob.range, fov, ob.weight)


def rate_field(
    omap: ObstacleMap, observers: Sequence[Observer], model: DetectionModel
) -> np.ndarray:
    """``Visibility.of(omap, observers).rate_field(model)``, float64 C-contiguous, kept in the
    map's memo until the map changes (the planner asks for it on every new graph)."""
    obs = tuple(observers)
    key = ("rate", tuple(observer_key(ob) for ob in obs), model, omap.vehicle_radius)
    return omap.memo(
        key,
        lambda: np.ascontiguousarray(Visibility.of(omap, obs).rate_field(model), np.float64),
    )
