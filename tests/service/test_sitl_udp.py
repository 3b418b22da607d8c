"""The SITL over real UDP on 127.0.0.1, with pymavlink's mavutil as the ground station.

The flight runs the vehicle as its own process (``tacguide sitl``) at real time, so that a
stall of this process (the client) shorter than COM_OF_LOSS_T cannot trip the offboard-loss
failsafe; the signing test runs the asyncio runner in a background thread. The client is
blocking pymavlink, connected the way a ground station or SDK connects to PX4 SITL. Every
wait is bounded; every socket and process is closed at the end.
"""

from __future__ import annotations

import asyncio
import math
import os
import selectors
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from common.world import load_world  # noqa: E402
from protocol.px4_modes import decode_custom_mode  # noqa: E402
from protocol.vicon import decode_frame, object_to_pose  # noqa: E402
from service.cli import main as cli_main  # noqa: E402
from service.sitl_runner import UdpUrl, run_sitl  # noqa: E402
from sitl.params_store import ParamStore  # noqa: E402
from sitl.simulator import Simulator  # noqa: E402

mavutil.set_dialect("common")
M = mavutil.mavlink
SPEED = 5.0
HOLD, OFFBOARD = (4, 3), (6, 0)
REPO = Path(__file__).resolve().parents[2]


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def read_line(proc: subprocess.Popen, accept, timeout: float, what: str) -> str:
    """The first line of ``proc``'s stdout that ``accept``s, within ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    with selectors.DefaultSelector() as sel:
        sel.register(proc.stdout, selectors.EVENT_READ)
        while time.monotonic() < deadline:
            if sel.select(timeout=min(0.5, max(0.0, deadline - time.monotonic()))):
                line = proc.stdout.readline()
                if accept(line):
                    return line
                if not line and proc.poll() is not None:
                    raise AssertionError(f"the SITL exited ({proc.returncode}) before {what}")
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def stop_process(proc: subprocess.Popen) -> tuple[str, str]:
    """SIGTERM, then the rest of its output (bounded); killed if it does not stop."""
    if proc.stdout.closed:  # stopped and read already
        return "", ""
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    try:
        return proc.communicate(timeout=20)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.communicate(timeout=10)


def drain(sock: socket.socket) -> list[bytes]:
    """Every datagram queued on ``sock`` (waits up to its timeout for the first)."""
    out = [sock.recvfrom(2048)[0]]
    sock.setblocking(False)
    try:
        while True:
            out.append(sock.recvfrom(2048)[0])
    except BlockingIOError:
        return out
    finally:
        sock.settimeout(2.0)


class BackgroundSitl:
    """run_sitl in its own thread and event loop; ``close`` stops it (bounded)."""

    def __init__(self, sim, links, mocap=None, speed=SPEED):
        self.sim, self.links, self.mocap, self.speed = sim, links, mocap, speed
        self.ready = threading.Event()
        self.summary = None
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._main, daemon=True)
        self.thread.start()
        assert self.ready.wait(5.0), "the runner did not start"

    def _main(self):
        async def amain():
            self.loop, self.stop = asyncio.get_running_loop(), asyncio.Event()
            self.ready.set()
            self.summary = await run_sitl(self.sim, self.links, self.mocap, speed=self.speed,
                                          duration=300.0, stop=self.stop, status=lambda _: None)
        try:
            asyncio.run(amain())
        except BaseException as exc:  # surfaced by close()
            self.error = exc
            self.ready.set()

    def close(self):
        if self.thread.is_alive():
            self.loop.call_soon_threadsafe(self.stop.set)
            self.thread.join(5.0)
        assert not self.thread.is_alive(), "the runner did not stop"
        if self.error:
            raise self.error


class Client:
    """A blocking pymavlink ground station with bounded waits."""

    def __init__(self, url: str):
        self.conn = mavutil.mavlink_connection(url, source_system=255, source_component=190)
        self.streaming = None  # a setpoint to keep sending at 50 Hz wall (10 Hz sim at x5)
        self._last_stream = 0.0
        self._last_heartbeat = 0.0
        self.texts: list[str] = []
        self.heartbeat = None

    def close(self):
        self.conn.close()

    def _tick(self):
        if time.monotonic() - self._last_heartbeat >= 1.0:  # a ground station's 1 Hz heartbeat
            self.conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            self._last_heartbeat = time.monotonic()
        if self.streaming is not None and time.monotonic() - self._last_stream >= 0.02:
            x, y, z = self.streaming
            self.conn.mav.set_position_target_local_ned_send(
                0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0x09F8, x, y, z, 0, 0, 0, 0, 0, 0, 0.0, 0)
            self._last_stream = time.monotonic()

    def wait(self, predicate, timeout: float, what: str, also=()):
        """Receive until ``predicate(msg)`` is truthy; keep streaming (here and ``also``)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self._tick()
            for other in also:
                other._tick()
            msg = self.conn.recv_match(blocking=True, timeout=0.01)
            if msg is None:
                continue
            kind = msg.get_type()
            if kind == "STATUSTEXT":
                self.texts.append(msg.text)
            if kind == "HEARTBEAT" and msg.get_srcComponent() == 1:
                self.heartbeat = msg
            if predicate(msg):
                return msg
        raise AssertionError(f"timed out after {timeout} s waiting for {what}")

    def pump(self, seconds: float) -> None:
        """Receive (and stream) for ``seconds`` without waiting for anything in particular."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self._tick()
            self.conn.recv_match(blocking=True, timeout=0.01)

    def mode(self, msg=None):
        return decode_custom_mode((msg or self.heartbeat).custom_mode)

    def command(self, cmd, *params, timeout=5.0):
        p = list(params) + [0.0] * (7 - len(params))
        end = time.monotonic() + timeout
        while time.monotonic() < end:  # resend every 0.5 s, as real clients do
            self.conn.mav.command_long_send(1, 1, cmd, 0, *p)
            try:
                return self.wait(lambda m: m.get_type() == "COMMAND_ACK" and m.command == cmd,
                                 0.5, f"ack of {cmd}")
            except AssertionError:
                continue
        raise AssertionError(f"no COMMAND_ACK for {cmd}")

    def local_position(self, timeout=3.0):
        m = self.wait(lambda m: m.get_type() == "LOCAL_POSITION_NED", timeout, "position")
        return np.array([m.x, m.y, m.z])


@pytest.fixture
def rig():
    """``tacguide sitl`` as a process at speed 1: a udpout link to ``gcs``, a udpin link for
    ``second``, the Vicon stream to ``mocap_rx``; yields once the vehicle is ready."""
    gcs = Client("udpin:127.0.0.1:0")
    gcs_port = gcs.conn.port.getsockname()[1]
    vehicle_in_port = free_udp_port()
    mocap_rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    mocap_rx.bind(("127.0.0.1", 0))
    mocap_rx.settimeout(2.0)
    proc = subprocess.Popen(
        [sys.executable, "-m", "service.cli", "sitl", "--world", "lwall_cage", "--seed", "3",
         "--mavlink", f"udpout:127.0.0.1:{gcs_port}", "--mavlink",
         f"udpin:127.0.0.1:{vehicle_in_port}", "--mocap",
         f"udpout:127.0.0.1:{mocap_rx.getsockname()[1]}", "--speed", "1"],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    second = Client(f"udpout:127.0.0.1:{vehicle_in_port}")
    try:
        read_line(proc, lambda line: line.startswith("tacguide sitl: ready"), 120.0,
                  "the SITL to be ready (kernels compiled)")
        yield gcs, second, mocap_rx, proc
    finally:
        gcs.close()
        second.close()
        mocap_rx.close()
        stop_process(proc)


@pytest.mark.network
def test_fly_offboard_over_udp_and_see_the_failsafe(rig):
    gcs, second, mocap_rx, proc = rig
    hb = gcs.wait(lambda m: m.get_type() == "HEARTBEAT", 5.0, "a heartbeat")
    assert (hb.get_srcSystem(), hb.get_srcComponent()) == (1, 1)
    assert (hb.type, hb.autopilot) == (M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4)
    p0 = gcs.local_position()
    np.testing.assert_allclose(p0, [1.5, 3.0, 0.0], atol=0.05)  # on the floor below start

    # The udpin link: the vehicle answers whoever speaks to it first.
    second.wait(lambda m: m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1, 5.0,
                "a heartbeat on the udpin link")

    gcs.wait(lambda m: m.get_type() == "SYS_STATUS" and
             m.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK, 5.0, "armable")
    assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    assert gcs.command(M.MAV_CMD_NAV_TAKEOFF).result == M.MAV_RESULT_ACCEPTED
    hold_alt = ParamStore().get("MIS_TAKEOFF_ALT")  # the default the process runs with
    gcs.wait(lambda m: m.get_type() == "HEARTBEAT" and gcs.mode(m) == HOLD and
             m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, 20.0, "Hold after takeoff")
    assert gcs.local_position()[2] == pytest.approx(-hold_alt, abs=0.3)

    # Stream first, then ask for OFFBOARD; confirm from the heartbeat, not the ack.
    target = np.array([4.0, 2.0, -2.0])
    gcs.streaming = tuple(target)
    gcs.pump(0.1)
    assert gcs.command(M.MAV_CMD_DO_SET_MODE, 129, 6).result == M.MAV_RESULT_ACCEPTED
    gcs.wait(lambda m: m.get_type() == "HEARTBEAT" and gcs.mode(m) == OFFBOARD, 3.0,
             "OFFBOARD in the heartbeat")
    # The other link sees the same vehicle.
    second.wait(lambda m: m.get_type() == "HEARTBEAT" and second.mode(m) == OFFBOARD, 3.0,
                "OFFBOARD on the udpin link", also=[gcs])
    gcs.wait(lambda m: m.get_type() == "LOCAL_POSITION_NED" and
             np.linalg.norm([m.x - target[0], m.y - target[1], m.z - target[2]]) < 0.15,
             20.0, "the position to converge")

    # The Vicon stream: decode a datagram and compare with the vehicle's own position.
    stale = [decode_frame(d) for d in drain(mocap_rx)]  # queued since boot (buffer-limited)
    assert len(stale) > 10
    fresh = [decode_frame(mocap_rx.recvfrom(2048)[0]) for _ in range(5)]
    numbers = [f.frame_number for f in stale + fresh]
    assert numbers == sorted(numbers) and len(set(numbers)) == len(numbers)
    frame = fresh[-1]
    pos_ned, q = object_to_pose(frame.objects[0], load_world("lwall_cage").mocap)
    np.testing.assert_allclose(pos_ned, target, atol=0.3)
    assert abs(np.linalg.norm(q) - 1) < 1e-9

    gcs.streaming = None  # the stream stops: failsafe Hold, CRITICAL, with a STATUSTEXT
    hb = gcs.wait(lambda m: m.get_type() == "HEARTBEAT" and gcs.mode(m) == HOLD, 5.0,
                  "the failsafe mode")
    if hb.system_status != M.MAV_STATE_CRITICAL:
        hb = gcs.wait(lambda m: m.get_type() == "HEARTBEAT", 2.0, "a heartbeat")
    assert hb.system_status == M.MAV_STATE_CRITICAL
    gcs.wait(lambda m: any("Failsafe" in t for t in gcs.texts), 3.0, "the failsafe STATUSTEXT")
    assert not any("Collision" in t for t in gcs.texts)  # every hit is told (sitl.simulator)
    out, _ = stop_process(proc)
    assert proc.returncode == 0 and "collisions=0" in out.splitlines()[-2]


def test_cli_help_lists_the_options(capsys):
    with pytest.raises(SystemExit) as exc:
        cli_main(["sitl", "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for opt in ("--world", "--mavlink", "--mocap", "--speed", "--vehicle", "--signing-key",
                "--duration"):
        assert opt in out


@pytest.mark.parametrize("argv,words", [
    (["--world", "lwall_cage", "--mavlink", "tcp:127.0.0.1:5760"], "expected udpout:HOST:PORT"),
    (["--world", "lwall_cage", "--mavlink", "udpout:127.0.0.1:99999"], "outside 1..65535"),
    (["--world", "lwall_cage", "--mavlink", "udpout:127.0.0.1:14550", "--mocap",
      "udpin:127.0.0.1:51001"], "--mocap"),
    (["--world", "/nonexistent/world.json", "--mavlink", "udpout:127.0.0.1:14550"],
     "cannot read world file"),
    (["--world", "lwall_cage", "--mavlink", "udpout:127.0.0.1:14550", "--speed", "0"],
     "--speed"),
    (["--world", "lwall_cage", "--mavlink", "udpout:127.0.0.1:14550", "--signing-key",
      "/nonexistent/key"], "signing key file"),
    (["--world", "lwall_cage", "--mavlink", "udpout:127.0.0.1:14550", "--link-loss", "1.5"],
     "--link-loss"),
    (["--world", "lwall_cage", "--mavlink", "udpout:127.0.0.1:14550", "--wind", "1,2"],
     "--wind"),
    (["--world", "lwall_cage", "--mavlink", "udpout:127.0.0.1:14550", "--gust", "-1"],
     "--gust"),
])
def test_cli_bad_input_gives_one_line_errors(argv, words, capsys):
    assert cli_main(["sitl", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("tacguide: error:") and words in err and "\n" not in err


@pytest.mark.network
def test_cli_subprocess_runs_for_its_duration_and_stops_on_sigterm(tmp_path):
    port = free_udp_port()
    key = tmp_path / "key"
    key.write_text("ab" * 32)
    base = [sys.executable, "-m", "service.cli", "sitl", "--world", "lwall_cage", "--mavlink",
            f"udpout:127.0.0.1:{port}", "--speed", "5", "--signing-key", str(key)]
    done = subprocess.run(base + ["--duration", "2"], cwd=REPO, capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 0, done.stderr
    assert "stopped at t=2.00 s" in done.stdout
    proc = subprocess.Popen(base, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        first = read_line(proc, lambda line: True, 60.0, "the banner")
        assert "tacguide sitl: world lwall_cage" in first and "signed" in first
        time.sleep(0.5)
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate(timeout=10)
    assert proc.returncode == 0, err
    assert "stopped at t=" in out and not math.isnan(float(out.split("stopped at t=")[1][:5]))


@pytest.mark.parametrize("text,expect", [
    ("udpout:127.0.0.1:14550", ("udpout", "127.0.0.1", 14550)),
    ("udpin:0.0.0.0:14540", ("udpin", "0.0.0.0", 14540)),
    ("udpout://localhost:14550", ("udpout", "localhost", 14550)),  # MAVSDK 2 spelling
    ("udpin://:14540", ("udpin", "0.0.0.0", 14540)),
])
def test_url_spellings(text, expect):
    from service.sitl_runner import parse_udp_url

    u = parse_udp_url(text)
    assert (u.mode, u.host, u.port) == expect


@pytest.mark.parametrize("text", ["udp:127.0.0.1:14550", "udpout::14550", "udpout:host",
                                  "serial:/dev/ttyUSB0:57600", "udpin:1.2.3.4:port"])
def test_bad_url_spellings(text):
    from service.sitl_runner import UrlError, parse_udp_url

    with pytest.raises(UrlError, match=repr(text)):
        parse_udp_url(text)


@pytest.mark.network
def test_signed_link_over_udp_with_a_pymavlink_client():
    from protocol.mavlink import DropReason
    from sitl.endpoint import SigningSetup

    key = bytes(range(100, 132))
    gcs = Client("udpin:127.0.0.1:0")
    sim = Simulator(load_world("lwall_cage"), mocap=None,
                    signing=SigningSetup(key, time.time()))
    runner = BackgroundSitl(sim, [UdpUrl("udpout", "127.0.0.1", gcs.conn.port.getsockname()[1])])
    try:
        hb = gcs.wait(lambda m: m.get_type() == "HEARTBEAT", 5.0, "a heartbeat")
        assert gcs.conn.mav.signing.sig_count > 0  # signed frames (not verified yet: no key)
        gcs.conn.setup_signing(key, sign_outgoing=True)
        hb = gcs.wait(lambda m: m.get_type() == "HEARTBEAT", 5.0, "a verified heartbeat")
        assert hb._signed and gcs.conn.mav.signing.goodsig_count > 0
        gcs.wait(lambda m: m.get_type() == "SYS_STATUS" and
                 m.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK, 5.0, "armable")
        assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
        gcs.conn.mav.signing.sign_outgoing = False  # now unsigned: dropped, never acked
        with pytest.raises(AssertionError, match="no COMMAND_ACK"):
            gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0, timeout=1.0)
        assert sim.autopilot.armed and sim.endpoint.dropped[DropReason.UNSIGNED] >= 1
    finally:
        gcs.close()
        runner.close()


@pytest.mark.network
def test_cli_port_in_use_gives_a_one_line_error(capsys):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as busy:
        busy.bind(("127.0.0.1", 0))
        url = f"udpin:127.0.0.1:{busy.getsockname()[1]}"
        assert cli_main(["sitl", "--world", "lwall_cage", "--mavlink", url,
                         "--duration", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"tacguide: error: {url}: cannot open a UDP socket (Address already in use)"


@pytest.mark.network
def test_cli_link_loss_drops_every_datagram_and_no_loss_delivers_them():
    """--link-loss 1 on a udpout link: the listening peer hears nothing; with 0 it hears the
    vehicle's heartbeat (the fault sits on the real socket path, not in a test double)."""
    import socket

    def heard(extra):
        rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        rx.bind(("127.0.0.1", 0))
        rx.settimeout(0.2)
        port = rx.getsockname()[1]
        cmd = [sys.executable, "-m", "service.cli", "sitl", "--world", "lwall_cage", "--mavlink",
               f"udpout:127.0.0.1:{port}", "--speed", "4", "--duration", "2", *extra]
        proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        count, deadline = 0, time.monotonic() + 45
        try:
            while proc.poll() is None and time.monotonic() < deadline:
                try:
                    rx.recv(4096)
                    count += 1
                except TimeoutError:
                    pass
            proc.communicate(timeout=30)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.communicate(timeout=10)
            rx.close()
        assert proc.returncode == 0
        return count

    assert heard(["--link-loss", "1"]) == 0
    assert heard([]) > 0


