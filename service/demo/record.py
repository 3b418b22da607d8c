"""A scene's metrics.json: what it names, and its figures recomputed from those files alone.

    describe(scene, world_source, flown) -> dict     the file's content after the flights
    recompute(meta, scene_dir) -> dict               {"flights": {kind: {"metrics": ...}},
                                                      "comparison": {...}} from the recordings
    differences(stored, fresh, where="") -> [str]    every figure that differs, by its path

Layout of ``out/<scene>/``: world.json (the world the SITL flew, copied), {kind}.tlog (the
baseline's is baseline.tlog), sitl-{kind}.log, daemon-{kind}.log, <scene>.png, metrics.json.
The comparison is tactical over baseline: time in cover (s) and time to goal; with observers
also the seconds seen and the integrated detection rate.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from common.world import load_world
from service.demo.metrics import ARRIVE_M, COVER_M, RADIUS_M, flight_metrics


def describe(scene, world_source: str, flown: dict) -> dict:
    world = load_world(world_source)
    return {
        "scene": scene.name, "title": scene.title, "world": "world.json",
        "world_source": world_source, "goal_name": scene.goal_name,
        "goal_ned": world.goal(scene.goal_name).tolist(), "time_limit_s": scene.time_limit_s,
        "radius_m": RADIUS_M, "arrive_m": ARRIVE_M, "cover_m": COVER_M,
        "picture": f"{scene.name}.png",
        "flights": {kind: {"tlog": f.tlog.name, "sitl_log": f.sitl_log.name,
                           "daemon_log": f.daemon_log.name, "outcome": f.outcome,
                           "wall_s": round(f.wall_s, 1)} for kind, f in flown.items()},
    }


def recompute(meta: dict, scene_dir: Path) -> dict:
    world = load_world(scene_dir / meta["world"])
    goal = np.asarray(meta["goal_ned"], float)
    flights = {}
    for kind, f in meta["flights"].items():
        flights[kind] = {"metrics": flight_metrics(
            world, goal, scene_dir / f["tlog"], scene_dir / f["sitl_log"],
            scene_dir / f["daemon_log"], meta["time_limit_s"])}
    out = {"flights": flights}
    if {"tactical", "baseline"} <= set(flights):
        t, b = flights["tactical"]["metrics"], flights["baseline"]["metrics"]
        out["comparison"] = {
            "cover_time_ratio": _ratio(t["cover_s"], b["cover_s"]),
            "time_to_goal_ratio": _ratio(t["time_to_goal_s"], b["time_to_goal_s"]),
            "mean_distance_ratio": _ratio(t["mean_obstacle_distance_m"],
                                          b["mean_obstacle_distance_m"]),
        }
        if "exposure" in t and "exposure" in b:
            out["comparison"]["seen_time_ratio"] = _ratio(t["exposure"]["time_visible"],
                                                          b["exposure"]["time_visible"])
            out["comparison"]["detection_rate_ratio"] = _ratio(
                t["exposure"]["integrated_rate"], b["exposure"]["integrated_rate"])
    return out


def _ratio(a, b):
    if a is None or b is None:
        return None
    return round(a / b, 3) if b else (None if not a else math.inf)


def merge(meta: dict, fresh: dict) -> dict:
    out = {**meta, "flights": {k: {**meta["flights"][k], **fresh["flights"][k]}
                               for k in meta["flights"]}}
    if "comparison" in fresh:
        out["comparison"] = fresh["comparison"]
    return out


def differences(stored, fresh, where: str = "") -> list[str]:
    """Paths (a.b.c) where ``fresh`` differs from ``stored``, for the keys ``fresh`` has."""
    if isinstance(fresh, dict):
        if not isinstance(stored, dict):
            return [f"{where}: expected an object"]
        out = []
        for k, v in fresh.items():
            path = f"{where}.{k}" if where else k
            if k not in stored:
                out.append(f"{path}: missing (recomputed {v!r})")
            else:
                out += differences(stored[k], v, path)
        return out
    if isinstance(fresh, float) and isinstance(stored, (int, float)) \
            and not isinstance(stored, bool):
        if math.isclose(stored, fresh, rel_tol=1e-9, abs_tol=1e-9) or stored == fresh:
            return []
    elif stored == fresh and type(stored) is type(fresh):
        return []
    return [f"{where}: {stored!r} in the file, {fresh!r} from the recordings"]
