"""The daemon on zenoh, as processes on loopback: mid-flight a box appears on the vehicle's
route (a ROS 2 PointCloud2 serialised by rosbags, published on the daemon's map key); the daemon
replans round it and reaches the goal with no contact, and its state key shows the new map; a
goal published on the goal key redirects the flight, a malformed one gets a reply naming the
problem. The two sessions are peers on 127.0.0.1 (no zenohd router ships on PyPI); every wait
is bounded."""

from __future__ import annotations

import json
import time
from dataclasses import replace

import numpy as np
import pytest
import zenoh
from rosbags.typesys import Stores, get_typestore

from common.world import Box, box_clearance, load_world
from service.zenoh_session import session_config
from tests.service.test_daemon_process import Proc, events, free_port

pytestmark = [pytest.mark.network, pytest.mark.slow]

WORLD = load_world("lwall_cage")
TS = get_typestore(Stores.ROS2_HUMBLE)
PC2 = "sensor_msgs/msg/PointCloud2"


def ros_cloud(points: np.ndarray, frame_id: str = "tacguide_ned") -> bytes:
    """A PointCloud2 (x, y, z float32) as rosbags serialises it, encapsulation header included."""
    rec = points.astype("<f4")
    PF, HEADER, TIME = (TS.types[k] for k in ("sensor_msgs/msg/PointField",
                                              "std_msgs/msg/Header", "builtin_interfaces/msg/Time"))
    msg = TS.types[PC2](
        header=HEADER(stamp=TIME(sec=1, nanosec=0), frame_id=frame_id), height=1,
        width=len(rec), fields=[PF(name=n, offset=4 * i, datatype=7, count=1)
                                for i, n in enumerate("xyz")],
        is_bigendian=False, point_step=12, row_step=12 * len(rec),
        data=np.frombuffer(rec.tobytes(), np.uint8), is_dense=True)
    return bytes(TS.serialize_cdr(msg, PC2))


def box_surface(lo, hi, spacing=0.05) -> np.ndarray:
    from guidance.obstacle_map import sample_box_surface

    return sample_box_surface(np.asarray(lo, float), np.asarray(hi, float), spacing)


class Bus:
    """The test's zenoh session: a client of the daemon's listening peer."""

    def __init__(self, port: int, vehicle: str):
        self.s = zenoh.open(session_config(connect=[f"tcp/127.0.0.1:{port}"]))
        self.v = vehicle
        self.state: list[dict] = []
        self.acks: list[dict] = []
        self._subs = [
            self.s.declare_subscriber(f"tacguide/{vehicle}/state", lambda smp: self.state.append(
                json.loads(smp.payload.to_bytes()))),
            self.s.declare_subscriber(f"tacguide/{vehicle}/goal/ack", lambda smp: self.acks.append(
                json.loads(smp.payload.to_bytes())))]

    def put(self, key: str, payload: bytes) -> None:
        self.s.put(f"tacguide/{self.v}/{key}", payload)

    def wait(self, cond, timeout: float, what: str):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            v = cond()
            if v:
                return v
            time.sleep(0.02)
        raise AssertionError(f"timed out waiting for {what}")

    def close(self):
        for s in self._subs:
            s.undeclare()
        self.s.close()


def test_a_box_on_the_route_is_avoided_and_a_published_goal_redirects(tmp_path):
    port, zport = free_port(), free_port()
    sitl = Proc(["sitl", "--world", "lwall_cage", "--mavlink", f"udpin:127.0.0.1:{port}"])
    daemon = bus = None
    open_goal, hidden = WORLD.goal("open"), WORLD.goal("hidden")
    try:
        sitl.wait_for(lambda s: "ready" in s, 120.0)
        daemon = Proc(["run", "--world", "lwall_cage", "--goal", ",".join(map(str, open_goal)),
                       "--mavlink", f"udpout:127.0.0.1:{port}", "--log-dir", str(tmp_path),
                       "--zenoh-listen", f"tcp/127.0.0.1:{zport}", "--vehicle", "t"],
                      stderr_to_stdout=False)
        daemon.wait_for(lambda s: (e := events(s)) is not None and
                        e.get("event") == "zenoh_session" and e["open"], 30.0)
        bus = Bus(zport, "t")
        # flying, and going somewhere: the box goes 1.2 m ahead of the vehicle, across its way
        st = bus.wait(lambda: next((s for s in reversed(bus.state) if s["state"] == "flying"
                                    and s["pose_ned"] is not None), None), 90.0, "flying")
        p0 = np.array(st["pose_ned"])
        time.sleep(0.5)
        p1 = np.array(bus.state[-1]["pose_ned"])
        heading = (p1 - p0) / max(np.linalg.norm(p1 - p0), 1e-6)
        centre = p1 + 1.2 * heading
        lo, hi = centre - [0.25, 0.25, 0.6], centre + [0.25, 0.25, 0.6]
        new_box = Box(name="dropped", min=lo, max=hi)
        bus.put("map/replace", ros_cloud(box_surface(lo, hi)))
        t_put = time.monotonic()
        after = bus.wait(lambda: next((s for s in reversed(bus.state)
                                       if s["maps_applied"] >= 1), None), 10.0, "the new map")
        assert after["map_age_s"] < time.monotonic() - t_put + 0.5  # the age dropped to now
        daemon.wait_for(lambda s: (e := events(s)) is not None and e.get("event") == "plan"
                        and e.get("trigger") != "new_goal", 10.0)
        daemon.wait_for(lambda s: (e := events(s)) is not None and e.get("event") == "state" and
                        "mission done" in e.get("reason", ""), 40.0)
        # a malformed goal is refused with the reason; a good one redirects
        bus.put("goal", b'{"goal": [1, 2]}')
        bad = bus.wait(lambda: next((a for a in bus.acks if not a["accepted"]), None), 5.0,
                       "a refusal")
        assert "3" in bad["reason"] or "three" in bad["reason"]
        bus.put("goal", json.dumps({"goal": list(map(float, hidden)), "id": 7}).encode())
        ok = bus.wait(lambda: next((a for a in bus.acks if a.get("id") == 7), None), 5.0, "ack")
        assert ok["accepted"], ok
        bus.wait(lambda: next((s for s in reversed(bus.state[-3:]) if s["state"] == "holding"
                               and s["goal_ned"] == list(map(float, hidden))
                               and np.linalg.norm(np.array(s["pose_ned"]) - hidden) < 0.25),
                              None), 40.0, "arrival at the published goal")
        line = sitl.wait_for(lambda s: "collisions=" in s, 5.0)
        assert "collisions=0" in line
    finally:
        if bus is not None:
            bus.close()
        for p in (daemon, sitl):
            if p is not None:
                p.stop()
    from pymavlink import mavutil

    (tlog,) = tmp_path.glob("*.tlog")
    log = mavutil.mavlink_connection(str(tlog))
    pos = []
    while (m := log.recv_match(type="LOCAL_POSITION_NED")) is not None:
        pos.append([m.x, m.y, m.z])
    pos = np.array(pos)
    with_box = replace(WORLD, obstacles=(*WORLD.obstacles, new_box))
    gap = box_clearance(with_box, pos, 0.35).min()  # the body clear of every box, the new too
    assert gap > 0.0, f"the body came {-gap:.2f} m into a box"
