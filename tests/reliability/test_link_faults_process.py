"""A poor MAVLink link between processes: ``tacguide sitl --link-loss 0.2 --link-latency 0.05``
(20 % of the datagrams lost and 50 ms of delay, each way) and ``tacguide run`` fly the L-wall
hidden goal. The daemon measures the link (TIMESYNC round trip, the share of its requests
never answered), predicts the setpoint over the way back, and slows down while the link is
poor; the flight reaches the goal in OFFBOARD with no contact with the walls' reach: the SITL
counts no collision, and the clearance of every position the daemon logged (the tlog's
LOCAL_POSITION_NED, the vehicle's own estimate) beyond the vehicle's 0.35 m radius stays
positive. The daemon's "figures" events show the link quality it measured."""

from __future__ import annotations

import numpy as np
import pytest
from pymavlink import mavutil

from common.world import box_clearance, load_world
from tests.reliability.procs import HIDDEN, Flight, events

pytestmark = [pytest.mark.network, pytest.mark.slow]
WORLD = load_world("lwall_cage")
DEBUG = '[log]\nlevel = "debug"\n'
LOSS, LATENCY_S = 0.2, 0.05


def fly_poor_link(tmp_path) -> dict:
    f = Flight(tmp_path, config=DEBUG,
               sitl_args=["--link-loss", str(LOSS), "--link-latency", str(LATENCY_S)])
    try:
        f.start()
        f.done(150.0)
        status = f.sitl_line(timeout=5.0)
    finally:
        f.stop()
        for p in (f.daemon, f.sitl):
            if p is not None:
                p.drain()
        (tmp_path / "daemon.out").write_text("\n".join(f.daemon.all if f.daemon else []))
        (tmp_path / "sitl.out").write_text("\n".join(f.sitl.all if f.sitl else []))
    figures = [e for e in map(events, f.daemon.all) if e and e.get("event") == "figures"]
    log = mavutil.mavlink_connection(str(f.tlog()))
    pos = []
    while (m := log.recv_match(type="LOCAL_POSITION_NED")) is not None:
        pos.append([m.x, m.y, m.z])
    pos = np.array(pos)
    return {"status": status, "figures": figures, "pos": pos,
            "clearance": float(box_clearance(WORLD, pos, 0.35).min())}


def test_twenty_percent_loss_and_50_ms_each_way_keeps_the_walls_reach(tmp_path):
    r = fly_poor_link(tmp_path)
    link = [e["link"] for e in r["figures"] if e.get("link")]
    print(f"\nmin clearance {r['clearance']:.3f} m; collisions {r['status']['collisions']}; "
          f"at {r['status']['pos']}; "
          f"link measured (last): {link[-1] if link else None}")
    assert r["status"]["collisions"] == 0 and r["status"]["mode"] == "OFFBOARD"
    # the SITL's own position a moment after "mission done" (the daemon judged its 0.25 m on
    # a pose ~0.1 s old, and holds there since)
    assert np.linalg.norm(np.array(r["status"]["pos"]) - HIDDEN) < 0.3
    assert r["clearance"] > 0.0
