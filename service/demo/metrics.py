"""A demo flight's figures, recomputed from what the processes recorded, never from their state.

    Track.from_tlog(path)                     the vehicle's LOCAL_POSITION_NED stream (its own
                                              clock, time_boot_ms) read back with pymavlink
    obstacle_distance(world, p)  (K,) m       centre to the nearest obstacle: the world's boxes,
                                              and a walled room's four side walls
    flight_metrics(world, goal, track, sitl_log, daemon_log, time_limit_s) -> dict

Definitions (the numbers metrics.json carries):
    departure      first sample farther than DEPART_M horizontally from the world's start
    reached        a sample within ARRIVE_M (3-D) of the goal, at most time_limit_s after departure
    time_to_goal   departure to that first sample, s; the flight window is [departure, arrival]
                   (to the end of the log when not reached)
    path_m         length of the polyline over the flight window
    min_clearance  min over the whole log of obstacle_distance - RADIUS_M (the body, not the centre)
    cover_*        over the flight window, time-weighted (each sample holds until the next):
                   fraction and seconds with the centre within COVER_M of an obstacle, and the
                   mean distance to the nearest obstacle
    over_wall      samples whose top-view position lies over a box's footprint, and the lowest
                   height of the centre there minus the box's top (m; None: never over one)
    collisions     the SITL's own count, from its last status line (``collisions=N``)
    ticks          the daemon's per-second ``figures`` events inside the flight window: median of
                   the per-second medians, largest per-second p99, largest maximum (ms), misses
                   counted in the window (difference of the daemon's cumulative counter), and
                   the pose-stale brakes and plans logged in the window
    planner        the daemon's ``plan`` events in the window: each plan's ms (goal field and
                   search, on the planner's thread), expansions, segments and duration (s)
    corridor       the region's share of each tick, from the ``figures`` events' ``corridor``
                   summaries in the window: median of medians, largest p99, largest max (ms);
                   None for a log from before the daemon reported it
    exposure       (worlds with observers only, issue 14) over the flight window, sampled from
                   the observers' visibility fields of the world's own map with the vehicle's
                   ball (guidance.visibility): seconds visible to at least one observer,
                   fractions of time and path visible, the integrated detection rate and the
                   probability of detection, the longest continuous exposure (s)

Why the side walls only: as guidance/scenarios/box.py, the floor and ceiling of the room are
not cover (a point 1 m up would otherwise be "in cover" of the floor everywhere).
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from common.world import World
from guidance.scenarios.window import ARRIVE_M, DEPART_M, flight_window  # noqa: F401 (re-export)

RADIUS_M = 0.35  # the F450's collision radius (sitl/vehicles f450), in the guidance too
COVER_M = 1.0
VEHICLE = (1, 1)  # system, component of the autopilot: its frames, not ours, in the tlog


class MetricsError(ValueError):
    """A recorded file is missing or does not hold what a flight records."""


@dataclass(frozen=True)
class Track:
    t: np.ndarray  # (K,) s, the vehicle's boot clock
    pos_ned: np.ndarray  # (K, 3) m

    @staticmethod
    def from_tlog(path: str | Path) -> Track:
        from pymavlink import mavutil

        path = Path(path)
        if not path.is_file():
            raise MetricsError(f"{path}: no such tlog")
        log = mavutil.mavlink_connection(str(path))
        t, pos = [], []
        try:
            while (m := log.recv_match(type="LOCAL_POSITION_NED")) is not None:
                if (m.get_srcSystem(), m.get_srcComponent()) != VEHICLE:
                    continue
                if t and m.time_boot_ms / 1e3 <= t[-1]:
                    continue  # a repeated or reordered sample
                t.append(m.time_boot_ms / 1e3)
                pos.append((m.x, m.y, m.z))
        finally:
            log.close()
        if len(t) < 2:
            raise MetricsError(f"{path}: fewer than two LOCAL_POSITION_NED samples")
        return Track(np.array(t), np.array(pos))


def obstacle_distance(world: World, p: np.ndarray) -> np.ndarray:
    p = np.atleast_2d(np.asarray(p, float))
    d = [b.distance(p) for b in world.obstacles]
    if world.walls:
        lo, hi = world.bounds.min[:2], world.bounds.max[:2]
        d.append(np.minimum(p[:, :2] - lo, hi - p[:, :2]).min(axis=1))
    if not d:
        raise MetricsError(f"world {world.name!r} has no obstacles to measure cover against")
    return np.min(np.stack(d), axis=0)


def _window(world: World, goal: np.ndarray, tr: Track, limit: float):
    """(departure, arrival) sample indices (guidance/scenarios/window.py)."""
    return flight_window(tr.t, tr.pos_ned, world.start, goal, limit)


def _over_wall(world: World, pos: np.ndarray) -> tuple[int, float | None]:
    count, lowest = 0, None
    for b in world.obstacles:
        inside = np.all((pos[:, :2] >= b.min[:2]) & (pos[:, :2] <= b.max[:2]), axis=1)
        if inside.any():
            count += int(inside.sum())
            above = float((-pos[inside, 2]).min() - (-b.min[2]))
            lowest = above if lowest is None else min(lowest, above)
    return count, lowest


def sitl_collisions(path: str | Path) -> int:
    found = re.findall(r"collisions=(\d+)", _read(path))
    if not found:
        raise MetricsError(f"{path}: no SITL status line with collisions=N")
    return int(found[-1])


def daemon_events(path: str | Path) -> list[dict]:
    out = []
    for line in _read(path).splitlines():
        line = line[line.find("{"):] if "{" in line else ""
        try:
            out.append(json.loads(line))
        except ValueError:
            continue
    return out


def _read(path: str | Path) -> str:
    try:
        return Path(path).read_text()
    except OSError as exc:
        raise MetricsError(f"{path}: cannot read ({exc.strerror})") from None


def _flight_window(events: list[dict]) -> tuple[float, float]:
    """The daemon's clock from the first ``flying`` state to the first arrival (inf: none)."""
    t0 = next((e["t"] for e in events if e.get("event") == "state" and e.get("to") == "flying"),
              None)
    if t0 is None:
        raise MetricsError("the daemon's log has no change to the flying state")
    t1 = next((e["t"] for e in events if e.get("event") == "arrived"), None)
    return t0, float("inf") if t1 is None else t1


