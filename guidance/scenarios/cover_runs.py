"""Planning for the cover-weight study: scenes as problems, one plan's figures, the whole run.

    make_problem(world, start, goal, kind)   -> Problem       the map at 0.1 m, the ends
    figures(problem, cost, config)           -> PlanFigures   plan once and measure it
    evaluate(problem, costs, config)         -> {"baseline", "plans"}
    cage_checks(cost)                        -> dict          the shipped L-wall cage's goals
    run_study(train, held_out, budget, ...)  -> StudyResult   design, choice, refinement,
                                                              held-out report

The design, the targets and the choice are guidance.scenarios.cover_study's. Sans-I/O:
``now`` (the caller's clock, s) measures the planning time when given.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from functools import partial

import numpy as np

from common.world import World
from guidance.obstacle_map import ObstacleMap
from guidance.planner import CoverCost, PlannerConfig, cover_time, plan
from guidance.planner.cover_field import side_distance_at
from guidance.scenarios.cover_study import (
    COVER_WITHIN,
    TARGET_LWALL_TIME_RATIO,
    Candidate,
    choose,
    design,
    main_effects,
    neighbours,
    summarize,
    taguchi_best,
)
from guidance.scenarios.window import plan_window_s


@dataclass(frozen=True)
class Problem:
    """One scene to plan on: map, start, goal, the world (for observers) and its kind."""

    name: str
    kind: str
    world: World
    omap: ObstacleMap
    start: np.ndarray
    goal: np.ndarray


@dataclass(frozen=True)
class PlanFigures:
    """One plan's figures; time_s None when the plan failed (status says why)."""

    status: str
    time_s: float | None = None
    cover_s: float | None = None
    cover_fraction: float | None = None
    exposure: float | None = None  # integrated detection rate (expected detections)
    seen_s: float | None = None
    expansions: int = 0
    plan_s: float | None = None
    side_s: float | None = None  # seconds within COVER_WITHIN of a wall's side (cover_field.py)

    @property
    def ok(self) -> bool:
        return self.time_s is not None

    def to_dict(self) -> dict:
        return asdict(self)


def figures(problem: Problem, cost: CoverCost, config: PlannerConfig, vis=None,
            now: Callable[[], float] | None = None) -> PlanFigures:
    """Plan with ``cost`` and measure it."""
    res = plan(problem.omap, problem.start, problem.goal, replace(config, cost=cost), now=now)
    if not res.ok:
        return PlanFigures(res.status.value, expansions=res.expansions, plan_s=res.plan_time)
    tr = res.trajectory
    sec, frac = cover_time(tr, problem.omap.distance_at, within=COVER_WITHIN)
    side, _ = cover_time(tr, partial(side_distance_at, problem.omap), within=COVER_WITHIN)
    expo = seen = None
    if vis is not None:
        from guidance.visibility import DetectionModel, trajectory_exposure

        t = tr.times(0.05)
        e = trajectory_exposure(vis, config.detection or DetectionModel(), t, tr.sample(t)[0])
        expo, seen = e.integrated_rate, e.time_visible
    total = None if res.plan_time is None else res.plan_time + (res.heuristic_time or 0.0)
    return PlanFigures(res.status.value, tr.duration, sec, frac, expo, seen, res.expansions,
                       total, side)


def evaluate(problem: Problem, costs: Sequence[CoverCost], config: PlannerConfig | None = None,
             now=None, progress: Callable[[str], None] | None = None) -> dict:
    """{"baseline": PlanFigures, "plans": [PlanFigures per cost]} on one scene; the planner
    sees the world's observers (they cost only where w_seen > 0)."""
    config = replace(config or PlannerConfig(), observers=tuple(problem.world.observers))
    vis = None
    if problem.world.observers:
        from guidance.visibility import Visibility

        vis = Visibility.of(problem.omap, problem.world.observers)
    base_cost = config.cost.baseline()
    out = {"baseline": figures(problem, base_cost, config, vis, now), "plans": []}
    for i, c in enumerate(costs):
        out["plans"].append(figures(problem, c, config, vis, now))
        if progress is not None and (i + 1) % 5 == 0:
            progress(f"    {problem.name}: {i + 1}/{len(costs)} weight sets")
    return out


