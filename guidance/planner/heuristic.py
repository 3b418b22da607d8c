"""Heuristics of the planner: a straight-line time bound and an obstacle-aware cost-to-go field.

Symbols
    rate(d)   the searched cost per second at distance d is rho_T' + rho_c (F_max - F(d)) (cost.py);
              rate_min = rate(d_min), d_min = vehicle radius + half a voxel diagonal, the least
              distance of any collision-free sample
    W(c)      cost-to-goal field: 26-connected Dijkstra over traversable voxels from every voxel
              within tol + half a voxel diagonal of the goal, a step a -> b costing
              |b - a| min(r(a), r(b)) / v_max with r(c) = rate(max(D(c) - sqrt3 res, d_min)) and
              D the map's distance field (computed once per goal)
    ratio     the most a 26-connected (chamfer) path can exceed the straight line: the max over
              directions of (d1 - d2) + sqrt2 (d2 - d3) + sqrt3 d3 with d sorted (~1.0824)
    slack     sqrt(3) res rate_max / v_max: the start's voxel centre and the goal's seeds sit up
              to half a voxel diagonal each from the true points
    h(p)      EUCLIDEAN: rate_min (|p - goal| - tol) / v_max  (MPL's straight-line time bound)
              OBSTACLE_AWARE: max(that, (W(p) - slack) / ratio)
    lam_low   with the exposure cost (w_seen > 0 and observers): r(c) also holds
              w_seen lam_low(c), lam_low(c) the least of the rate field over the cube of
              voxels within reach + 1 of c (reach = ceil(v_max tau / (2 (I - 1)) / res): every
              flown point lies within half a sample spacing of a cover sample, whose trilinear
              stencil lies within one voxel of it). The exposure makes rate_max large near an
              observer, so the slack is then split by its ends: the start's half diagonal at
              its own cell's rate, folded into the field (W(c) - hd r(c), hd = sqrt(3) res / 2),
              the goal's at the most any seed cell costs (``slack`` = hd max over seeds of r)
    W_x(c)    with the exposure cost also: the same Dijkstra over the excess rate r(c) -
              rate_min (``excess``, its slack split alike: ``excess_slack``); the time a path
              spends, priced at rate_min, is left to the effort tables' bound (effort.py),
              which the kernel adds: h = max(h above, (W_x - excess_slack) / ratio + D)
    cell_rate with the exposure cost on the ACC lattice (``lattice``): r(c) / v_max at no gap
              (a sample's own cell), per map voxel (not coarsened: ``cell_res``; float32
              rounded down), for the lattice term (relaxed_lattice.py), which then takes
              W_x's place and W's: h = max(rate_min straight line, D, L). W is then
              0 on the goal's component and inf off it (the reachability test): dropping
              it left every plan of the five threat scenes as it was (cost, T, seen to the
              last digit) for 0-9 % more expansions, and saves its Dijkstra (~10 ms of the
              build; docs/decisions.md, "second pass (plantime2 branch)")
    D_s floor with the exposure cost and sides_only: the cover term reads the side distance
              D_s >= D, or the banded D_b >= D with a top band (cover_field.py: whichever
              the lattice reads), so d_low(c) also takes the least of it within the
              same reach as lam_low; both minima skip voxels no sample's stencil can hold
              (not ``traversable``: a sample has D > d_min, so its stencil voxels have D >
              d_min - sqrt3 res), where the rate field is 0 inside walls

Why it is a lower bound. |v| <= v_max, so a path of length L takes at least L / v_max seconds;
a second spent at distance d costs at least rate(d). A point q the vehicle may occupy has
interpolated distance > r + hd, and every stencil value is within sqrt(3) res of its own
voxel's (the field is 1-Lipschitz), so that voxel has D > r - hd ("traversable": a superset of
every voxel a flyable path visits) and q's distance is >= D(c) - sqrt3 res (so r(c) bounds the
rate there from below). W over traversable voxels is thus a relaxation, and the chamfer metric
exceeds the Euclidean one by at most ``ratio``. (A path grazing voxel corners can visit a
zig-zag of voxels; that the shortest traversable chain stays within ratio * L + slack is the
approximation here. tests/guidance/test_planner_heuristic.py checks h against the true
cost-to-go on sampled lattice nodes.) Departure from MPL: its heuristics ignore obstacles and
the potential; with the cover cost the plain bound (rate_min, ~1/5 of the rate in the open)
leaves A* exploring most of the room, which this field avoids.

Exposure. The searched exposure sum_i w_i lambda(p_i) weighs each cover sample by the time of
the stretch of path nearest to it (trapezoid weights), every point of which lies within half
a sample spacing of the sample; the sample's interpolated rate is a convex combination of its
stencil's voxels, so lam_low at the voxel of any point of the stretch bounds it from below:
the exposure a flight pays is at least int w_seen lam_low(c(t)) dt, and the Dijkstra over
r(c) relaxes that as it does the time and cover terms.

Excess and effort. The searched cost is J_q + int rate dt = (J_q + rate_min T) + int (rate -
rate_min) dt; the first bracket is bounded by the effort tables' D (effort.py), the second, as
above, by the field of the excess rate, W_x: so (W_x - excess_slack) / ratio + D is a lower
bound too, and the kernel takes the larger of it and the field's h.

The obstacle-aware h is admissible but not exactly consistent (voxel quantisation lets it
drop by a little more than an edge costs); the A* here re-opens nodes, so it stays optimal.
LPA* is exact with the Euclidean h (consistent), see lpastar.py.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np

from guidance.errors import InvalidInputError
from guidance.obstacle_map import ObstacleMap
from guidance.planner.cost import CoverCost
from guidance.planner.cover_field import cover_distance
from guidance.planner.grid_dijkstra import grid_dijkstra
from guidance.planner.relaxed_lattice import finite_min
from guidance.visibility import DetectionModel, Observer, rate_field
from guidance.visibility.field import observer_key
from guidance.voxel_ops import label26


class HeuristicKind(Enum):
    EUCLIDEAN = "euclidean"  # straight-line time bound (MPL's default)
    OBSTACLE_AWARE = "obstacle_aware"  # distance-to-goal field around obstacles


def _chamfer_ratio() -> float:
    u = np.linspace(0.0, np.pi / 2, 181)
    th, ph = np.meshgrid(u, u, indexing="ij")
    d = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], axis=-1)
    d = -np.sort(-np.abs(d.reshape(-1, 3)), axis=1)
    cham = (d[:, 0] - d[:, 1]) + np.sqrt(2) * (d[:, 1] - d[:, 2]) + np.sqrt(3) * d[:, 2]
    return float(cham.max()) + 1e-3  # + margin for the sampling of directions


CHAMFER_RATIO = _chamfer_ratio()


@dataclass(frozen=True)
class GoalRegion:
    """Goal test: |p - p_goal| <= tol_p (m), |v| <= tol_v (m/s), |a| <= tol_a (m/s^2)."""

    p: np.ndarray
    tol_p: float = 0.3
    tol_v: float = 0.1
    tol_a: float = 0.1

    def contains(self, p, v, a) -> bool:
        return bool(
            np.linalg.norm(p - self.p) <= self.tol_p
            and np.linalg.norm(v) <= self.tol_v
            and np.linalg.norm(a) <= self.tol_a
        )


@dataclass(frozen=True)
class Heuristic:
    """What the kernel needs to evaluate h at any point (see the module docstring)."""

    kind: HeuristicKind
    field: np.ndarray  # (nx, ny, nz) cost-to-goal W; (1, 1, 1) zeros for EUCLIDEAN
    goal: np.ndarray
    tol: float
    rate: float  # rate_min, cost per s
    v_max: float
    slack: float  # cost units
    ratio: float
    origin: np.ndarray
    resolution: float  # m, the field's voxel size (coarsen x the map's)
    excess: np.ndarray | None = None  # W_x (module docstring), with the exposure cost only
    excess_slack: float = 0.0
    cell_rate: np.ndarray | None = None  # r(c) / v_max per map voxel (float32, rounded down),
    # with the lattice term
    cell_res: float = 0.0  # m, its voxel size (the map's)
    cell_rate_min: float = -1.0  # the least finite cell_rate (0 when none; -1: not known)

    def value(self, p) -> np.ndarray:
        """h at points p (K, 3), cost units; inf where the field shows no path. The field's h
        only: the effort tables' bound needs the lattice keys (LatticeGraph.h has both)."""
        p = np.atleast_2d(np.asarray(p, float))
        h = (
            self.rate
            * np.maximum(np.linalg.norm(p - self.goal, axis=1) - self.tol, 0.0)
            / self.v_max
        )
        if self.kind is HeuristicKind.OBSTACLE_AWARE:
            idx = np.floor((p - self.origin) / self.resolution).astype(np.int64)
            idx = np.clip(idx, 0, np.array(self.field.shape) - 1)
            W = self.field[idx[:, 0], idx[:, 1], idx[:, 2]]
            h = np.maximum(h, (W - self.slack) / self.ratio)
        return h

    def reachable(self, p) -> bool:
        """False when the relaxed voxel graph already shows no path from p to the goal."""
        return bool(np.all(np.isfinite(self.value(p))))


