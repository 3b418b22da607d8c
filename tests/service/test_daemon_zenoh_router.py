"""The flight never waits for zenoh (issue 13 "Faults during flight"), as processes on loopback:
``tacguide zenoh-router``, ``tacguide sitl``, ``tacguide run`` (a zenoh client of the router) and
``tacguide publish-map`` (a client too, 2 Hz). Mid-flight the publisher is SIGKILLed: the daemon
flies on, its state key's map age growing; then the router is SIGKILLed: the daemon flies on to
the goal on the last map (its point count unchanged) with no collision; the router restarted on
the same port: the daemon's session reconnects by itself (a ``zenoh_links`` event with the
router back) and takes a new map (the map age drops, maps applied +1). Judged from the daemon's
log, the SITL's status line and the tlog against the world's boxes. The router command on its
own: it routes between two clients, counts them, stops on SIGTERM; a port in use is one line
and exit 2. Every wait is bounded."""

from __future__ import annotations

import time

import numpy as np
import pytest

from common.world import box_clearance, load_world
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

pytestmark = pytest.mark.network

WORLD = load_world("lwall_cage")
HIDDEN = WORLD.goal("hidden")
POST = (np.array([11.0, 5.2, -1.5]), np.array([11.4, 5.6, 0.0]))  # a far corner, off the route


def _event(name: str, **match):
    def pred(line: str) -> bool:
        e = events(line)
        return bool(e and e.get("event") == name and all(e.get(k) == v
                                                          for k, v in match.items()))
    return pred


def test_the_router_command_routes_counts_its_clients_and_stops_on_sigterm():
    import zenoh

    from service.zenoh_session import session_config

    port = free_port()
    router = Router(port)
    got = []
    try:
        with zenoh.open(session_config(connect=[router.endpoint])) as a, \
                zenoh.open(session_config(connect=[router.endpoint])) as b:
            sub = b.declare_subscriber("t/x", lambda smp: got.append(smp.payload.to_bytes()))
            router.proc.wait_for(lambda s: "clients=2" in s, 5.0)
            pub = a.declare_publisher("t/x")
            end = time.monotonic() + 5.0
            while not pub.matching_status.matching and time.monotonic() < end:
                time.sleep(0.02)
            pub.put(b"through the router")
            end = time.monotonic() + 5.0
            while not got and time.monotonic() < end:
                time.sleep(0.02)
            sub.undeclare()
        assert got == [b"through the router"]  # clients reach each other only via a router
        second = Proc(["zenoh-router", "--listen", router.endpoint])
        line = second.wait_for(lambda s: "error" in s, 20.0)
        assert second.p.wait(timeout=5) == 2 and "cannot listen" in line and str(port) in line
        t0 = time.monotonic()
        assert router.stop() == 0 and time.monotonic() - t0 < 2.0
        router.proc.wait_for(lambda s: "zenoh-router: stopped" in s, 2.0)
    finally:
        router.stop()


@pytest.mark.slow
def test_publisher_and_router_die_mid_flight_and_the_router_comes_back(tmp_path):
    port, zport = free_port(), free_port()
    np.save(tmp_path / "post.npy", box_surface(*POST))
    router = Router(zport)
    sitl = Proc(["sitl", "--world", "lwall_cage", "--mavlink", f"udpin:127.0.0.1:{port}"])
    daemon = publisher = bus = None
    try:
        sitl.wait_for(lambda s: "ready" in s, 120.0)
        daemon = daemon_client(tmp_path, port, zport, "r", HIDDEN)
        daemon.wait_for(_event("zenoh_session", open=True), 30.0)
        bus = Bus(router.endpoint, "r")
        publisher = Proc(["publish-map", "--file", str(tmp_path / "post.npy"), "--connect",
                          router.endpoint, "--vehicle", "r", "--rate", "2", "--count", "0"])
        flying = bus.wait(lambda: bus.latest(lambda s: s["state"] == "flying" and
                                             s["maps_applied"] >= 1), 90.0, "flying with a map")
        # (c) the map publisher dies: the flight goes on, the map ages
        publisher.p.kill()
        publisher.p.wait(timeout=5)
        t_dead = time.monotonic()
        last = bus.wait(lambda: bus.latest(lambda s: s["t"] > flying["t"] + 1.0), 5.0, "state")
        assert last["state"] in ("flying", "holding") and last["map_age_s"] > 0.9
        # (b) the router dies: no state reaches us any more, the daemon flies on regardless
        points_then, applied_then = last["map_points"], last["maps_applied"]
        router.kill()
        daemon.wait_for(_event("zenoh_links", routers=0), 5.0)
        daemon.wait_mission_done(40.0)
        assert time.monotonic() - t_dead > 1.0
        # the router back on the same port: the session reconnects by itself, a new map lands
        router = Router(zport)
        daemon.wait_for(_event("zenoh_links", routers=1), 20.0)
        back = bus.wait(lambda: bus.latest(lambda s: s["t"] > last["t"] + 2.0), 20.0,
                        "state through the new router")
        assert back["map_points"] == points_then and back["maps_applied"] == applied_then
        assert back["map_age_s"] > 2.0  # the last map, still in force, older
        bus.put("map/replace", ros_cloud(box_surface(POST[0] - 0.1, POST[1])))
        fresh = bus.wait(lambda: bus.latest(lambda s: s["maps_applied"] == applied_then + 1),
                         10.0, "the new map")
        assert fresh["map_age_s"] < 1.0 < back["map_age_s"]  # the age dropped
        assert fresh["map_points"] > points_then  # the post, a little larger
        line = sitl.wait_for(lambda s: "collisions=" in s, 5.0)
        assert "collisions=0" in line
    finally:
        shut(daemon, bus, publisher, sitl, router)
    seen = [e for e in map(events, daemon.all) if e and e.get("event") == "state"]
    assert not [e for e in seen if e["to"] in ("failsafe", "landing")], seen
    pos = tlog_positions(tmp_path)
    assert np.linalg.norm(pos[-1] - HIDDEN) < 0.25
    assert box_clearance(WORLD, pos, 0.35).min() > 0.0
