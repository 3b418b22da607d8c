"""``tacguide sitl`` start-up as a user meets it, on a fresh numba cache (NUMBA_CACHE_DIR a new
empty directory, so every kernel compiles): on the link within 2 s of the process start in
MAV_STATE_BOOT, heartbeating at 1 Hz while it compiles, arming refused with the reason, a
progress line, then STANDBY and armable. Real processes on 127.0.0.1, every wait bounded."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as M

from protocol.mavlink import MavlinkCodec

REPO = Path(__file__).resolve().parents[2]
FIRST_HEARTBEAT_S = 2.0  # issue 10: on the link within 2 s of start whatever the cache
READY_TIMEOUT_S = 240.0  # a cold compile on a busy machine (about 20-35 s measured)
LINK_LOST_S = 3.0  # clients declare the link lost about 3 s after the last heartbeat


class Gcs:
    """A ground station listening on a loopback port (the SITL's udpout link sends to it)."""

    def __init__(self):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.codec = MavlinkCodec(255, 190)
        self.vehicle = None  # the address the vehicle sends from (replies go there)
        self.texts: list[str] = []

    @property
    def port(self) -> int:
        return self.sock.getsockname()[1]

    def receive(self, seconds: float) -> list[tuple[float, object]]:
        out, end = [], time.monotonic() + seconds
        while time.monotonic() < end:
            try:
                data, self.vehicle = self.sock.recvfrom(4096)
            except TimeoutError:
                continue
            for msg in self.codec.parse(data):
                if msg.get_type() == "STATUSTEXT":
                    self.texts.append(msg.text)
                out.append((time.monotonic(), msg))
        return out

    def command(self, cmd: int, *params) -> int:
        """COMMAND_LONG, resent every 0.5 s as clients do; the ack's result (5 s bound)."""
        p = (list(params) + [0.0] * 7)[:7]
        for _ in range(10):
            self.sock.sendto(self.codec.pack(self.codec.mav.command_long_encode(
                1, 1, cmd, 0, *p)), self.vehicle)
            acks = [m for _, m in self.receive(0.5)
                    if m.get_type() == "COMMAND_ACK" and m.command == cmd]
            if acks:
                return acks[0].result
        raise AssertionError(f"no COMMAND_ACK for command {cmd}")

    def close(self):
        self.sock.close()


def spawn(gcs: Gcs, cache: Path) -> tuple[subprocess.Popen, float]:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
    t0 = time.monotonic()
    proc = subprocess.Popen(
        [sys.executable, "-m", "service.cli", "sitl", "--world", "lwall_cage", "--mavlink",
         f"udpout:127.0.0.1:{gcs.port}"], cwd=REPO, env=env, stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT, text=True)
    return proc, t0


def first_heartbeat(gcs: Gcs, proc: subprocess.Popen, t0: float):
    deadline = t0 + 10.0
    while time.monotonic() < deadline and proc.poll() is None:
        for at, msg in gcs.receive(0.05):
            if msg.get_type() == "HEARTBEAT" and msg.get_srcComponent() == 1:
                return at - t0, msg
    raise AssertionError("no heartbeat within 10 s of the start")


def stop(proc: subprocess.Popen) -> str:
    """SIGTERM (if still running) and its output; a second call returns ""."""
    if proc.stdout.closed:
        return ""
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    try:
        return proc.communicate(timeout=20)[0]
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.communicate(timeout=10)[0]


@pytest.fixture
def cold_sitl(tmp_path):
    """``tacguide sitl`` on a new, empty numba cache: (gcs, proc, t0 = just before the spawn);
    stopped (SIGTERM, bounded) and its output kept in ``proc.output`` at the end."""
    gcs = Gcs()
    proc, t0 = spawn(gcs, tmp_path / "numba")
    try:
        yield gcs, proc, t0
    finally:
        proc.output = stop(proc)
        gcs.close()


@pytest.mark.network
@pytest.mark.slow
def test_cold_start_is_on_the_link_at_once_refuses_arming_then_becomes_ready(cold_sitl):
    gcs, proc, t0 = cold_sitl
    after, hb = first_heartbeat(gcs, proc, t0)
    assert after <= FIRST_HEARTBEAT_S, f"first heartbeat {after:.2f} s after the start"
    assert hb.system_status == M.MAV_STATE_BOOT
    assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_TEMPORARILY_REJECTED
    assert any("still starting" in t for t in gcs.texts)
    beats, ready_at = [t0 + after], None
    deadline = t0 + READY_TIMEOUT_S
    while ready_at is None and time.monotonic() < deadline and proc.poll() is None:
        for at, msg in gcs.receive(0.2):
            if msg.get_type() == "HEARTBEAT" and msg.get_srcComponent() == 1:
                beats.append(at)
                if msg.system_status == M.MAV_STATE_STANDBY:
                    ready_at = at
                else:
                    assert msg.system_status == M.MAV_STATE_BOOT
    assert ready_at is not None, "never STANDBY"
    gaps = [b - a for a, b in zip(beats[:-1], beats[1:], strict=True)]
    assert len(beats) >= 3 and max(gaps) < LINK_LOST_S / 2  # compiling never stalls it
    assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0) == M.MAV_RESULT_ACCEPTED
    out = stop(proc)
    assert proc.returncode == 0, out
    lines = out.splitlines()
    assert any(line.startswith("tacguide sitl: starting: on the link") for line in lines)
    assert any("BOOT compiling kernels" in line for line in lines)  # the progress, each second
    assert any(line.startswith("tacguide sitl: ready after") for line in lines)


@pytest.mark.network
def test_sigterm_while_compiling_exits_at_once(cold_sitl):
    gcs, proc, t0 = cold_sitl
    _, hb = first_heartbeat(gcs, proc, t0)
    assert hb.system_status == M.MAV_STATE_BOOT  # a fresh cache: still compiling
    proc.send_signal(signal.SIGTERM)
    stopped = time.monotonic()
    proc.wait(timeout=10)
    assert time.monotonic() - stopped < 2.0  # it does not wait for the compile to finish
    out = stop(proc)
    assert proc.returncode == 0, out
    assert "stopped at t=" in out
