"""The daemon on zenoh, as processes on loopback: mid-flight a box appears on the vehicle's
route (a ROS 2 PointCloud2 serialised by rosbags, published on the daemon's map key); the daemon
replans round it and reaches the goal with no contact, and its state key shows the new map; a
goal published on the goal key redirects the flight, a malformed one gets a reply naming the
problem. The daemon and the test's publisher are zenoh clients of a router process
(``tacguide zenoh-router`` on 127.0.0.1; no zenohd ships on PyPI); every wait is bounded."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest

from common.world import Box, box_clearance, load_world
from tests.service.test_daemon_process import Proc, events, free_port
from tests.service.zenoh_fixtures import (
    Bus,
    Router,
    box_surface,
    daemon_client,
    ros_cloud,
    shut,
    tlog_positions,
)

pytestmark = [pytest.mark.network, pytest.mark.slow]

WORLD = load_world("lwall_cage")


def open_space(points: np.ndarray) -> np.ndarray:
    """Horizontal room (m) round each point: to the nearest box and the cage's side walls. A
    post put where it is above 0.9 m leaves a way round it (the vehicle's radius is 0.35 m)."""
    lo, hi = WORLD.bounds.min[:2], WORLD.bounds.max[:2]
    walls = np.minimum(points[:, :2] - lo, hi - points[:, :2]).min(axis=1)
    return np.minimum(box_clearance(WORLD, points, 0.0), walls)


def test_a_box_on_the_route_is_avoided_and_a_published_goal_redirects(tmp_path):
    port, zport = free_port(), free_port()
    router = Router(zport)
    sitl = Proc(["sitl", "--world", "lwall_cage", "--mavlink", f"udpin:127.0.0.1:{port}"])
    daemon = bus = None
    first, second = WORLD.goal("hidden"), WORLD.goal("open")  # round the wall, then back out
    try:
        sitl.wait_for(lambda s: "ready" in s, 120.0)
        daemon = daemon_client(tmp_path, port, zport, "t", first)
        daemon.wait_for(lambda s: (e := events(s)) is not None and
                        e.get("event") == "zenoh_session" and e["open"], 30.0)
        bus = Bus(router.endpoint, "t")
        # flying: the box goes on the global plan, 3 m of path ahead of the vehicle (the map
        # lands 0.3-1 s after the put on this loaded machine, at up to 2.5 m/s), where there is room
        bus.wait(lambda: bus.latest(lambda s: s["state"] == "flying"), 90.0, "flying")
        plan = np.array(bus.wait(lambda: bus.plans[-1] if bus.plans else None, 5.0,
                                 "the plan")["p_ned"])
        st = bus.latest()
        here = int(np.argmin(np.linalg.norm(plan - np.array(st["pose_ned"]), axis=1)))
        along = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(plan, axis=0), axis=1))])
        ahead = int(np.searchsorted(along, along[here] + 3.0))
        assert ahead < len(plan) - 5, "the plan ends too soon for a box ahead"
        centre = plan[ahead + int(np.argmax(open_space(plan[ahead:-5]) > 0.9))]
        lo, hi = centre - [0.15, 0.15, 0.6], centre + [0.15, 0.15, 0.6]  # a post
        new_box = Box(name="dropped", min=lo, max=hi)
        before = bus.latest()
        world_points = before["map_points"]
        assert before["map_age_s"] is None  # no zenoh map yet: the world alone
        bus.put("map/replace", ros_cloud(box_surface(lo, hi)))
        t_put = time.monotonic()
        after = bus.wait(lambda: bus.latest(lambda s: s["maps_applied"] >= 1), 10.0, "new map")
        assert after["map_age_s"] < time.monotonic() - t_put + 0.5  # the age dropped to now
        assert np.linalg.norm(np.array(after["pose_ned"]) - centre) > 1.0, (  # still ahead
            f"staged too late: pose {st['pose_ned']} at t={st['t']}, plan of t="
            f"{bus.plans[-1]['stamp']}, box at {centre.tolist()}; map in at t={after['t']} "
            f"with the vehicle at {after['pose_ned']}")
        daemon.wait_for(lambda s: (e := events(s)) is not None and e.get("event") == "plan"
                        and e.get("trigger") == "map_changed_near_plan", 10.0)
        bus.wait(lambda: bus.latest(lambda s: s["plans"] > before["plans"]), 5.0,
                 "the replan on the state key")
        daemon.wait_mission_done(40.0)
        # an empty cloud replaces the box (replace semantics: the world's walls stay)
        bus.put("map/replace", ros_cloud(np.zeros((0, 3))))
        cleared = bus.wait(lambda: next((s for s in reversed(bus.state)
                                         if s["maps_applied"] >= 2), None), 10.0, "cleared map")
        assert after["map_points"] > world_points == cleared["map_points"]
        # a malformed goal is refused with the reason; a good one redirects
        bus.put("goal", b'{"goal": [1, 2]}')
        bad = bus.wait(lambda: next((a for a in bus.acks if not a["accepted"]), None), 5.0,
                       "a refusal")
        assert "3" in bad["reason"] or "three" in bad["reason"]
        bus.put("goal", json.dumps({"goal": list(map(float, second)), "id": 7}).encode())
        ok = bus.wait(lambda: next((a for a in bus.acks if a.get("id") == 7), None), 5.0, "ack")
        assert ok["accepted"], ok
        bus.wait(lambda: next((s for s in reversed(bus.state[-3:]) if s["state"] == "holding"
                               and s["goal_ned"] == list(map(float, second))
                               and np.linalg.norm(np.array(s["pose_ned"]) - second) < 0.25),
                              None), 40.0, "arrival at the published goal")
        line = sitl.wait_for(lambda s: "collisions=" in s, 5.0)
        assert "collisions=0" in line
    finally:
        shut(daemon, bus, sitl, router)
    pos = tlog_positions(tmp_path)
    gaps = {b.name: float(b.distance(pos).min()) - 0.35 for b in (*WORLD.obstacles, new_box)}
    assert min(gaps.values()) > 0.0, f"the body came into a box: clearances {gaps}"