def planner_figures(events: list[dict]) -> dict:
    """The plans the daemon logged in the flight window (their ``ms``: None in an old log)."""
    t0, t1 = _flight_window(events)
    plans = [e for e in events if e.get("event") == "plan" and t0 <= e["t"] <= t1]
    return {"plans": len(plans), "ms": [e.get("ms") for e in plans],
            "expansions": [e.get("expansions") for e in plans],
            "segments": [e.get("segments") for e in plans],
            "duration_s": [e.get("duration_s") for e in plans],
            "status": [e.get("status") for e in plans]}


def corridor_figures(events: list[dict]) -> dict | None:
    """The corridor's ms per tick in the flight window (None: the log does not carry it)."""
    t0, t1 = _flight_window(events)
    c = [e["corridor"] for e in events if e.get("event") == "figures"
         and t0 < e["t"] <= t1 + 1.0 and e.get("corridor", {}).get("n")]
    if not c:
        return None
    return {"median_ms": float(np.median([x["median_ms"] for x in c])),
            "p99_ms": max(x["p99_ms"] for x in c), "max_ms": max(x["max_ms"] for x in c),
            "ticks": sum(x["n"] for x in c)}


def tick_figures(events: list[dict]) -> dict:
    """The daemon's tick figures between the first ``flying`` state and the first arrival."""
    t0, t1 = _flight_window(events)
    figs = [e for e in events if e.get("event") == "figures"]
    before = [e["misses"] for e in figs if e["t"] <= t0]
    inside = [e for e in figs if t0 < e["t"] <= t1 + 1.0]  # the window that holds the arrival
    if not inside:
        raise MetricsError("the daemon's log has no figures events in the flight (log level "
                           "debug?)")
    comp = [e["compute"] for e in inside if e["compute"].get("n")]
    late = [e["late"] for e in inside if e["late"].get("n")]
    return {
        "compute_median_ms": float(np.median([c["median_ms"] for c in comp])),
        "compute_p99_ms": max(c["p99_ms"] for c in comp),
        "compute_max_ms": max(c["max_ms"] for c in comp),
        "late_max_ms": max(c["max_ms"] for c in late),
        "misses": inside[-1]["misses"] - (before[-1] if before else 0),
        "ticks": sum(c["n"] for c in comp),
        "pose_stale_brakes": sum(1 for e in events if e.get("event") == "brake"
                                 and t0 <= e["t"] <= t1 and "stale" in e.get("reason", "")),
        "plans": sum(1 for e in events if e.get("event") == "plan" and t0 <= e["t"] <= t1),
    }


