"""``tacguide sitl`` and ``tacguide run`` with ``[site] enabled`` as two processes over loopback
UDP, in real time, on a small generated site written as a world file: both read the same boxes
(the SITL's collision check, the daemon's site map); the windows are built on the daemon's site
thread while it ticks. Judged from the SITL's own collision count, the daemon's events and the
vehicle's positions in its tlog against the world's boxes. Every wait is bounded; 127.0.0.1."""

from __future__ import annotations

import json
import signal
import time

import numpy as np
import pytest
from pymavlink import mavutil

from common.world import box_clearance, parse_world
from guidance.scenarios.site import generate_site, site_world
from tests.service.test_daemon_process import Proc, events, free_port, stop_all

pytestmark = [pytest.mark.network, pytest.mark.slow]

START, GOAL = (2.5, 2.5, -2.5), (27.5, 27.5, -3.0)  # 35 m across a 30 m site (seed 4)
FLIGHT_TIMEOUT_S = 150.0  # link, warm-up, the site map, takeoff, ~25 s of flight, loaded machine


def test_the_daemon_flies_a_generated_site_on_the_sitl_through_two_processes(tmp_path):
    site = generate_site(4, 30.0, block=14.0, street=6.0, border=4.0)
    data = site_world(site, "site4", START, {"far": GOAL})
    world_path = tmp_path / "site4.json"
    world_path.write_text(json.dumps(data))
    world = parse_world(data)
    cfg = tmp_path / "site.toml"
    cfg.write_text("[site]\nenabled = true\n")
    port = free_port()
    sitl = Proc(["sitl", "--world", str(world_path), "--mavlink", f"udpin:127.0.0.1:{port}"])
    daemon = None
    try:
        sitl.wait_for(lambda s: "ready" in s, 120.0)
        daemon = Proc(["run", "--world", str(world_path), "--config", str(cfg), "--goal",
                       ",".join(map(str, GOAL)), "--mavlink", f"udpout:127.0.0.1:{port}",
                       "--log-dir", str(tmp_path)], stderr_to_stdout=False)
        daemon.wait_mission_done(FLIGHT_TIMEOUT_S)
        daemon.p.send_signal(signal.SIGTERM)
        assert daemon.p.wait(timeout=5) == 0
        daemon.drain()
        line = sitl.wait_for(lambda s: "FAILSAFE" in s, 5.0)
        assert "collisions=0" in line
    finally:
        stop_all(daemon, sitl)
    evs = [e for e in map(events, daemon.all) if e]
    site_evs = [e for e in evs if e.get("event") == "site"]
    assert site_evs and site_evs[-1]["views"] >= 4, site_evs[-1:]  # scrolled on the way
    assert not [e for e in evs if e.get("event") == "error"], [e for e in evs
                                                                if e.get("event") == "error"]
    summary = next(e for e in evs if e.get("event") == "summary")
    (tlog,) = tmp_path.glob("*.tlog")
    log = mavutil.mavlink_connection(str(tlog))
    pos = []
    while (m := log.recv_match(type="LOCAL_POSITION_NED")) is not None:
        pos.append([m.x, m.y, m.z])
    pos = np.array(pos)
    assert np.linalg.norm(pos[-1] - np.array(GOAL)) < 0.3
    clearance = box_clearance(world, pos, 0.35)
    assert clearance.min() > 0.0
    print(f"\nsite processes: {site_evs[-1]['views']} windows, build "
          f"{site_evs[-1]['build_ms']} ms (last), min clearance {clearance.min():.3f} m, "
          f"compute {summary.get('compute')}, misses {summary.get('misses')}, "
          f"{time.strftime('%H:%M:%S')}")