def cage_checks(cost: CoverCost, config: PlannerConfig | None = None) -> dict:
    """The shipped L-wall cage (common/worlds/lwall_cage.json, 0.25 m vehicle) with ``cost``:
    per goal the time and cover against the shortest path and whether the plan rises above
    the wall's top; "ok" when the scenes behave as their tests ask (tests/guidance/
    test_planner_scenarios.py): open in cover >= 2 x the shortest path's and >= 1 s, its time
    to goal within TARGET_LWALL_TIME_RATIO of the shortest path's as the demo measures it
    (``window_ratio``: departure to arrival, guidance/scenarios/window.py; issue 12); hidden
    round the wall; behind over it."""
    from common.world import load_world

    config = config or PlannerConfig()
    world = load_world("lwall_cage")
    omap = _cage_map(world)
    top = min(b.min[2] for b in world.obstacles)
    out, ok = {}, True
    for goal in ("open", "hidden", "behind"):
        g = world.goal(goal)
        runs = [plan(omap, world.start, g, replace(config, cost=c))
                for c in (cost.baseline(), cost)]
        if not all(r.ok for r in runs):
            out[goal] = {"status": [r.status.value for r in runs]}
            ok = False
            continue
        (b_cov, _), (cov, _) = (cover_time(r.trajectory, omap.distance_at, COVER_WITHIN)
                                for r in runs)
        z = runs[1].trajectory.sample(runs[1].trajectory.times(0.02))[0][:, 2]
        f = {"time_s": runs[1].trajectory.duration, "base_time_s": runs[0].trajectory.duration,
             "cover_s": cov, "base_cover_s": b_cov,
             "over_the_wall": bool(z.min() < top - omap.vehicle_radius),
             "above_the_top": bool(z.min() <= top)}
        f["time_ratio"] = f["time_s"] / f["base_time_s"]
        b_win, win = (plan_window_s(r.trajectory, world.start, g) for r in runs)
        f["window_ratio"] = None if b_win is None or win is None else win / b_win
        if goal == "open":
            f["behaves"] = bool(cov >= 2 * b_cov and cov >= 1.0 and f["window_ratio"] is not None
                                and f["window_ratio"] <= TARGET_LWALL_TIME_RATIO)
        elif goal == "hidden":
            f["behaves"] = not f["above_the_top"]
        else:
            f["behaves"] = f["over_the_wall"]
        ok &= f["behaves"]
        out[goal] = f
    out["ok"] = bool(ok)
    out["score"] = sum(bool(out[g].get("behaves")) for g in ("open", "hidden", "behind"))
    return out


_CAGE: dict = {}


def _cage_map(world: World) -> ObstacleMap:
    if "map" not in _CAGE:  # built once per process: 0.1 m, the 0.25 m vehicle of the tests
        _CAGE["map"] = ObstacleMap.from_world(world, resolution=0.1)
    return _CAGE["map"]


def make_problem(world: World, start, goal, kind: str = "user", vehicle_radius: float = 0.25,
                 resolution: float = 0.1) -> Problem:
    """A ``Problem`` on ``world``'s map (box surfaces at ``resolution``)."""
    omap = ObstacleMap.from_world(world, resolution=resolution, vehicle_radius=vehicle_radius)
    return Problem(world.name, kind, world, omap, np.asarray(start, float),
                   np.asarray(goal, float))


