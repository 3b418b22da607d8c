"""Heuristics of the planner: a straight-line time bound and an obstacle-aware one.

Symbols
    D(p)      distance-to-goal field: 26-connected Dijkstra (m) over traversable voxels, from every
              voxel within tol + half a voxel diagonal of the goal (computed once per goal)
    ratio     the most a 26-connected (chamfer) path can exceed the straight line: the max over
              directions of (d1 - d2) + sqrt2 (d2 - d3) + sqrt3 d3 with d sorted (~1.0824)
    slack     sqrt(3) res: the start's voxel centre and the goal's seeds sit up to half a voxel
              diagonal each from the true points
    rate      the searched cost per second is at least rho_T' + rho_c (F_max - F(d_min))
              (cost.py): every free sample has d > d_min = vehicle radius + half diagonal
    h(p)      rate * max(|p - goal| - tol, (D(p) - slack) / ratio) / v_max

Why it is a lower bound. |v| <= v_max, so covering a path of length L takes at least L / v_max
seconds, each costing at least ``rate``. The Euclidean term is exact. For the field: a point q
the vehicle may occupy has interpolated distance > r + hd; its own voxel's centre is within
sqrt(3) res of every corner of the interpolation stencil and the distance field is 1-Lipschitz,
so that voxel has distance > r - hd. Voxels with distance > r - hd are therefore a superset of
every voxel a flyable path visits ("traversable"), and D over them is a relaxation. The chamfer
metric exceeds the Euclidean one by at most ``ratio``. (A path grazing a voxel corner can
visit a zig-zag of voxels; that the chamfer length of the shortest traversable chain stays
within ratio * L + slack is the approximation here. tests/guidance/test_planner_heuristic.py
checks h against the true cost-to-go on sampled lattice nodes.)

The obstacle-aware h is admissible but not exactly consistent (voxel quantisation lets it
drop by up to about sqrt(3) res between neighbours); the A* here re-opens nodes, so it stays
optimal. LPA* is exact with the Euclidean h (consistent), see lpastar.py.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np

from guidance.obstacle_map import ObstacleMap
from guidance.planner.kernels import grid_dijkstra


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
        return bool(np.linalg.norm(p - self.p) <= self.tol_p and np.linalg.norm(v) <= self.tol_v
                    and np.linalg.norm(a) <= self.tol_a)


@dataclass(frozen=True)
class Heuristic:
    """What the kernel needs to evaluate h at any point (see the module docstring)."""

    kind: HeuristicKind
    field: np.ndarray  # (nx, ny, nz) metres; (1, 1, 1) zeros for EUCLIDEAN
    goal: np.ndarray
    tol: float
    rate: float
    v_max: float
    slack: float
    ratio: float
    origin: np.ndarray
    resolution: float

    def distance_bound(self, p) -> np.ndarray:
        """Lower bound (m) on the flyable path length from points p (K, 3) to the goal ball."""
        p = np.atleast_2d(np.asarray(p, float))
        lb = np.maximum(np.linalg.norm(p - self.goal, axis=1) - self.tol, 0.0)
        if self.kind is HeuristicKind.OBSTACLE_AWARE:
            idx = np.floor((p - self.origin) / self.resolution).astype(np.int64)
            idx = np.clip(idx, 0, np.array(self.field.shape) - 1)
            D = self.field[idx[:, 0], idx[:, 1], idx[:, 2]]
            lb = np.maximum(lb, (D - self.slack) / self.ratio)
        return lb

    def value(self, p) -> np.ndarray:
        """h(p), cost units."""
        return self.rate * self.distance_bound(p) / self.v_max

    def reachable(self, p) -> bool:
        """False when the relaxed voxel graph already shows no path from p to the goal."""
        return bool(np.all(np.isfinite(self.distance_bound(p))))


def traversable(omap: ObstacleMap) -> np.ndarray:
    """Voxels a flyable path may visit (distance > r - half diagonal), a relaxation of free."""
    return omap.distance > omap.vehicle_radius - omap.grid.half_diagonal - 1e-6


def build_heuristic(omap: ObstacleMap, goal: GoalRegion, kind: HeuristicKind, rate: float,
                    v_max: float) -> Heuristic:
    """The heuristic for one goal: computes the distance-to-goal field when obstacle-aware."""
    res = omap.resolution
    if kind is HeuristicKind.OBSTACLE_AWARE:
        trav = traversable(omap)
        g = omap.grid
        lo = np.maximum(g.index(goal.p - goal.tol_p - res)[0], 0)
        hi = np.minimum(g.index(goal.p + goal.tol_p + res)[0] + 1, np.array(g.shape))
        ii, jj, kk = np.meshgrid(*[np.arange(a, b) for a, b in zip(lo, hi)], indexing="ij")
        cand = np.stack([ii.ravel(), jj.ravel(), kk.ravel()], axis=1)
        near = np.linalg.norm(g.centres(cand) - goal.p, axis=1) <= goal.tol_p + g.half_diagonal
        sources = cand[near].astype(np.int64)
        field = grid_dijkstra(trav, sources, res) if len(sources) else np.full(g.shape, np.inf)
    else:
        field = np.zeros((1, 1, 1))
    return Heuristic(kind=kind, field=field, goal=np.asarray(goal.p, float), tol=float(goal.tol_p),
                     rate=float(rate), v_max=float(v_max), slack=np.sqrt(3) * res,
                     ratio=CHAMFER_RATIO, origin=omap.grid.origin, resolution=res)
