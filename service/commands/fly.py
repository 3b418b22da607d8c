"""``tacguide fly``: the section 6.4 / chapter 7 flight with the whole guidance stack, drawn.

    tacguide fly --world lwall_cage --goal-name hidden [--goal x,y,z] [--start x,y,z]
                 [--plant model|sitl] [--pose odometry|mocap] [--baseline] [--max-time S]
                 [--png FILE] [--json FILE]

The plant is the linear model the MPC predicts with (guidance.scenarios.lwall, the thesis's
0.25 m vehicle), or with ``--plant sitl`` the simulated F450 (nonlinear physics, PX4-like
control) flown over in-memory MAVLink as the daemon will fly it (service.sitl_flight: takeoff,
ODOMETRY, or the Vicon stream through guidance.estimation with ``--pose mocap``, in; position
setpoints out; OFFBOARD). The flight uses planner -> moving reference ->
corridor -> fast MPC with cover attraction; --baseline (model only) also flies the plain FMPC
(the same corridor and cost pulled straight at the goal, no planner). Prints progress every
2 s of flight and a summary line per run; the PNG has top and side views of the world, the
plan and the flown paths; the JSON holds the runs' figures and paths (NED m, s).
"""

from __future__ import annotations

import json
from pathlib import Path

from service.commands.plan import parse_point
from service.errors import fail


def register(sub) -> None:
    p = sub.add_parser(
        "fly",
        help="fly the guidance stack (planner, corridor, fast MPC) on the linear model",
        description="Fly from the world's start to a goal with the whole guidance stack "
        "(thesis 6.4, ch. 7) on the linear model; NED metres.",
    )
    p.add_argument("--world", default="lwall_cage", help="world JSON file or shipped world name")
    p.add_argument("--goal-name", help="a named goal of the world (open, hidden, behind)")
    p.add_argument("--goal", help="x,y,z goal instead of a named one")
    p.add_argument("--start", help="x,y,z start (default: the world's start)")
    p.add_argument("--plant", choices=("model", "sitl"), default="model",
                   help="model: the linear model; sitl: the simulated vehicle over MAVLink")
    p.add_argument("--pose", choices=("odometry", "mocap"), default="odometry",
                   help="with --plant sitl: fly on MAVLink ODOMETRY or on the Vicon stream")
    p.add_argument("--baseline", action="store_true",
                   help="also fly the plain FMPC without the planner (--plant model)")
    p.add_argument("--max-time", type=float, default=12.0, help="flight time cap, s")
    p.add_argument("--json", help="write the runs (figures, paths) here")
    p.add_argument("--png", help="draw top and side views here")
    p.set_defaults(func=_run)


def _run(args) -> int:
    from common.world import WorldError, load_world
    from guidance.errors import GuidanceError
    from guidance.scenarios.lwall import LwallConfig, Variant, fly

    try:
        world = load_world(args.world)
        if args.goal and args.goal_name:
            raise ValueError("--goal and --goal-name: give one of them, not both")
        if args.goal:
            goal = parse_point("goal", args.goal)
        elif args.goal_name:
            goal = args.goal_name
            world.goal(goal)
        else:
            raise ValueError(f"--goal-name: required (or --goal), one of {sorted(world.goals)}")
        start = parse_point("start", args.start) if args.start else None
        config = LwallConfig(max_time=args.max_time)
    except (ValueError, WorldError, GuidanceError) as exc:
        return fail(str(exc))
    if args.plant == "sitl":
        if args.baseline or args.start:
            return fail("--baseline and --start: only with --plant model (the SITL takes off "
                        "to the world's start)")
        return _run_sitl(args, world, goal)
    variants = [Variant.FULL] + ([Variant.GREEDY] if args.baseline else [])
    runs = {}
    try:
        for v in variants:
            print(f"flying {v.value} to {args.goal_name or args.goal} in {world.name}", flush=True)
            run = fly(goal, v, config, world=world, start_ned=start,
                      progress=lambda line: print(line, flush=True))
            runs[v.value] = run
            arrival = f"{run.time_to_goal:.1f} s" if run.reached else "not reached"
            print(f"{v.value}: {arrival}, min clearance {run.min_clearance:.3f} m, "
                  f"{run.cover_time:.1f} s in cover, {run.n_plans} plan(s), MPC median "
                  f"{run.solve_stats.median:.2f} ms (p90 {run.solve_stats.p90:.2f}, max "
                  f"{run.solve_stats.max:.2f}), ticks {run.statuses}", flush=True)
    except GuidanceError as exc:
        return fail(str(exc))
    if args.json:
        report = {"world": world.name, "max_time_s": args.max_time,
                  "dt": config.stack.dt, "T": config.stack.T,
                  "vehicle_radius": config.stack.vehicle_radius,
                  "runs": {k: r.to_json() for k, r in runs.items()}}
        Path(args.json).write_text(json.dumps(report, indent=1))
    if args.png:
        draw(world, runs, args.png)
    return 0 if runs[Variant.FULL.value].reached else 1


def _run_sitl(args, world, goal) -> int:
    from guidance.errors import GuidanceError
    from guidance.stack import StackSettings
    from service.sitl_flight import FlightError, fly_sitl

    print(f"flying the SITL (f450, pose from {args.pose}) to {args.goal_name or args.goal} in "
          f"{world.name}", flush=True)
    try:
        run = fly_sitl(world, goal, StackSettings(), max_time=args.max_time,
                       pose_source=args.pose, progress=lambda line: print(line, flush=True))
    except (FlightError, GuidanceError) as exc:
        return fail(str(exc))
    arrival = f"{run.time_to_goal:.1f} s" if run.reached else "not reached"
    print(f"sitl: {arrival}, min clearance {run.min_clearance:.3f} m (radius {run.radius} m), "
          f"{run.collisions} collision(s), OFFBOARD kept {run.offboard_kept}, "
          f"ticks {run.statuses}", flush=True)
    if args.json:
        report = {"world": world.name, "max_time_s": args.max_time, "runs": {"sitl": run.to_json()}}
        Path(args.json).write_text(json.dumps(report, indent=1))
    if args.png:
        draw(world, {"sitl": run}, args.png)
    return 0 if run.reached and run.collisions == 0 else 1


def draw(world, runs, path) -> None:
    """Top (east right, north up) and side (north, height) views of the plan and the flights."""
    from service.draw import Marker, Track, top_side

    styles = {"full": ("tab:blue", "flown: planner + corridor + FMPC"),
              "greedy": ("tab:orange", "flown: FMPC alone"),
              "sitl": ("tab:purple", "flown on the SITL: planner + corridor + FMPC")}
    full = runs["full"] if "full" in runs else runs["sitl"]
    tracks = [Track(full.plan_ned, "tab:green", "plan (first)", dashed=True)] \
        if len(full.plan_ned) else []
    tracks += [Track(run.pos_ned, *styles[name]) for name, run in runs.items()]
    markers = [Marker(full.pos_ned[0], "tab:blue", "start"),
               Marker(full.goal_ned, "tab:red", "goal")]
    top_side(world, tracks, markers, path, title=f"{world.name}: top view, goal {full.goal_name}")
