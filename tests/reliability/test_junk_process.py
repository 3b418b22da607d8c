"""Junk over loopback during a real-process flight: ``tacguide sitl`` and ``tacguide run``
(udpin: it must answer only the address the vehicle's frames come from) fly the L-wall hidden
goal while a third socket sends 3,000 junk datagrams (tests/reliability/junk.py, every kind) to
each one's port. The flight completes with no collision; the SITL counts what it dropped; the
junk socket never receives a byte from the daemon (the link was not redirected to it)."""

from __future__ import annotations

import socket
import time

import numpy as np
import pytest
from pymavlink import mavutil

from common.world import box_clearance, load_world
from tests.reliability.junk import KINDS, SPOOFS, Junk
from tests.reliability.procs import HIDDEN, Flight

pytestmark = [pytest.mark.network, pytest.mark.slow]
WORLD = load_world("lwall_cage")
N_JUNK = 3000  # to each side


def fly_with_junk(tmp_path, kinds_to_daemon):
    f = Flight(tmp_path)
    junk_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    junk_sock.bind(("127.0.0.1", 0))
    junk_sock.setblocking(False)
    from_daemon = from_sitl = 0
    try:
        f.start()
        f.wait_state(lambda e: e["to"] == "waiting_for_pose", 60.0)
        to_vehicle, to_daemon = Junk(11, "vehicle"), Junk(12, "companion", kinds_to_daemon)
        t0 = time.monotonic()
        for i in range(N_JUNK):
            junk_sock.sendto(to_daemon.next()[1], ("127.0.0.1", f.daemon_port))
            junk_sock.sendto(to_vehicle.next()[1], ("127.0.0.1", f.sitl_port))
            if i % 3 == 2:
                time.sleep(0.01)  # ~300 datagrams/s a side: over the takeoff and the flight
            while True:
                try:
                    _, src = junk_sock.recvfrom(65536)
                except BlockingIOError:
                    break
                if src[1] == f.sitl_port:
                    from_sitl += 1  # the SITL answers every peer on its udpin port, as PX4 does
                else:
                    from_daemon += 1
        spread = time.monotonic() - t0
        f.done(120.0)
        status = f.sitl_line(timeout=5.0)
        time.sleep(0.5)
        while True:
            try:
                _, src = junk_sock.recvfrom(65536)
            except BlockingIOError:
                break
            from_daemon += src[1] != f.sitl_port
    finally:
        f.stop()
        junk_sock.close()
    print(f"\n{N_JUNK} junk datagrams a side over {spread:.1f} s; SITL dropped "
          f"{status['dropped']}; to the junk socket: {from_daemon} from the daemon, "
          f"{from_sitl} from the SITL")
    assert status["collisions"] == 0 and status["mode"] == "OFFBOARD"
    assert sum(status["dropped"].values()) > N_JUNK // 4  # counted (the rest: valid, refused)
    log = mavutil.mavlink_connection(str(f.tlog()))
    pos = []
    while (m := log.recv_match(type="LOCAL_POSITION_NED")) is not None:
        pos.append([m.x, m.y, m.z])
    pos = np.array(pos)
    assert np.linalg.norm(pos[-1] - HIDDEN) < 0.25
    assert box_clearance(WORLD, pos, 0.35).min() > 0.0
    return from_daemon


def test_junk_on_both_ports_neither_stops_nor_redirects_the_flight(tmp_path):
    kinds = tuple(k for k in KINDS if k not in SPOOFS)
    assert fly_with_junk(tmp_path, kinds) == 0  # never redirected: not one datagram


def test_spoofed_vehicle_frames_do_not_redirect_an_unsigned_udpin_link(tmp_path):
    assert fly_with_junk(tmp_path, SPOOFS) == 0
