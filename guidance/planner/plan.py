"""One call from (map, start, goal) to a plan: checks, lattice, heuristic, search, trajectory.

``plan`` is what the command line, the benchmark and the guidance stack call. Every outcome
(including a start or goal in collision or out of bounds) is a ``PlanResult``; only malformed
arguments (wrong shapes, NaN, impossible weights) raise ``InvalidInputError``.

Resting goals (ACC). The lattice comes to rest only at anchor + dp (q + 2 m) per axis (the
parity q of k_p + k_v is kept by every step, and rest is k_v = 0): a 2 dp = 0.5 m grid whose
covering radius, sqrt(3) dp = 0.43 m, exceeds goal_tol_p (0.3 m). From a start off the goal's
grid (a daemon restarted over a hovering vehicle) no state could rest in the goal region and
the search exhausted every state for NO_PATH (47k expansions, 1.6 s). ``resting_goal`` plans to
the nearest free resting point of the eight around the goal instead when the goal's own region
holds none; the stack's last stretch then aims at the goal itself.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from guidance.obstacle_map import ObstacleMap
from guidance.planner.astar import astar, check_epsilon
from guidance.planner.cost import CoverCost
from guidance.planner.heuristic import GoalRegion, HeuristicKind, build_heuristic
from guidance.planner.kernels import COVER_SAMPLES
from guidance.planner.lattice import LatticeGraph
from guidance.planner.primitives import ControlSpace, Limits, make_primitives, start_step
from guidance.planner.result import PlanResult, PlanStatus, SearchResult
from guidance.planner.trajectory import CostTerms, Segment, Trajectory
from guidance.validate import as_array
from guidance.visibility import DetectionModel, Observer


@dataclass(frozen=True)
class PlannerConfig:
    """Everything that shapes the search. Defaults: 27 ACC primitives of 0.5 s, cover cost on.

    goal_tol_p m, goal_tol_v m/s: the goal region. box_min / box_max: optional flight box
    (NED m) inside the map bounds, e.g. an altitude cap. observers, detection: whom the
    exposure term (cost.w_seen > 0) hides from, and the rate model (guidance.visibility).
    """

    control: ControlSpace = ControlSpace.ACC
    limits: Limits = field(default_factory=Limits)
    tau: float = 0.5
    n_per_axis: int = 3
    cost: CoverCost = field(default_factory=CoverCost)
    heuristic: HeuristicKind = HeuristicKind.OBSTACLE_AWARE
    epsilon: float = 2.0
    max_expansions: int = 200_000
    time_budget: float | None = None  # s on the caller's clock; needs ``now``
    goal_tol_p: float = 0.3
    goal_tol_v: float = 0.1
    box_min: tuple | None = None
    box_max: tuple | None = None
    observers: tuple[Observer, ...] = ()
    detection: DetectionModel = field(default_factory=DetectionModel)

    def baseline(self) -> PlannerConfig:
        """The shortest-time baseline: the same search with rho_c = 0 and w_seen = 0."""
        return replace(self, cost=self.cost.baseline())


def make_graph(
    omap: ObstacleMap, start_p, goal_p, config: PlannerConfig, start_v=None, start_a=None
) -> LatticeGraph:
    """The lattice graph of one problem (the heuristic field is built here)."""
    prims = make_primitives(config.control, config.limits, config.tau, config.n_per_axis)
    goal = GoalRegion(
        p=np.asarray(goal_p, float),
        tol_p=config.goal_tol_p,
        tol_v=config.goal_tol_v,
        tol_a=config.goal_tol_v,
    )
    heur = build_heuristic(
        omap, goal, config.heuristic, config.cost, config.limits.v_max,
        observers=config.observers, detection=config.detection,
        sample_gap=sample_gap(config), lattice=config.control is ControlSpace.ACC,
    )  # fmt: skip
    return LatticeGraph(
        omap,
        prims,
        config.cost,
        goal,
        heur,
        start_p,
        np.zeros(3) if start_v is None else start_v,
        start_a,
        box_min=config.box_min,
        box_max=config.box_max,
        observers=config.observers,
        detection=config.detection,
    )


def sample_gap(config: PlannerConfig) -> float:
    """m: the most a flown point lies from the nearest cover sample of its edge (half the
    samples' spacing at v_max), for the heuristic's exposure bound."""
    return config.limits.v_max * config.tau / (2 * (COVER_SAMPLES - 1))


def check_endpoints(omap: ObstacleMap, start_p, goal_p, box_min=None, box_max=None):
    """A failing ``PlanResult`` when the start or goal cannot be flown at all, else None."""
    lo = np.asarray(omap.bounds_min if box_min is None else box_min, float)
    hi = np.asarray(omap.bounds_max if box_max is None else box_max, float)
    for name, p, out_status, hit_status in (
        ("start", start_p, PlanStatus.START_OUT_OF_BOUNDS, PlanStatus.START_IN_COLLISION),
        ("goal", goal_p, PlanStatus.GOAL_OUT_OF_BOUNDS, PlanStatus.GOAL_IN_COLLISION),
    ):
        if np.any(p < lo) or np.any(p > hi):
            return PlanResult(
                out_status,
                f"{name} {np.round(p, 3).tolist()} is outside the flight "
                f"volume {lo.tolist()} .. {hi.tolist()}",
            )
        c = float(omap.clearance(p)[0])
        if c <= 0.0:
            return PlanResult(
                hit_status,
                f"{name} {np.round(p, 3).tolist()} is in collision: the "
                f"vehicle (radius {omap.vehicle_radius} m) lacks {-c:.3f} m of clearance",
            )
    return None


def resting_goal(omap: ObstacleMap, config: PlannerConfig, start_p, start_v, goal_p):
    """``goal_p``, or the nearest point where the lattice can rest when none lies within
    goal_tol_p of it (module docstring); JRK: ``goal_p`` (its resting set is not a grid)."""
    goal_p = np.asarray(goal_p, float)
    if config.control is not ControlSpace.ACC:
        return goal_p
    prims = make_primitives(config.control, config.limits, config.tau, config.n_per_axis)
    step = start_step(prims, start_p, np.zeros(3) if start_v is None else start_v)
    q = (step.k_p[0] + step.k_v[0]) % 2  # per axis: every resting key has k_p = q (mod 2)
    m = np.floor((goal_p - step.anchor - prims.dp * q) / (2.0 * prims.dp))
    corners = np.array(np.meshgrid([0, 1], [0, 1], [0, 1], indexing="ij")).reshape(3, -1).T
    rest = step.anchor + prims.dp * (q + 2.0 * (m + corners))  # the 8 around the goal
    rest = rest[np.argsort(np.linalg.norm(rest - goal_p, axis=1), kind="stable")]
    if np.linalg.norm(rest[0] - goal_p) <= config.goal_tol_p:
        return goal_p
    lo, hi = omap.bounds_min, omap.bounds_max
    inside = np.all((rest >= lo) & (rest <= hi), axis=1)
    free = inside & (omap.clearance(np.where(inside[:, None], rest, lo)) > 0.0)
    return rest[int(np.argmax(free))] if free.any() else goal_p


def plan(
    omap: ObstacleMap,
    start_p,
    goal_p,
    config: PlannerConfig | None = None,
    *,
    start_v=None,
    start_a=None,
    now: Callable[[], float] | None = None,
) -> PlanResult:
    """Plan from (start_p, start_v) to rest at goal_p. ``now``: the caller's clock (s), for the
    time cap and the reported times; without it no time is measured."""
    config = config or PlannerConfig()
    start_p = as_array("start_p", start_p, (3,))
    goal_p = as_array("goal_p", goal_p, (3,))
    if start_v is not None:
        start_v = as_array("start_v", start_v, (3,))
    check_epsilon(config.epsilon)
    bad = check_endpoints(omap, start_p, goal_p, config.box_min, config.box_max)
    if bad is not None:
        return bad
    goal_p = resting_goal(omap, config, start_p, start_v, goal_p)
    t0 = now() if now is not None else None
    graph = make_graph(omap, start_p, goal_p, config, start_v, start_a)
    t_h = now() - t0 if now is not None else None
    if not graph.heuristic.reachable(start_p):
        return PlanResult(
            PlanStatus.NO_PATH,
            "no path: the goal is walled off from the start (no free voxel path connects them)",
            heuristic_time=t_h,
        )
    deadline = None
    if config.time_budget is not None and now is not None:
        deadline = now() + float(config.time_budget)
    res = astar(
        graph,
        epsilon=config.epsilon,
        max_expansions=config.max_expansions,
        deadline=deadline,
        now=now,
    )
    return finish(graph, res, t_h)


def finish(
    graph: LatticeGraph, res: SearchResult, heuristic_time: float | None = None
) -> PlanResult:
    """Turn a search result into a ``PlanResult`` (trajectory and cost terms when OK)."""
    common = dict(
        expansions=res.expansions,
        generated=res.generated,
        plan_time=res.elapsed,
        heuristic_time=heuristic_time,
        search=res,
    )
    if res.status is not PlanStatus.OK:
        why = {
            PlanStatus.NO_PATH: "no path: every reachable state was searched",
            PlanStatus.EXPANSION_CAP: f"no plan within the expansion cap ({res.expansions})",
            PlanStatus.TIME_CAP: "no plan within the time budget",
        }[res.status]
        return PlanResult(res.status, why, **common)
    traj, terms = build_trajectory(graph, res.path)
    return PlanResult(
        PlanStatus.OK,
        f"plan of {traj.duration:.2f} s, {len(traj.segments)} primitives",
        trajectory=traj,
        cost=terms,
        **common,
    )


def build_trajectory(graph: LatticeGraph, path: list) -> tuple[Trajectory, CostTerms]:
    """Segments and cost terms of a searched path [(node, input index), ..., (goal, -1)]."""
    tau = graph.prims.tau
    segs: list[Segment] = []
    j_q = j_far = j_seen = 0.0
    for n, (key, i) in enumerate(path[:-1]):
        p, v, a = graph.state(key)
        u = graph.inputs(key)[i]
        _, _, _, jq, far, _, _, seen = graph.expand(key)
        j_q += float(jq[i])
        j_far += float(far[i])
        j_seen += float(seen[i])
        if graph.jerk:
            segs.append(Segment(n * tau, tau, p, v, a, np.array(u, float)))
        else:
            segs.append(Segment(n * tau, tau, p, v, np.array(u, float), np.zeros(3)))
    if not segs:  # already at the goal: a zero-length hold
        p, v, a = graph.state(path[0][0])
        segs.append(Segment(0.0, 0.0, p, v, a, np.zeros(3)))
    c = graph.cost
    T = len(path[:-1]) * tau
    j_c = c.f_max * T - j_far
    w_seen = float(graph.fp[0]["w_seen"])  # 0 when there is no one to hide from
    total = j_q + c.rho_time * T + c.rho_c * j_far
    tactical = j_q + c.rho_t * T - c.rho_c * j_c
    if w_seen > 0.0:
        total += w_seen * j_seen
        tactical += w_seen * j_seen
    return Trajectory(tuple(segs)), CostTerms(
        j_q=j_q, time=T, j_c=j_c, j_far=j_far, total=total, tactical=tactical, j_seen=j_seen
    )