@dataclass
class StudyResult:
    """``train`` the candidates' summaries on the training scenes; ``held_out`` by name, of
    the references and "chosen" only; ``chosen`` an index into candidates."""

    candidates: list
    train: list
    effects: dict
    chosen: int
    held_out: dict = field(default_factory=dict)
    gate: list | None = None  # per candidate, the gate's figures (cage_checks)

    def to_dict(self) -> dict:
        return {"candidates": [c.to_dict() for c in self.candidates],
                "train": [s.to_dict() for s in self.train], "main_effects": self.effects,
                "chosen": self.chosen, "chosen_weights": self.candidates[self.chosen].to_dict(),
                "held_out": {k: s.to_dict() for k, s in self.held_out.items()},
                "gate": self.gate}


def run_study(train: Sequence[Problem], held_out: Sequence[Problem] = (), budget: int = 27,
              config: PlannerConfig | None = None, now=None, progress=None,
              references: Sequence[Candidate] = (), gate=None,
              levels: dict | None = None, refine: bool = False) -> StudyResult:
    """The whole study: the references (default: the config's cost as "current") and the
    array on ``train``, the Taguchi confirmation run, the choice on ``train`` (``gate(cost)``
    -> {"score": checks passed, ...}, e.g. ``cage_checks``, breaks ties among the candidates
    that meet the targets); with ``refine`` the neighbours (cover_study.neighbours) of the
    array's own choice (the references left out, so that a default does not move its own
    study) on ``train`` and the gate, and the choice again over all; then the references and the
    chosen weights on ``held_out``."""
    say = progress or (lambda _s: None)
    config = config or PlannerConfig()
    refs = list(references) or [Candidate("current", config.cost)]
    cands = refs + design(budget, levels)
    results = []
    for n, prob in enumerate(train):
        say(f"  train {n + 1}/{len(train)}: {prob.name}, {len(cands)} weight sets")
        results.append((prob, evaluate(prob, [c.cost for c in cands], config, now, say)))
    sums = [summarize(results, i) for i in range(len(cands))]
    n_ref = len(refs)
    best = taguchi_best(cands[n_ref:], sums[n_ref:], levels)
    if all(best.levels != c.levels for c in cands):
        say(f"  confirmation run (Taguchi levels {best.levels}) on {len(train)} scenes")
        for prob, ev in results:
            ev["plans"].append(figures(prob, best.cost, replace(
                config, observers=tuple(prob.world.observers)), _vis(prob), now))
        cands.append(best)
        sums.append(summarize(results, len(cands) - 1))
    gates = None
    if gate is not None:
        say(f"  gate checks of {len(cands)} weight sets")
        gates = [gate(c.cost) for c in cands]
    chosen = choose(sums, None if gates is None else [g["score"] for g in gates])
    if refine:  # round the array's own choice, so that the references do not move it
        scores = None if gates is None else [g["score"] for g in gates[n_ref:]]
        centre = cands[n_ref + choose(sums[n_ref:], scores)]
        more = neighbours(centre)
        say(f"  refinement: {len(more)} neighbours of {centre.name} on {len(train)} scenes")
        for prob, ev in results:
            cfg = replace(config, observers=tuple(prob.world.observers))
            ev["plans"] += [figures(prob, c.cost, cfg, _vis(prob), now) for c in more]
        cands += more
        sums += [summarize(results, i) for i in range(len(sums), len(cands))]
        if gates is not None:
            gates += [gate(c.cost) for c in more]
        chosen = choose(sums, None if gates is None else [g["score"] for g in gates])
    out = StudyResult(cands, sums, main_effects(cands[n_ref:], sums[n_ref:]), chosen,
                      gate=gates)
    if held_out:
        pick = {c.name: c.cost for c in refs}
        pick["chosen"] = cands[chosen].cost
        held = []
        for n, prob in enumerate(held_out):
            say(f"  held-out {n + 1}/{len(held_out)}: {prob.name}")
            held.append((prob, evaluate(prob, list(pick.values()), config, now)))
        out.held_out = {k: summarize(held, i) for i, k in enumerate(pick)}
    return out


def _vis(prob: Problem):
    if not prob.world.observers:
        return None
    from guidance.visibility import Visibility

    return Visibility.of(prob.omap, prob.world.observers)
