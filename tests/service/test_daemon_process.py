"""``tacguide run`` and ``tacguide sitl`` as two processes over loopback UDP, in real time: from
the floor, take off, fly round the L-wall to the hidden goal with no collision, hold; SIGTERM
the daemon: it exits 0 within a second and the SITL's offboard-loss failsafe takes over. The
same on the Vicon stream. Judged from the SITL's own status lines and the daemon's tlog (read
back with pymavlink). Every wait is bounded; only 127.0.0.1."""

from __future__ import annotations

import json
import queue
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil

from common.world import box_clearance, load_world

pytestmark = [pytest.mark.network, pytest.mark.slow]

REPO = Path(__file__).resolve().parents[2]
WORLD = load_world("lwall_cage")
HIDDEN = WORLD.goal("hidden")
FLIGHT_TIMEOUT_S = 90.0  # link, warm-up, takeoff (~3 s), flight (~7 s), on a loaded machine


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Proc:
    """A child process whose output lines are read by a thread into a queue."""

    def __init__(self, args: list[str], stderr_to_stdout: bool = True):
        self.p = subprocess.Popen([sys.executable, "-m", "service.cli", *args], cwd=REPO,
                                  stdout=subprocess.PIPE, stdin=subprocess.DEVNULL,
                                  stderr=subprocess.STDOUT if stderr_to_stdout else
                                  subprocess.PIPE, text=True)  # fmt: skip
        self.lines: queue.Queue[str] = queue.Queue()
        self.all: list[str] = []
        streams = [self.p.stdout] + ([] if stderr_to_stdout else [self.p.stderr])
        for s in streams:
            threading.Thread(target=self._read, args=(s,), daemon=True).start()

    def _read(self, stream) -> None:
        for line in stream:
            self.lines.put(line.rstrip("\n"))

    def wait_for(self, pred, timeout: float) -> str:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            try:
                line = self.lines.get(timeout=0.1)
            except queue.Empty:
                if self.p.poll() is not None and self.lines.empty():
                    break
                continue
            self.all.append(line)
            if pred(line):
                return line
        tail = "\n".join(self.all[-15:])
        raise AssertionError(f"no matching line in {timeout} s; last lines:\n{tail}")

    def wait_mission_done(self, timeout: float) -> dict:
        """The daemon's "mission done" state event (its JSON), within ``timeout`` seconds."""
        line = self.wait_for(lambda s: (e := events(s)) is not None and e.get("event") == "state"
                             and "mission done" in e.get("reason", ""), timeout)  # fmt: skip
        return events(line)

    def drain(self) -> None:
        while not self.lines.empty():
            self.all.append(self.lines.get())

    def stop(self) -> None:
        if self.p.poll() is None:
            self.p.kill()
        self.p.wait(timeout=5)


def stop_all(*procs: Proc | None) -> None:
    """Stop every process started (a test's ``finally``: ``None`` where one never started)."""
    for p in procs:
        if p is not None:
            p.stop()


def events(line: str) -> dict | None:
    try:
        return json.loads(line)
    except ValueError:
        return None


def fly(tmp_path: Path, pose: str) -> None:
    port, mocap = free_port(), free_port()
    sitl = Proc(["sitl", "--world", "lwall_cage", "--mavlink", f"udpin:127.0.0.1:{port}",
                 "--mocap", f"udpout:127.0.0.1:{mocap}"])
    daemon = None
    try:
        sitl.wait_for(lambda s: "ready" in s, 120.0)
        args = ["run", "--world", "lwall_cage", "--goal", ",".join(map(str, HIDDEN)),
                "--mavlink", f"udpout:127.0.0.1:{port}", "--log-dir", str(tmp_path)]
        if pose == "vicon":  # the room frame of the cage's Tracker, as a user configures it
            room = WORLD.mocap
            cfg = tmp_path / "vicon.toml"
            cfg.write_text(f'[pose.vicon]\nroom_axes = "{room.axes}"\n'
                           f"room_origin_ned = {[float(v) for v in room.origin_ned]}\n")
            args += ["--pose", f"vicon:udpin:127.0.0.1:{mocap}", "--config", str(cfg)]
        daemon = Proc(args, stderr_to_stdout=False)
        daemon.wait_mission_done(FLIGHT_TIMEOUT_S)
        seen = [e["to"] for e in map(events, daemon.all) if e and e.get("event") == "state"]
        for state in ("arming", "taking_off", "streaming", "offboard", "flying", "holding"):
            assert state in seen, (state, seen)
        time.sleep(1.0)  # hold a moment at the goal
        t_term = time.monotonic()
        daemon.p.send_signal(signal.SIGTERM)
        code = daemon.p.wait(timeout=5)
        assert code == 0 and time.monotonic() - t_term < 1.0
        # the SITL notices the stream stopped (COM_OF_LOSS_T, 1 s) and fails safe
        line = sitl.wait_for(lambda s: "FAILSAFE" in s, 5.0)
        assert "collisions=0" in line
        if pose == "vicon":
            ev = int(line.split(" ev=")[1].split()[0])
            assert ev > 300  # forwarded as external vision at the mocap rate (100 Hz)
    finally:
        stop_all(daemon, sitl)
    (tlog,) = tmp_path.glob("*.tlog")
    log = mavutil.mavlink_connection(str(tlog))
    pos, stamps = [], []
    while (m := log.recv_match(type="LOCAL_POSITION_NED")) is not None:
        pos.append([m.x, m.y, m.z])
        stamps.append(m._timestamp)
    pos = np.array(pos)
    assert len(pos) > 200 and np.median(np.diff(stamps)) < 1 / 20  # 20 Hz or more
    assert np.linalg.norm(pos[-1] - HIDDEN) < 0.25
    assert box_clearance(WORLD, pos, 0.35).min() > 0.0  # no contact, from the vehicle's stream


def test_the_daemon_flies_the_sitl_round_the_wall_and_stops_on_sigterm(tmp_path):
    fly(tmp_path, "odometry")


def test_the_daemon_flies_on_the_vicon_stream(tmp_path):
    fly(tmp_path, "vicon")
