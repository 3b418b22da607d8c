"""Tunnel refinement (6.3)-(6.6): re-search inside a tube around the previous plan.

Symbols (thesis -> code)
    Phi_0            the previous plan (a ``Trajectory``)
    T(Phi_0, r)      the tunnel: voxels within r (m) of Phi_0's samples (6.6), ``tube``
    X_free           the map's free space (6.2): the clearance check, unchanged
    J_q + rho_T T + rho_c J_c   the objective (6.3), cost.py's non-negative form

Each iteration searches the lattice again with every primitive sample confined to the tube
(and the cost-to-goal field computed inside it, so it is cheap), optionally with a finer input
set (``n_per_axis``) and a smaller epsilon, and keeps the result when its cost improves; it
stops when the cost no longer improves by ``tol`` or after ``max_iters``. A typical use is a
fast epsilon = 2 plan refined at epsilon = 1 inside a 1 m tube: near-optimal at a fraction of
a global epsilon = 1 search.

Departure: MPL re-plans in the tunnel with the same search; (6.4)-(6.6) are honoured exactly
(the integrator chain, the start state and goal, the tube and the input set), the tube being
voxelised at the map resolution.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
from scipy import ndimage

from guidance.errors import InvalidInputError
from guidance.obstacle_map import ObstacleMap
from guidance.planner.astar import astar
from guidance.planner.heuristic import build_heuristic
from guidance.planner.plan import PlannerConfig, finish, make_graph, sample_gap
from guidance.planner.result import PlanResult
from guidance.planner.trajectory import Trajectory
from guidance.validate import positive


@dataclass(frozen=True)
class RefineResult:
    """The best plan found and the cost after each accepted iteration (first = the input plan)."""

    best: PlanResult
    costs: tuple[float, ...]
    iterations: int
    expansions: int


def tube_mask(omap: ObstacleMap, traj: Trajectory, radius: float, dt: float = 0.02) -> np.ndarray:
    """Grid-shaped bool: voxels whose centre lies within ``radius`` m of the trajectory."""
    radius = positive("radius", radius)
    g = omap.grid
    p, _, _ = traj.sample(traj.times(dt))
    idx = np.clip(g.index(p), 0, np.array(g.shape) - 1)
    seed = np.zeros(g.shape, bool)
    seed[idx[:, 0], idx[:, 1], idx[:, 2]] = True
    near = ndimage.distance_transform_edt(~seed, sampling=g.resolution)
    return near <= radius + g.half_diagonal


def refine(
    omap: ObstacleMap,
    start_p,
    goal_p,
    config: PlannerConfig,
    initial: PlanResult,
    *,
    radius: float = 1.0,
    epsilon: float = 1.0,
    n_per_axis: int | None = None,
    max_iters: int = 3,
    tol: float = 1e-6,
    start_v=None,
    now: Callable[[], float] | None = None,
) -> RefineResult:
    """Iterate tube searches from ``initial`` (an OK plan) until the cost stops improving."""
    if not initial.ok:
        raise InvalidInputError(f"initial: refinement needs an OK plan, got {initial.status.name}")
    cfg = replace(config, epsilon=epsilon, n_per_axis=n_per_axis or config.n_per_axis)
    best = initial
    costs = [initial.cost.total]
    expansions = 0
    it = 0
    for it in range(1, int(max_iters) + 1):  # noqa: B007
        tube = tube_mask(omap, best.trajectory, radius)
        graph = make_graph(omap, start_p, goal_p, cfg, start_v)
        graph.set_tube(tube)
        graph.set_heuristic(
            build_heuristic(
                omap, graph.goal, cfg.heuristic, cfg.cost, cfg.limits.v_max, region=tube,
                observers=cfg.observers, detection=cfg.detection, sample_gap=sample_gap(cfg),
            )
        )
        res = astar(graph, epsilon=cfg.epsilon, max_expansions=cfg.max_expansions, now=now)
        expansions += res.expansions
        if not res.status.name == "OK":
            break
        cand = finish(graph, res)
        if cand.cost.total < best.cost.total - tol:
            best = cand
            costs.append(cand.cost.total)
        else:
            break
    return RefineResult(best=best, costs=tuple(costs), iterations=it, expansions=expansions)