@pytest.mark.network
def test_external_vision_odometry_from_a_companion_is_counted_in_the_status_line():
    """A companion forwards mocap as ODOMETRY (LOCAL_FRD, BODY_FRD) at 50 Hz over the udpin
    link: the status line's ev= counts what EKF2 would fuse; MOCAP-typed ones are refused."""
    from protocol.mavlink import MavlinkCodec

    port = free_udp_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "service.cli", "sitl", "--world", "lwall_cage", "--mavlink",
         f"udpin:127.0.0.1:{port}"], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True)
    companion = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    codec = MavlinkCodec(1, 197)  # a companion computer on the vehicle's system
    cov = [math.nan] + [0.0] * 20
    try:
        read_line(proc, lambda line: line.startswith("tacguide sitl: ready"), 120.0, "ready")
        sent = {M.MAV_ESTIMATOR_TYPE_VISION: 100, M.MAV_ESTIMATOR_TYPE_MOCAP: 10}
        for estimator, n in sent.items():
            for k in range(n):
                msg = codec.mav.odometry_encode(k * 20_000, M.MAV_FRAME_LOCAL_FRD,
                                                M.MAV_FRAME_BODY_FRD, 1.5, 3.0, 0.0,
                                                [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0.0, 0.0,
                                                0.0, cov, cov, 0, estimator, 100)
                companion.sendto(codec.pack(msg), ("127.0.0.1", port))
                time.sleep(0.02)
        # the status line is printed once a second, so it may show the stream half counted:
        # wait for the line that has counted everything sent
        line = read_line(proc, lambda line: " ev=100 " in line and "ev_refused=10" in line, 5.0,
                         "ev=100 and ev_refused=10 in the status")
        assert " ev=100 " in line and "ev_refused=10 " in line
        out, _ = stop_process(proc)
    finally:
        companion.close()
        stop_process(proc)
    assert proc.returncode == 0
    assert "external vision 100 (refused: estimator_type 10)" in out
