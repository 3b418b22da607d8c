"""``tacguide plan``: plan offline on a world file and write / draw the plan (figures 6.2, 6.3).

    tacguide plan --world FILE --start x,y,z --goal x,y,z [--goal-name NAME] [--baseline]
                  [--json FILE] [--png FILE] [--epsilon E]
                  [--observer N,E,D[,RANGE] ...] [--cover wall|sight|both|none] [--w-seen W]

NED metres. --start defaults to the world's start; --goal-name takes a named goal of the world.
The JSON holds the plan sampled every 0.05 s ({"samples": [{"t", "p", "v"}, ...]}) with its
cost terms, expansions, planning time and cover figures (time within 1 m of an obstacle);
with --baseline (and always with --png) the shortest-time baseline (rho_c = 0) too.

Observers (issue 14): --observer (repeatable) replaces the world's own list; with observers the
default cover is ``sight`` (the exposure cost, guidance.planner.cost (c)), else ``wall``; the
JSON then adds per plan the exposure metrics (guidance.visibility.exposure: seconds visible,
fractions of time and length visible, integrated rate, probability of detection, longest
exposure, time and length overhead against the shortest path, which is always planned).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from service.commands.observer_flags import add_observer_flags, observers_and_cover
from service.errors import fail

SAMPLE_DT = 0.05  # s, JSON sample spacing
COVER_WITHIN = 1.0  # m, "in cover" for the reported figures


def register(sub) -> None:
    p = sub.add_parser(
        "plan",
        help="plan a cover-seeking path offline and draw it",
        description="Plan with the cover-seeking motion-primitive planner (thesis "
        "ch. 6) on a world file; NED metres.",
    )
    p.add_argument("--world", required=True, help="world JSON file or shipped world name")
    p.add_argument("--start", help="x,y,z start (default: the world's start)")
    p.add_argument("--goal", help="x,y,z goal")
    p.add_argument("--goal-name", help="a named goal of the world (e.g. open, hidden, behind)")
    p.add_argument("--baseline", action="store_true", help="also plan the shortest-time baseline")
    p.add_argument("--json", help="write the plan (samples, cost terms, cover figures) here")
    p.add_argument("--png", help="draw top and side views with the baseline here")
    p.add_argument("--epsilon", type=float, default=2.0, help="heuristic inflation (>= 1)")
    p.add_argument("--resolution", type=float, default=0.1, help="map voxel size, m")
    add_observer_flags(p)
    p.add_argument(
        "--w-seen", type=float, default=None, help="exposure weight per expected detection"
    )
    p.set_defaults(func=_run)


def parse_point(name: str, text: str) -> np.ndarray:
    parts = text.split(",")
    try:
        vals = [float(x) for x in parts]
    except ValueError:
        vals = []
    if len(vals) != 3 or not np.all(np.isfinite(vals)):
        raise ValueError(f"--{name}: expected three numbers x,y,z (NED metres), got {text!r}")
    return np.array(vals)


def endpoints(world, args, sole_goal: bool = False):
    """(start, goal) from --start / --goal / --goal-name or the world's own (ValueError or
    WorldError naming the flag); ``sole_goal``: a world with one goal needs no flag."""
    start = parse_point("start", args.start) if args.start else world.start
    if start is None:
        raise ValueError(f"--start: world {world.name!r} has no start; give --start x,y,z")
    if args.goal and args.goal_name:
        raise ValueError("--goal and --goal-name: give one of them, not both")
    if args.goal:
        return start, parse_point("goal", args.goal)
    if args.goal_name:
        return start, world.goal(args.goal_name)
    if sole_goal and len(world.goals) == 1:
        return start, next(iter(world.goals.values()))
    raise ValueError(f"--goal: required (or --goal-name, one of {sorted(world.goals)})")


def _run(args) -> int:
    from service.compile_notice import compile_notice
    from service.lean_cache_load import lean_cache_loads

    with compile_notice("plan"), lean_cache_loads():
        return _plan(args)


def _plan(args) -> int:
    from common.world import WorldError, load_world
    from guidance.errors import GuidanceError
    from guidance.obstacle_map import ObstacleMap
    from guidance.planner import PlannerConfig, cover_cost, cover_time, plan
    from guidance.planner.cost import W_SEEN

    try:
        world = load_world(args.world)
    except WorldError as exc:
        return fail(str(exc))
    try:
        start, goal = endpoints(world, args)
        observers, mode = observers_and_cover(args, world.observers)
        w_seen = W_SEEN if args.w_seen is None else args.w_seen
    except (ValueError, WorldError) as exc:
        return fail(str(exc))
    try:
        omap = ObstacleMap.from_world(world, resolution=args.resolution)
        config = PlannerConfig(
            epsilon=args.epsilon, cost=cover_cost(mode, w_seen), observers=observers
        )
        runs = {"plan": plan(omap, start, goal, config, now=time.perf_counter)}
        if args.baseline or args.png or observers:
            runs["baseline"] = plan(omap, start, goal, config.baseline(), now=time.perf_counter)
        sight = _exposures(omap, observers, runs) if observers else {}
    except (GuidanceError, WorldError) as exc:
        return fail(str(exc))
    main = runs["plan"]
    if not main.ok:
        return fail(f"no plan ({main.status.value}): {main.message}", code=1)
    report = {
        "world": world.name,
        "start": start.tolist(),
        "goal": goal.tolist(),
        "epsilon": args.epsilon,
        "cover": mode.value,
        "w_seen": config.cost.w_seen,
        "observers": [_observer_json(ob) for ob in observers],
    }
    for name, res in runs.items():
        report[name] = _summary(res, omap, cover_time)
        if name in sight:
            report[name]["exposure"] = sight[name].to_dict()
        line = (
            f"{name}: {res.status.value}"
            if not res.ok
            else f"{name}: {res.trajectory.duration:.2f} s, cost {res.cost.total:.2f}, "
            f"{res.expansions} expansions in {res.plan_time * 1e3:.1f} ms, "
            f"{report[name]['cover']['seconds']:.2f} s in cover"
            + (f", {sight[name].time_visible:.2f} s seen" if name in sight else "")
        )
        print(line)
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=1))
    if args.png:
        draw(world, runs, goal, start, args.png)
    return 0


def _exposures(omap, observers, runs) -> dict:
    """Exposure (guidance.visibility.exposure) of every OK run, against the baseline."""
    from guidance.visibility import DetectionModel, Visibility, trajectory_exposure

    vis, model = Visibility.of(omap, observers), DetectionModel()
    samples = {
        name: (t, res.trajectory.sample(t)[0])
        for name, res in runs.items()
        if res.ok
        for t in [res.trajectory.times(SAMPLE_DT)]
    }
    ref = samples.get("baseline")
    return {name: trajectory_exposure(vis, model, t, p, ref) for name, (t, p) in samples.items()}


def _observer_json(ob) -> dict:
    return {"name": ob.name, "position": ob.position.tolist(), "range": ob.range,
            "weight": ob.weight}


def _summary(res, omap, cover_time) -> dict:
    out = {
        "status": res.status.value,
        "message": res.message,
        "expansions": res.expansions,
        "planning_time_s": res.plan_time,
        "heuristic_time_s": res.heuristic_time,
    }
    if not res.ok:
        return out
    tr = res.trajectory
    t = tr.times(SAMPLE_DT)
    p, v, _ = tr.sample(t)
    seconds, fraction = cover_time(tr, omap.distance_at, within=COVER_WITHIN)
    c = res.cost
    out.update(
        duration_s=tr.duration,
        cost={
            "total": c.total,
            "j_q": c.j_q,
            "time": c.time,
            "j_c": c.j_c,
            "j_far": c.j_far,
            "tactical": c.tactical,
            "j_seen": c.j_seen,
        },
        cover={"within_m": COVER_WITHIN, "seconds": seconds, "fraction": fraction},
        samples=[
            {"t": float(ti), "p": pi.tolist(), "v": vi.tolist()}
            for ti, pi, vi in zip(t, np.round(p, 5), np.round(v, 5), strict=True)
        ],
    )
    return out


def draw(world, runs, goal, start, path) -> None:
    """Top and side views of the plan and the baseline (service.draw)."""
    from service.draw import Marker, Track, top_side

    styles = {
        "plan": ("tab:blue", "cover-seeking plan"),
        "baseline": ("tab:orange", "baseline rho_c = 0"),
    }
    tracks = [
        Track(res.trajectory.sample(res.trajectory.times(0.02))[0], *styles[name])
        for name, res in runs.items()
        if res.ok
    ]
    markers = [Marker(start, "tab:blue", "start"), Marker(goal, "tab:red", "goal")]
    top_side(world, tracks, markers, path, title=f"{world.name}: top view")
