"""The daemon killed with SIGKILL mid-flight (real processes, loopback): the SITL's offboard-
loss failsafe (COM_OF_LOSS_T = 1 s, then COM_OBL_RC_ACT = Hold) takes over within
COM_OF_LOSS_T plus a telemetry period and holds the vehicle where it was; a restarted daemon
picks the flying vehicle up where it is (no second takeoff) and finishes the mission. Judged
from a ground station's view of the vehicle's own telemetry (STATUSTEXT, LOCAL_POSITION_NED,
EXTENDED_SYS_STATE) on the SITL's second port."""

from __future__ import annotations

import signal
import time

import numpy as np
import pytest

from common.world import load_world
from tests.reliability.procs import HIDDEN, Flight, Listener, events

pytestmark = [pytest.mark.network, pytest.mark.slow]
WORLD = load_world("lwall_cage")
COM_OF_LOSS_T = 1.0


def test_sigkill_mid_flight_the_sitl_holds_and_a_restarted_daemon_finishes(tmp_path):
    f = Flight(tmp_path)
    gcs = None
    try:
        f.start_sitl()
        gcs = Listener(f.sitl_port)
        f.start_daemon()
        f.wait_state(lambda e: e["to"] == "flying", 90.0)
        time.sleep(1.5)  # well on the way round the wall
        f.daemon.p.send_signal(signal.SIGKILL)
        t_kill = time.monotonic()
        f.daemon.p.wait(timeout=5)
        deadline = t_kill + 5.0
        while time.monotonic() < deadline and not [
                m for _, m in gcs.of("STATUSTEXT", t_kill) if "Failsafe" in m.text]:
            time.sleep(0.02)
        texts = [(t, m.text) for t, m in gcs.of("STATUSTEXT", t_kill) if "Failsafe" in m.text]
        assert texts, "no failsafe text within 5 s"
        t_fs = texts[0][0] - t_kill
        pos_at_fs = np.array([[m.x, m.y, m.z] for t, m in gcs.of("LOCAL_POSITION_NED")
                              if t <= texts[0][0]][-1])
        time.sleep(4.2)  # the vehicle holds: where is it, and how still, once it has braked
        after = np.array([[m.x, m.y, m.z, m.vx, m.vy, m.vz] for _, m in
                          gcs.of("LOCAL_POSITION_NED", texts[0][0] + 3.0)])
        drift = np.linalg.norm(after[:, :3] - after[0, :3], axis=1).max()
        speed = np.linalg.norm(after[:, 3:], axis=1).max()
        t_restart = time.monotonic()
        second = f.start_daemon()
        picked = f.wait_state(lambda e: e["to"] in ("streaming", "offboard", "arming"), 90.0,
                              second)
        e_done = f.done(120.0)
        t_done = time.monotonic() - t_restart
        second.drain()
        states = [e["to"] for e in map(events, second.all) if e and e.get("event") == "state"]
        time.sleep(0.5)
        final = gcs.of("LOCAL_POSITION_NED")[-1][1]
        status = f.sitl_line(timeout=5.0)
    finally:
        if gcs is not None:
            gcs.close()
        f.stop()
    print(f"\nSIGKILL -> failsafe text {t_fs:.2f} s (COM_OF_LOSS_T {COM_OF_LOSS_T:g} s) at "
          f"{np.round(pos_at_fs, 2).tolist()}; held: drift {drift:.3f} m, speed <= "
          f"{speed:.3f} m/s over 1 s; restarted: {picked['reason']!r}, mission done "
          f"{t_done:.1f} s after the restart; states {states}")
    # the loss is timed from the last setpoint, up to one 20 ms stream period before the kill
    assert COM_OF_LOSS_T - 0.02 - 0.01 <= t_fs <= COM_OF_LOSS_T + 0.3
    # holding still 3-4 s after the failsafe (braked from ~2 m/s within ~2 s at its limits)
    assert drift < 0.1 and speed < 0.15
    assert picked["to"] == "streaming" and "picked up in the air" in picked["reason"]
    assert "arming" not in states and "taking_off" not in states  # no second takeoff
    assert "mission done" in e_done["reason"]
    assert np.linalg.norm(np.array([final.x, final.y, final.z]) - HIDDEN) < 0.25
    assert status["collisions"] == 0 and status["mode"] == "OFFBOARD"
