"""The distance the cover potential (6.11) reads: from a wall's sides, not from its top.

Symbols
    occ(i, j, k)   the map's voxel occupancy (ObstacleMap.occupied), k the NED z index
    D(p)           the map's 3D distance field: metres to the nearest occupied voxel (collisions)
    D_s(i, j, k)   side distance: metres from voxel (i, j, k) to the nearest occupied voxel of
                   the SAME z slice k (a 2D EDT per slice), capped at ``cap`` (= the grid's
                   horizontal diagonal + one voxel) where the slice holds none
    h_b            the top band (m, ``CoverCost.top_band``): how far below the vehicle an
                   obstacle's top still covers it
    D_b(i, j, k)   banded distance: metres from voxel (i, j, k) to the nearest occupied voxel of
                   slice k or of the slices up to h_b BELOW it (3D, voxel centre to centre),
                   sqrt(min_{0 <= j <= h_b / res} D_s(., ., k + j)^2 + (j res)^2); a slice that
                   is occupied throughout (a walled world's floor) is left out; h_b = 0: D_s
    F(D_b)         the cover potential (6.11) on it (cost.CoverCost, ``sides_only``)

Why. (6.11) on D rewards being near any obstacle, and the top of a wall is "near" too: a
reward strong enough to take cover past a wall 1.3 m away also planned the L-wall cage's
hidden goal over the 1.5 m leg instead of round it (docs/decisions.md, "Cover weights for
scenes nobody tuned for"). A wall hides a vehicle beside it, not above it: D_s gives a point
above an obstacle's top (or below an overhang, or over the ground) no cover from it.

Properties the planner relies on:
    D_s >= D voxel by voxel (the nearest obstacle in the slice is one of all obstacles), and
    trilinear interpolation has non-negative weights, so D_s(p) >= D(p) at every point: F(D_s)
    <= F(D) and the far term F_max - F(D_s) >= F_max - F(D). Every lower bound of the searched
    cost built from D (heuristic.py's r(c) = rate(D(c) - sqrt3 res)) stays a lower bound:
    the heuristic is admissible unchanged (weaker by the cover above obstacles it still
    counts). Collisions keep using D.
    D_s changes only in the slices of changed voxels, and only where it is below ``cap``
    (the LPA* map update diffs it as it diffs D: lpastar_update.update_map).

Why the band (issue 14, held-out scenes). "In cover" as the study counts it is 3D nearness
within 1 m, and a low box's top just below the vehicle is that: on the generated clutter floors
the shortest path earns 2.4-2.7 s of its cover above box tops (0.2-0.8 s beside them), which
D_s does not reward, so the cover plan could have less than the shortest path. A top up to h_b
below counts as the 3D distance to it; nothing above the vehicle counts (a lintel or ceiling
hides nothing from the ground), nor anything deeper than h_b (a wall the plan would have to
climb to use). h_b below the lowest clearance over a top (vehicle radius + a voxel's half
diagonal, 0.34 m for the 0.25 m vehicle) never rewards flying over a wall; h_b above it does,
by the 3D distance to the top: with the cage's wall 0.5 m below a plan that crosses it,
the behind goal's crossing is in cover, the hidden goal's round way still shorter.
D_s >= D_b >= D voxel by voxel (nearest among fewer obstacles), so the heuristic's bound holds
for D_b as for D_s.

The altitude band is one voxel: between slice centres the trilinear interpolant blends a
slice beside a wall's top with the free slice above it over one voxel (0.1 m).
Computed off the tick, once per map (ObstacleMap.memo: kept until the map changes), in a
numba kernel that releases the GIL (guidance/edt.py: scipy's per-slice values, bit for bit).
"""

from __future__ import annotations

import numpy as np

from guidance.edt import slice_distance_transform
from guidance.obstacle_map import ObstacleMap


def side_cap(omap: ObstacleMap) -> float:
    """The side distance reported where a slice holds no obstacle (m): more than any distance
    within a slice."""
    span = omap.bounds_max[:2] - omap.bounds_min[:2]
    return float(np.linalg.norm(span)) + omap.resolution


def side_distance(omap: ObstacleMap) -> np.ndarray:
    """D_s of the module docstring, float64, grid-shaped; computed once per map."""
    return omap.memo(("cover_field.side_distance",), lambda: _side_distance(omap))


def _side_distance(omap: ObstacleMap) -> np.ndarray:
    out = slice_distance_transform(~omap.occupied, omap.resolution)  # scipy's 2D values
    out[out < 0.0] = side_cap(omap)  # the slices with no obstacle
    return out


def cover_distance(omap: ObstacleMap, top_band: float = 0.0) -> np.ndarray:
    """D_b of the module docstring for h_b = ``top_band`` m (0: D_s itself, the same array);
    computed once per map and band."""
    nb = int(round(float(top_band) / omap.resolution))
    if nb <= 0:
        return side_distance(omap)
    return omap.memo(("cover_field.cover_distance", nb), lambda: _banded(omap, nb))


def _banded(omap: ObstacleMap, nb: int) -> np.ndarray:
    ds2 = side_distance(omap) ** 2
    floor = omap.occupied.all(axis=(0, 1))  # slices occupied throughout: not cover
    out = ds2.copy()
    nz, res = ds2.shape[2], omap.resolution
    for j in range(1, min(nb, nz - 1) + 1):  # slice k + j lies j voxels below k (NED z down)
        below = ds2[:, :, j:]
        if floor[j:].any():
            below = below.copy()
            below[:, :, floor[j:]] = np.inf
        np.minimum(out[:, :, :nz - j], below + (j * res) ** 2, out=out[:, :, :nz - j])
    return np.sqrt(out)


def cover_distance_at(omap: ObstacleMap, p, top_band: float = 0.0) -> np.ndarray:
    """D_b at points (K, 3) by trilinear interpolation, as the planner's kernel samples it."""
    return omap.field_at(cover_distance(omap, top_band), p)


def side_distance_at(omap: ObstacleMap, p) -> np.ndarray:
    """D_s at points (K, 3) by trilinear interpolation, as the planner's kernel samples it
    (and as ObstacleMap.distance_at samples D); -inf outside the grid."""
    return omap.field_at(side_distance(omap), p)