def traversable(omap: ObstacleMap) -> np.ndarray:
    """Voxels a flyable path may visit (distance > r - half diagonal), a relaxation of free."""
    return omap.distance > omap.vehicle_radius - omap.grid.half_diagonal - 1e-6


def _coarsen(a: np.ndarray, c: int, fill, reduce) -> np.ndarray:
    """Blocks of c^3 voxels reduced to one (``reduce`` = np.any / np.min); edges padded."""
    pad = [(0, (-n) % c) for n in a.shape]
    a = np.pad(a, pad, constant_values=fill)
    nx, ny, nz = (n // c for n in a.shape)
    return reduce(a.reshape(nx, c, ny, c, nz, c), axis=(1, 3, 5))


def exposure_floor(rate: np.ndarray, gap: float, stencil: np.ndarray | None = None) -> np.ndarray:
    """lam_low: per voxel, the least rate within ceil(gap) + 1 voxels in every axis (module
    docstring); ``gap`` in voxels. ``stencil``: the voxels a cover sample's stencil can hold
    (``traversable``: a sample has D > d_min, so every voxel of its stencil has D > d_min -
    sqrt3 res = r - hd); the rest are left out of the minimum (inside a wall the rate is 0,
    which made every voxel within reach of a wall look unseen)."""
    from scipy import ndimage  # with observers only (the plan without: no scipy.ndimage)

    size = 2 * (int(np.ceil(gap - 1e-9)) + 1) + 1
    if stencil is not None:
        rate = np.where(stencil, rate, np.inf)
    return ndimage.minimum_filter(rate, size=size, mode="nearest")


def _labels(trav: np.ndarray) -> np.ndarray:
    """26-connected components of the traversable voxels (0 outside them)."""
    return label26(trav)


def build_heuristic(
    omap: ObstacleMap,
    goal: GoalRegion,
    kind: HeuristicKind,
    cost: CoverCost,
    v_max: float,
    region: np.ndarray | None = None,
    coarsen: int = 2,
    observers: tuple[Observer, ...] = (),
    detection: DetectionModel | None = None,
    sample_gap: float = 0.0,
    lattice: bool = False,
) -> Heuristic:
    """The heuristic for one goal: computes the cost-to-goal field when obstacle-aware.

    ``region``: optional grid-shaped bool mask the search is confined to (a refinement tube).
    ``coarsen``: the field is solved on blocks of coarsen^3 map voxels (8x fewer voxels at 2):
    a block is traversable when any of its voxels is and costs the least of their rates, so
    it stays a relaxation; the slack grows with the block size.
    ``observers``, ``detection``: with cost.w_seen > 0, the exposure's lower bound joins the
    field (lam_low, module docstring); ``sample_gap`` (m): the most a flown point lies from
    the nearest cover sample (plan.make_graph: v_max tau / (2 (I - 1))).
    ``lattice``: with the exposure cost, keep the cell rates for the lattice term
    (``cell_rate``, relaxed_lattice.py; ACC) instead of building W's Dijkstra and the excess
    field W_x (``field`` is then 0 on the goal's component, inf off it).
    """
    res = omap.resolution
    g = omap.grid
    c = int(coarsen)
    if c < 1:
        raise InvalidInputError(f"coarsen: expected an integer >= 1, got {coarsen!r}")
    d_min = omap.vehicle_radius + g.half_diagonal
    rate_min = cost.far_rate_floor(d_min)
    rate_max = cost.rho_time + cost.rho_c * cost.f_max
    sight = cost.w_seen > 0.0 and len(observers) > 0 and kind is HeuristicKind.OBSTACLE_AWARE
    res_h = res * c if kind is HeuristicKind.OBSTACLE_AWARE else res
    slack = np.sqrt(3) * res_h * rate_max / v_max
    excess, excess_slack, cell_rate, cell_res, cell_min = None, 0.0, None, 0.0, -1.0
    if kind is HeuristicKind.OBSTACLE_AWARE:
        trav = traversable(omap) if region is None else traversable(omap) & region
        lo = np.maximum(g.index(goal.p - goal.tol_p - res)[0], 0)
        hi = np.minimum(g.index(goal.p + goal.tol_p + res)[0] + 1, np.array(g.shape))
        axes = [np.arange(a, b) for a, b in zip(lo, hi, strict=True)]
        ii, jj, kk = np.meshgrid(*axes, indexing="ij")
        cand = np.stack([ii.ravel(), jj.ravel(), kk.ravel()], axis=1)
        near = np.linalg.norm(g.centres(cand) - goal.p, axis=1) <= goal.tol_p + g.half_diagonal
        sources = cand[near]
        sources = sources[trav[sources[:, 0], sources[:, 1], sources[:, 2]]]
        # keep only the voxels connected to the goal (26-connected, on the fine grid) so that
        # coarse blocks cannot join regions a thin wall separates. What depends on the map
        # alone is kept with it (ObstacleMap.memo): a new goal on a known map pays only for
        # its Dijkstra.
        cacheable = region is None
        labels = _memo(omap, ("labels",), lambda: _labels(trav)) if cacheable else _labels(trav)
        keep = np.unique(labels[sources[:, 0], sources[:, 1], sources[:, 2]])
        keep = tuple(int(k) for k in keep[keep > 0])

        det = DetectionModel() if detection is None else detection

        obs_key = tuple(observer_key(o) for o in observers)

        def floor(key, make):  # the minimum filters: per map, shared by every cost (_memo)
            return _memo(omap, key, make) if cacheable else make()

        def fine(gap):  # per map voxel: the goal's component and r(c) / v_max on it
            t = trav & np.isin(labels, keep)
            d_low = np.maximum(omap.distance.astype(np.float64) - np.sqrt(3) * res, d_min)
            stencil = traversable(omap)
            if sight and cost.sides_only and cost.rho_c > 0.0:  # D_s >= its floor (docstring)
                d_low = np.maximum(d_low, floor(
                    ("cover_floor", cost.top_band, float(gap)),
                    lambda: exposure_floor(cover_distance(omap, cost.top_band), gap / res,
                                           stencil)))
            rate = cost.rho_time + cost.rho_c * (cost.f_max - cost.potential(d_low))
            if sight:
                rate = rate + cost.w_seen * floor(
                    ("rate_floor", obs_key, det, float(gap)),
                    lambda: exposure_floor(rate_field(omap, observers, det), gap / res, stencil))
            return t, np.where(t, rate / v_max, np.inf)

        def memo(kind, gap, make):
            sight_key = (obs_key, det, float(gap)) if sight else None
            key = (kind, cost, float(v_max), c, keep, sight_key)
            return _memo(omap, key, make) if cacheable else make()

        def blocks(gap):
            def make():
                t, rate = (memo("fine", gap, lambda: fine(gap)) if sight and lattice
                           else fine(gap))
                return _coarsen(t, c, False, np.any), _coarsen(rate, c, np.inf, np.min)
            return memo("coarse", gap, make)

        # L reads the samples' own cells: no gap to bridge (relaxed_lattice.py)
        trav_c, rate_c = blocks(0.0 if sight and lattice else sample_gap)
        src_c = np.unique(sources // c, axis=0).astype(np.int64)
        if sight and lattice and len(src_c):  # L replaces W and W_x + D (relaxed_lattice.py)
            # the field keeps only what W told apart: inf off the goal's component (W is
            # finite exactly on trav_c: every kept voxel's block joins the goal's blocks).
            # L reads the map's own voxels, not the blocks: a tighter L (docs/decisions.md,
            # "third pass (plantime3 branch)")
            field = np.where(trav_c, 0.0, np.inf)
            def cells():  # and their least rate: the kernel's scan, once per map (~0.3 ms)
                r = _below32(memo("fine", 0.0, lambda: fine(0.0))[1])
                return r, float(finite_min(r))

            cell_rate, cell_min = memo("cell32", 0.0, cells)
            cell_res = res
        elif len(src_c):
            field = grid_dijkstra(trav_c, src_c, res_h, rate_c)
        else:
            field = np.full(trav_c.shape, np.inf)
        if sight and len(src_c) and not lattice:  # the slack by its ends (docstring, lam_low)
            field, slack = _split_slack(field, rate_c, src_c, res_h)
            rate_x = np.maximum(rate_c - rate_min / v_max, 0.0)  # r(c) >= rate(d_min)
            excess, excess_slack = _split_slack(
                grid_dijkstra(trav_c, src_c, res_h, rate_x), rate_x, src_c, res_h)
    else:
        field = np.zeros((1, 1, 1))
    return Heuristic(
        kind=kind,
        field=field,
        goal=np.asarray(goal.p, float),
        tol=float(goal.tol_p),
        rate=float(rate_min),
        v_max=float(v_max),
        slack=slack,
        ratio=CHAMFER_RATIO,
        origin=g.origin,
        resolution=res_h,
        excess=excess,
        excess_slack=excess_slack,
        cell_rate=cell_rate,
        cell_res=cell_res,
        cell_rate_min=cell_min,
    )


MEMO_SIZE = 24  # values of this module kept per map (_memo)


def _memo(omap: ObstacleMap, key, make):
    """``make()`` kept with the map under ``key``: this module's values (labels, the minimum
    filters, the coarse rates per cost) live in one ObstacleMap.memo entry of their own, at
    most MEMO_SIZE of them, dropped with the map. Why: as separate entries they and the
    visibility layers passed ObstacleMap.memo's 8 when the cover modes alternate (the
    benchmark's five modes: 12), and each plan rebuilt its filters and rate field."""
    store = omap.memo(("heuristic",), dict)
    if key not in store:
        if len(store) >= MEMO_SIZE:
            store.pop(next(iter(store)))
        store[key] = make()
    return store[key]


def _below32(a: np.ndarray) -> np.ndarray:
    """``a`` in float32, each value rounded down (a lower bound stays one): half the bytes
    for the lattice term's look-ups (docs/decisions.md, "third pass")."""
    b = a.astype(np.float32)
    up = b > a
    b[up] = np.nextafter(b[up], np.float32(-np.inf))
    return b


def _split_slack(field: np.ndarray, rate_c: np.ndarray, src_c: np.ndarray, res_h: float):
    """(field less the start's half diagonal at its own cell's rate, the goal's slack: half a
    diagonal at the most any seed cell costs) (module docstring, lam_low)."""
    hd = 0.5 * np.sqrt(3) * res_h
    ok = np.isfinite(rate_c) & np.isfinite(field)
    field[ok] -= hd * rate_c[ok]
    return field, hd * float(rate_c[src_c[:, 0], src_c[:, 1], src_c[:, 2]].max())
