"""The demo's scenes flown by the daemon's core in simulated time (no processes, no load).

    fly_scene(scene, kind) -> dict   one flight (``service.sitl_flight.fly_sitl``: DaemonCore
                                     on the SITL's clock, the stack the daemon builds for the
                                     flight's --cover), judged by the demo's own definitions
                                     (service/demo/metrics.py) on the true positions per tick;
                                     ``plan_time_to_goal_s`` is the same window on the first
                                     plan itself (what a vehicle flying it exactly would take)
    python -m service.demo.simulated [SCENE ...]   the table, tactical against baseline

For iterating on the guidance: deterministic and a few seconds a flight, where ``tacguide demo``
takes minutes and measures the machine's load too. The track is the simulator's position
sampled once a tick (10 Hz), not the tlog's stream, so the figures differ from the demo's by
up to a sample.
"""

from __future__ import annotations

import sys
from dataclasses import replace

import numpy as np

from common.world import load_world
from service.daemon.build import stack_settings
from service.daemon.config import DaemonConfig
from service.demo.metrics import COVER_M, RADIUS_M, Track, _window, obstacle_distance
from service.demo.scenes import SCENES, Scene, flights, scene_named

PLAN_STEP_S = 0.05  # the first plan as SitlFlight samples it


def fly_scene(scene: Scene, kind: str) -> dict:
    """Fly ``scene``'s ``kind`` flight ("tactical" or "baseline"); the demo's figures."""
    from service.sitl_flight import fly_sitl

    cover = dict(flights(scene))[kind]
    cfg = DaemonConfig()
    world = load_world(scene.world)
    settings = stack_settings(replace(cfg, guidance=replace(cfg.guidance, cover=cover)),
                              world.observers)
    goal = world.goal(scene.goal_name)
    f = fly_sitl(world, goal, settings, max_time=scene.time_limit_s, hold_time=0.5,
                 observers=world.observers)
    tr = Track(f.time_s, f.pos_ned)
    i0, i1 = _window(world, goal, tr, scene.time_limit_s)
    plan = Track(np.arange(len(f.plan_ned)) * PLAN_STEP_S, f.plan_ned)
    j0, j1 = _window(world, goal, plan, scene.time_limit_s)
    end = len(tr.t) - 1 if i1 is None else i1
    t, p = tr.t[i0:end + 1], tr.pos_ned[i0:end + 1]
    dt, dist = np.diff(t), obstacle_distance(world, p)[:-1]
    flight_s = float(t[-1] - t[0])
    return {
        "time_to_goal_s": None if i1 is None else round(flight_s, 2),
        "cover_fraction": round(float(dt[dist <= COVER_M].sum()) / flight_s, 3),
        "mean_obstacle_distance_m": round(float((dist * dt).sum() / dt.sum()), 3),
        "min_clearance_m": round(float((obstacle_distance(world, f.pos_ned) - RADIUS_M).min()),
                                 3),
        "collisions": f.collisions,
        "plan_s": round(float(len(f.plan_ned) - 1) * PLAN_STEP_S, 2),
        "plan_time_to_goal_s": None if j1 is None else round(float(plan.t[j1] - plan.t[j0]), 2),
    }


def table(scenes) -> str:
    rows = ["| scene | flight | time to goal (s) | cover fraction | mean distance (m) | "
            "min clearance (m) | collisions | its plan's time (s) | ratio |", "|" + " --- |" * 9]
    for s in scenes:
        m = {k: fly_scene(s, k) for k in ("tactical", "baseline")}
        t, b = m["tactical"]["time_to_goal_s"], m["baseline"]["time_to_goal_s"]
        ratio = f"{t / b:.2f}" if t and b else "-"
        for k, f in m.items():
            rows.append(f"| {s.name} | {k} | {f['time_to_goal_s']} | {f['cover_fraction']} | "
                        f"{f['mean_obstacle_distance_m']} | {f['min_clearance_m']} | "
                        f"{f['collisions']} | {f['plan_time_to_goal_s']} | "
                        f"{ratio if k == 'tactical' else ''} |")
    return "\n".join(rows)


if __name__ == "__main__":
    names = sys.argv[1:]
    print(table([scene_named(n) for n in names] if names else SCENES))
