"""``generate_region``: a convex region around the vehicle from the obstacle points.

Thesis chapter 5 (``method="sdp"``): crop and prune (pruning.py), quadratic discrimination
with cuts (discrimination.py, Algorithm 1), centre/scale/samples (ellipsoid.py, Algorithm 2),
tangent and mirrored planes (planes.py, Algorithm 3), then the safety repair and plane
pruning (repair.py). ``method="greedy"`` is the plane-only method (greedy.py).

Both return planes for the vehicle's centre, in NED metres, with every obstacle ball of
``vehicle_radius`` outside and the position strictly inside, closed by the local box
|p - position|_inf <= box_half (cut to the flight volume when ``bounds`` are given).

Departures from the thesis
    The ellipsoid separates the vehicle's extreme points (a sphere of radius
    rho = min(vehicle_radius, half the nearest distance), shrunk near obstacles so the SDP
    stays well conditioned) from the raw obstacle points; its planes are then moved inward by
    the vehicle radius, so the region is for the centre, which the MPC's position state is.
    Repair planes are added where the tangent polytope would still hold an inflated point,
    rows that would cut the vehicle are dropped, and redundant rows are pruned (set cover).
    Rows are unit normals, so b and the soft offset delta (5.47) are metres.
    The thesis solves the SDP on the whole cloud; we crop to the local box (which the
    thesis does not have) and solve on the nearest K points, adding violated points as cuts
    until none is inside (the same ellipsoid; 20-100x faster at 20k points).
    The default method is the plane-only greedy one (not in the thesis), chosen from the
    benchmark: regions of about the same volume (larger in the closed box room) with as
    many planes, 5-10x faster, and no solver that can fail.
    Failures are values (result.py); a discarded region is replaced by the last good one
    (keeper.py), as the thesis's section 5.3 does.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from guidance.corridor import discrimination, greedy
from guidance.corridor.ellipsoid import ellipsoid_from_quadratic, sample_boundary
from guidance.corridor.planes import ellipsoid_planes, soft_rows
from guidance.corridor.pruning import (
    box_planes,
    box_points,
    crop,
    local_box,
    nearest_first,
    vehicle_points,
)
from guidance.corridor.repair import (
    add_separating_planes,
    drop_rows_cutting_vehicle,
    prune_redundant,
)
from guidance.corridor.result import Ellipsoid, Failure, FailureReason, Method, RegionResult
from guidance.errors import InvalidInputError
from guidance.model import F450_VEHICLE
from guidance.validate import as_array

# Chosen from benchmarks/results/corridor.json (see bench_corridor.py and the report).
DEFAULT_METHOD = Method.GREEDY


def _null_timer() -> float:
    return 0.0


def generate_region(
    obstacles,
    position,
    *,
    method: str | Method = DEFAULT_METHOD,
    vehicle_radius: float | None = None,
    box_half: float = 2.0,
    bounds=None,
    delta: float = 0.1,
    n_theta: int = 3,
    n_phi: int = 5,
    k_nearest: int = 64,
    k_cut: int = 32,
    prune: bool = True,
    margin: float = 0.02,
    timer: Callable[[], float] | None = time.perf_counter,
) -> RegionResult:
    """Region around ``position`` (3,) NED metres excluding ``obstacles`` (M, 3) inflated by
    ``vehicle_radius`` metres (default: an ``ObstacleMap``'s own, else the F450 file's collision
    radius). ``obstacles`` may be an ``ObstacleMap`` (its points and radius). ``delta`` (m)
    moves the soft rows in (5.47); ``n_theta``/``n_phi`` are Algorithm 2's angle counts;
    ``bounds`` (lo (3,), hi (3,)), when given, is the flight volume: the local box is cut to it
    shrunk by the radius (a floor that is not an obstacle point, say). ``timer`` is for
    profiling only (None: no timings)."""
    method = _method(method)
    checked = hasattr(obstacles, "points")  # an ObstacleMap's points are finite already
    if checked:
        if vehicle_radius is None:
            vehicle_radius = obstacles.vehicle_radius
        obstacles = obstacles.points
    radius = F450_VEHICLE.collision_radius if vehicle_radius is None else float(vehicle_radius)
    _check_options(radius, box_half, delta, n_theta, n_phi, k_nearest, k_cut, margin)
    clock = timer or _null_timer
    t0 = clock()
    Y_all = np.asarray(obstacles, dtype=np.float64)
    p = np.asarray(position, dtype=np.float64)
    if p.shape != (3,):
        raise InvalidInputError(f"position: expected shape (3,), got {p.shape}")
    if Y_all.size == 0:
        Y_all = np.zeros((0, 3))
    if Y_all.ndim != 2 or Y_all.shape[1] != 3:
        raise InvalidInputError(f"obstacles: expected shape (M, 3), got {Y_all.shape}")
    if bounds is not None:
        bounds = (as_array("bounds[0]", bounds[0], (3,)), as_array("bounds[1]", bounds[1], (3,)))
    base = dict(method=method, position=p.copy(), box_half=float(box_half), vehicle_radius=radius)

    def fail(code: FailureReason, text: str, A=None, b=None, **extra) -> RegionResult:
        A = np.zeros((0, 3)) if A is None else A
        b = np.zeros(0) if b is None else b
        return RegionResult(
            ok=False,
            A=A,
            b=b,
            A_soft=np.zeros((0, 3)),
            b_soft=np.zeros(0),
            reason=Failure(code, text),
            **base,
            **extra,
        )

    if not np.all(np.isfinite(p)):
        return fail(FailureReason.INVALID_INPUT, f"position {p.tolist()} is not finite")
    if not checked and not np.isfinite(np.sum(Y_all)) and not np.all(np.isfinite(Y_all)):
        bad = int(np.sum(~np.all(np.isfinite(Y_all), axis=1)))
        return fail(FailureReason.INVALID_INPUT, f"{bad} obstacle point(s) contain NaN or inf")
    lo, hi = local_box(box_half, p, radius, bounds)
    if np.any(lo >= -1e-6) or np.any(hi <= 1e-6):
        return fail(
            FailureReason.OUTSIDE_BOUNDS,
            f"position {p.tolist()} is not inside the bounds shrunk by the radius {radius} m",
        )
    box_A, box_b = box_planes(lo, hi)
    Y = crop(Y_all, p, lo - radius, hi + radius)  # (3, K) columns, relative to p
    timing = {"crop": clock() - t0}
    if Y.shape[1] == 0:
        return fail(
            FailureReason.EMPTY_CLOUD,
            "no obstacle point can reach the local box; A, b hold the local box "
            "(obstacle-free by construction)",
            box_A,
            box_b + box_A @ p,
            timing=timing,
        )
    near = nearest_first(Y, int(k_nearest))
    d_min = float(np.linalg.norm(Y[:, near[0]]))
    if d_min <= radius:
        return fail(
            FailureReason.OBSTACLE_IN_VEHICLE,
            f"an obstacle point is {d_min:.3f} m from the vehicle, within its radius "
            f"{radius:.3f} m "
            "(a collision or a false positive, thesis 5.3)",
            timing=timing,
            n_points=Y.shape[1],
        )
    if method is Method.SDP:
        out = _sdp_planes(
            Y, near, radius, (lo, hi), d_min, n_theta, n_phi, k_cut, margin, clock, timing
        )
    else:
        out = _greedy_planes(Y, near, radius, box_half, margin, clock, timing)
    if isinstance(out, Failure):
        return fail(out.code, out.text, timing=timing, n_points=Y.shape[1])
    A, b, ellipsoid_rel, n_cuts, n_repair = out
    t = clock()
    A, b = np.vstack([box_A, A]), np.concatenate([box_b, b])
    if prune:
        A, b = prune_redundant(A, b, Y, radius, n_fixed=6)
    timing["prune"] = clock() - t
    # Soft partners (5.45)-(5.47) for the obstacle rows and for box faces cut by the bounds
    # (a floor is an obstacle too); the local box's own faces are not obstacles.
    cut = np.concatenate([hi < box_half - 1e-9, lo > -box_half + 1e-9])
    soft = np.concatenate([np.flatnonzero(cut), np.arange(6, len(b))])
    A_soft, b_soft = soft_rows(A[soft], b[soft], delta)
    world_b, world_b_soft = b + A @ p, b_soft + A_soft @ p
    timing["total"] = clock() - t0
    return RegionResult(
        ok=True,
        A=A,
        b=world_b,
        A_soft=A_soft,
        b_soft=world_b_soft,
        ellipsoid=_to_world(ellipsoid_rel, p),
        timing=timing,
        n_points=Y.shape[1],
        n_cuts=n_cuts,
        n_repair=n_repair,
        **base,
    )


def _sdp_planes(Y, near, radius, box, d_min, n_theta, n_phi, k_cut, margin, clock, timing):
    t = clock()
    rho = min(max(radius, 0.05), 0.5 * d_min)
    sol, n_cuts = discrimination.separate_with_cuts(
        vehicle_points(rho), Y, box_points(box[0] - radius, box[1] + radius), near=near, k_cut=k_cut
    )
    timing["sdp"] = clock() - t
    if not sol.ok:
        return Failure(FailureReason.SOLVER_FAILED, f"{sol.solver}: {sol.status}")
    e = ellipsoid_from_quadratic(sol.P, sol.q, sol.r)
    if isinstance(e, Failure):
        return e
    t = clock()
    A, b = ellipsoid_planes(e, sample_boundary(e, n_theta, n_phi), n_phi)
    A, b = drop_rows_cutting_vehicle(A, b - radius, margin)
    timing["planes"] = clock() - t
    t = clock()
    A, b, n_repair = add_separating_planes(
        A, b, Y, radius, metric=e.shape, centre=e.centre, margin=margin
    )
    timing["repair"] = clock() - t
    return A, b, e, n_cuts, n_repair


def _greedy_planes(Y, near, radius, box_half, margin, clock, timing):
    t = clock()
    A, b, R, a = greedy.greedy_planes(Y, near, radius, box_half, margin)
    timing["planes"] = clock() - t
    shape = (R / a**2) @ R.T
    e = Ellipsoid(P=shape, q=np.zeros(3), r=-1.0, centre=np.zeros(3), k=1.0)
    return A, b, e, 0, 0


def _to_world(e: Ellipsoid, p: np.ndarray) -> Ellipsoid:
    """f_world(x) = f(x - p): same P, q - 2 P p, r - q.p + p.P p."""
    return Ellipsoid(
        P=e.P,
        q=e.q - 2.0 * e.P @ p,
        r=float(e.r - e.q @ p + p @ e.P @ p),
        centre=e.centre + p,
        k=e.k,
    )


def _method(method) -> Method:
    if isinstance(method, Method):
        return method
    try:
        return Method(str(method).lower())
    except ValueError:
        raise InvalidInputError(
            f"method: expected one of {[m.value for m in Method]}, got {method!r}"
        ) from None


def _check_options(radius, box_half, delta, n_theta, n_phi, k_nearest, k_cut, margin) -> None:
    if not np.isfinite(radius) or radius < 0:
        raise InvalidInputError(f"vehicle_radius: must be a finite number >= 0, got {radius!r}")
    if not np.isfinite(box_half) or box_half <= 0:
        raise InvalidInputError(f"box_half: must be a finite number > 0, got {box_half!r}")
    if not np.isfinite(delta) or delta < 0:
        raise InvalidInputError(f"delta: must be a finite number >= 0, got {delta!r}")
    if not np.isfinite(margin) or margin < 0:
        raise InvalidInputError(f"margin: must be a finite number >= 0, got {margin!r}")
    if int(n_theta) < 2 or int(n_phi) < 3:
        raise InvalidInputError(
            f"n_theta, n_phi: need n_theta >= 2 and n_phi >= 3, got {n_theta}, {n_phi}"
        )
    if int(k_nearest) < 1 or int(k_cut) < 1:
        raise InvalidInputError(f"k_nearest, k_cut: must be >= 1, got {k_nearest}, {k_cut}")