def exposure_figures(world: World, t: np.ndarray, p: np.ndarray) -> dict | None:
    """The exposure of the samples (t, p) to the world's observers (None: it lists none)."""
    if not world.observers:
        return None
    from guidance.obstacle_map import ObstacleMap
    from guidance.visibility import DetectionModel, Visibility
    from guidance.visibility.exposure import trajectory_exposure

    omap = ObstacleMap.from_world(world, resolution=0.1, vehicle_radius=RADIUS_M)
    e = trajectory_exposure(Visibility.of(omap, world.observers), DetectionModel(), t, p)
    keep = ("time_visible", "fraction_time", "fraction_length", "integrated_rate", "p_detect",
            "longest_exposure")
    return {k: round(float(getattr(e, k)), 4) for k in keep}


def flight_metrics(world: World, goal: np.ndarray, tlog: Path, sitl_log: Path,
                   daemon_log: Path, time_limit_s: float) -> dict:
    tr = Track.from_tlog(tlog)
    goal = np.asarray(goal, float)
    i0, i1 = _window(world, goal, tr, time_limit_s)
    if i0 is None:
        raise MetricsError(f"{tlog}: the vehicle never left its start")
    end = len(tr.t) - 1 if i1 is None else i1
    t, p = tr.t[i0:end + 1], tr.pos_ned[i0:end + 1]
    dt = np.diff(t)
    dist = obstacle_distance(world, p)[:-1]
    flight_s = float(t[-1] - t[0])
    cover_s = float(dt[dist <= COVER_M].sum())
    n_over, lowest = _over_wall(world, p)
    events = daemon_events(daemon_log)
    exposure = exposure_figures(world, t, p)
    return {
        **({} if exposure is None else {"exposure": exposure}),
        "reached": i1 is not None,
        "time_to_goal_s": round(flight_s, 3) if i1 is not None else None,
        "flight_s": round(flight_s, 3),
        "path_m": round(float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()), 3),
        "final_error_m": round(float(np.linalg.norm(tr.pos_ned[-1] - goal)), 3),
        "min_clearance_m": round(float((obstacle_distance(world, tr.pos_ned) - RADIUS_M).min()),
                                 3),
        "cover_fraction": round(cover_s / flight_s, 4) if flight_s > 0 else 0.0,
        "cover_s": round(cover_s, 3),
        "mean_obstacle_distance_m": round(float((dist * dt).sum() / dt.sum()), 3),
        "max_obstacle_distance_m": round(float(dist.max()), 3),
        "over_wall_samples": n_over,
        "over_wall_min_height_above_top_m": None if lowest is None else round(lowest, 3),
        "max_height_m": round(float(-p[:, 2].min()), 3),
        "samples": int(len(tr.t)),
        "sample_rate_hz": round(float(1.0 / np.median(np.diff(tr.t))), 1),
        "collisions": sitl_collisions(sitl_log),
        "ticks": tick_figures(events),
        "planner": planner_figures(events),
        "corridor": corridor_figures(events),
    }
