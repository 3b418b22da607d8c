"""The coarse global route: weighted A* over the coarse cells, with clearance and cover costs.

    route = coarse_route(cmap, start_p, goal_p, RouteConfig())   -> CoarseRoute

Symbols (the fine planner's, guidance/planner/cost.py, on coarse cells)
    lb(c)      the cell's distance lower bound (coarse.py)
    free       lb(c) > r + margin and -alt_max <= z(c) <= -alt_min: the vehicle (radius r) is
               clear of every obstacle point anywhere in the cell's closure, with ``margin``
               left for what the points miss (a surface sample gap, say)
    rate(c)    (rho_T' + rho_c (F_max - F(lb(c)))) / v_max, cost per metre at full speed; the
               fine planner's cost per second at a distance >= lb is at least rate * v_max
    step a->b  |b - a| min(rate(a), rate(b)) (26-connected, as the heuristic field's grid)
    h(c)       eps rho_T' / v_max |c - goal|: F <= F_max, so rate >= rho_T' / v_max, and the
               straight line is the shortest: admissible and consistent at eps = 1; eps > 1
               trades optimality (cost <= eps * optimal) for expansions.

So the route's cost is a lower bound, up to the chamfer ratio, of what the fine planner can pay
flying the same stretch at full speed (the test compares them). Every segment between
neighbouring free cells' centres lies in the two cells' closures, so the route is collision
free wherever lb is a true bound. A start or goal whose own cell is not free is joined to the
nearest free cell within ``snap`` cells (the fine planner flies that bit).
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass, field
from enum import Enum

import numpy as np
from numba import njit

from guidance.errors import InvalidInputError
from guidance.planner.cost import CoverCost
from guidance.scale.coarse import CoarseMap
from guidance.validate import as_array, check_fields


class RouteStatus(Enum):
    OK = "ok"
    OUT_OF_BOUNDS = "out_of_bounds"
    START_BLOCKED = "start_blocked"
    GOAL_BLOCKED = "goal_blocked"
    NO_PATH = "no_path"


@dataclass(frozen=True)
class RouteConfig:
    """vehicle_radius, margin m; alt_min, alt_max m above the ground (z = 0); v_max m/s;
    epsilon >= 1 the A* weight; snap cells."""

    vehicle_radius: float = 0.25
    margin: float = 0.3
    alt_min: float = 1.0
    alt_max: float = 12.0
    v_max: float = 2.0
    epsilon: float = 2.0
    snap: int = 3
    cost: CoverCost = field(default_factory=CoverCost)

    def __post_init__(self) -> None:
        check_fields(self, non_negative=("vehicle_radius", "margin", "alt_min"),
                     positive=("alt_max", "v_max"))
        if self.alt_max <= self.alt_min:
            raise InvalidInputError(f"alt_max {self.alt_max} must exceed alt_min {self.alt_min}")
        if not self.epsilon >= 1.0:
            raise InvalidInputError(f"epsilon: expected >= 1, got {self.epsilon!r}")


@dataclass(frozen=True)
class CoarseRoute:
    """cells (P, 3) coarse indices start to goal; points (P, 3) NED m: the cell centres with
    the exact start and goal at the ends; cost (rate units, see the module docstring)."""

    status: RouteStatus
    message: str
    cells: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), np.int64))
    points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    cost: float = float("inf")
    expansions: int = 0

    @property
    def ok(self) -> bool:
        return self.status is RouteStatus.OK

    @property
    def length(self) -> float:
        return float(np.linalg.norm(np.diff(self.points, axis=0), axis=1).sum())


@njit(cache=True, nogil=True)
def _astar(free, rate, start, goal, res, h_rate):
    """Weighted A* (h_rate holds eps) over 26 neighbours; returns (cost, parent, expansions)."""
    nx, ny, nz = free.shape
    n = nx * ny * nz
    g = np.full(n, np.inf)
    parent = np.full(n, -1, np.int64)
    closed = np.zeros(n, np.bool_)
    fr = free.ravel()
    rt = rate.ravel()
    gi, gj, gk = goal[0], goal[1], goal[2]
    s = (start[0] * ny + start[1]) * nz + start[2]
    t = (gi * ny + gj) * nz + gk
    g[s] = 0.0
    heap = [(0.0, s)]
    expansions = 0
    while len(heap) > 0:
        _, c = heapq.heappop(heap)
        if closed[c]:
            continue
        closed[c] = True
        expansions += 1
        if c == t:
            break
        i, j, k = c // (ny * nz), (c // nz) % ny, c % nz
        for di in range(-1, 2):
            a = i + di
            if a < 0 or a >= nx:
                continue
            for dj in range(-1, 2):
                b = j + dj
                if b < 0 or b >= ny:
                    continue
                for dk in range(-1, 2):
                    q = k + dk
                    if q < 0 or q >= nz or (di == 0 and dj == 0 and dk == 0):
                        continue
                    m = (a * ny + b) * nz + q
                    if not fr[m] or closed[m]:
                        continue
                    nd = g[c] + res * np.sqrt(di * di + dj * dj + dk * dk) * min(rt[c], rt[m])
                    if nd < g[m]:
                        g[m] = nd
                        parent[m] = c
                        h = h_rate * res * np.sqrt((a - gi) ** 2 + (b - gj) ** 2 + (q - gk) ** 2)
                        heapq.heappush(heap, (nd + h, m))
    return g[t], parent, expansions


def cell_rates(cmap: CoarseMap, config: RouteConfig) -> tuple[np.ndarray, np.ndarray]:
    """(free, rate) per coarse cell (see the module docstring)."""
    lb = cmap.cell_lower_bound()
    z = cmap.grid.origin[2] + (np.arange(cmap.grid.shape[2]) + 0.5) * cmap.resolution
    band = (z >= -config.alt_max) & (z <= -config.alt_min)
    free = (lb > config.vehicle_radius + config.margin) & band[None, None, :]
    c = config.cost
    rate = (c.rho_time + c.rho_c * (c.f_max - c.potential(lb))) / config.v_max
    return free, rate


def _snap(free: np.ndarray, cell: np.ndarray, p: np.ndarray, grid, snap: int):
    """The free cell within ``snap`` cells of ``cell`` whose centre is nearest p, or None."""
    shape = np.array(free.shape)
    lo, hi = np.maximum(cell - snap, 0), np.minimum(cell + snap + 1, shape)
    sub = free[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]]
    cand = np.argwhere(sub) + lo
    if len(cand) == 0:
        return None
    return cand[np.argmin(np.linalg.norm(grid.centres(cand) - p, axis=1))]


def coarse_route(cmap: CoarseMap, start_p, goal_p, config: RouteConfig | None = None,
                 free_rate: tuple[np.ndarray, np.ndarray] | None = None) -> CoarseRoute:
    """The route from start_p to goal_p (NED m). ``free_rate``: ``cell_rates`` kept by the
    caller (it depends on the map and the config only)."""
    config = config or RouteConfig()
    start_p = as_array("start_p", start_p, (3,))
    goal_p = as_array("goal_p", goal_p, (3,))
    grid = cmap.grid
    free, rate = free_rate if free_rate is not None else cell_rates(cmap, config)
    ends = []
    for name, p, blocked in (("start", start_p, RouteStatus.START_BLOCKED),
                             ("goal", goal_p, RouteStatus.GOAL_BLOCKED)):
        cell = grid.index(p)
        if not grid.inside(cell)[0]:
            return CoarseRoute(RouteStatus.OUT_OF_BOUNDS, f"{name} {p.tolist()} is off the map")
        found = _snap(free, cell[0], p, grid, config.snap)
        if found is None:
            return CoarseRoute(blocked, f"{name} {np.round(p, 2).tolist()}: no free coarse "
                               f"cell within {config.snap} cells")
        ends.append(found)
    s, t = ends
    cost, parent, expansions = _astar(free, rate, s.astype(np.int64), t.astype(np.int64),
                                      grid.resolution, config.epsilon * config.cost.rho_time
                                      / config.v_max)
    if not np.isfinite(cost):
        return CoarseRoute(RouteStatus.NO_PATH, "no path over free coarse cells",
                           expansions=int(expansions))
    _, ny, nz = grid.shape
    flat = [int((t[0] * ny + t[1]) * nz + t[2])]
    while parent[flat[-1]] >= 0:
        flat.append(int(parent[flat[-1]]))
    cells = np.stack(np.unravel_index(np.array(flat[::-1]), grid.shape), axis=1)
    points = np.concatenate([start_p[None], grid.centres(cells), goal_p[None]])
    return CoarseRoute(RouteStatus.OK, f"route of {len(cells)} cells", cells=cells,
                       points=points, cost=float(cost), expansions=int(expansions))
