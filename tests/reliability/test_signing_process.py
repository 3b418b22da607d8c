"""MAVLink 2 signing with processes over loopback: ``tacguide sitl`` and ``tacguide run`` both
given ``--signing-key FILE`` fly the L-wall hidden goal while a third socket sends spoofs to
both ports (unsigned and wrongly signed: the vehicle's heartbeat in another mode and an ODOMETRY
elsewhere to the daemon; a disarm and a setpoint into the wall to the SITL) and replays frames
the vehicle really sent the daemon a second or more before (read back from the daemon's tlog).
The flight completes with no collision in OFFBOARD; both ends count every spoof by reason (the
SITL in its status line, the daemon in its "figures" event); the daemon never answers the
spoofer; the key (hex or raw) is in no log: the daemon's stderr, the
SITL's output, the tlog."""

from __future__ import annotations

import socket
import struct
import time

import pytest

from protocol.mavlink import MavlinkCodec
from tests.reliability.procs import Flight, events
from tests.reliability.test_signing_sim import KEY, WRONG, spoofs

pytestmark = [pytest.mark.network, pytest.mark.slow]
DEBUG = '[log]\nlevel = "debug"\n'  # the daemon's "figures" events (one a second)


def tlog_frames(path) -> list[tuple[float, bytes]]:
    """(unix time, frame) of each record of a tlog (8-byte big-endian us, then one frame)."""
    data, out, i = path.read_bytes(), [], 0
    while i + 8 + 12 <= len(data):
        (us,) = struct.unpack_from(">Q", data, i)
        f = data[i + 8:]
        if f[0] != 0xFD:
            break
        n = 12 + f[1] + (13 if f[2] & 1 else 0)
        if len(f) < n:
            break  # the last record, still being written
        out.append((us * 1e-6, bytes(f[:n])))
        i += 8 + n
    return out


def test_signed_flight_rejects_unsigned_wrongly_signed_and_replayed_frames(tmp_path):
    key_file = tmp_path / "key.hex"
    key_file.write_text(KEY.hex() + "\n")
    f = Flight(tmp_path, sitl_args=["--signing-key", str(key_file)],
               run_args=["--signing-key", str(key_file)], config=DEBUG)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setblocking(False)
    unsigned_v, unsigned_c = MavlinkCodec(1, 1), MavlinkCodec(1, 191)
    wrong_v, wrong_c = MavlinkCodec(1, 1), MavlinkCodec(1, 191)
    for c in (wrong_v, wrong_c):
        c.setup_signing(WRONG, time.time())
    sent = {"unsigned": [0, 0], "bad_signature": [0, 0], "replayed": 0}  # [daemon, sitl]
    from_daemon = 0
    try:
        f.start()
        f.wait_state(lambda e: e["to"] == "arming", 90.0)
        end = time.monotonic() + 60.0
        done = False
        while not done and time.monotonic() < end:
            for kind, (cv, cc) in (("unsigned", (unsigned_v, unsigned_c)),
                                   ("bad_signature", (wrong_v, wrong_c))):
                for d in spoofs(cv, "daemon"):
                    sock.sendto(d, ("127.0.0.1", f.daemon_port))
                    sent[kind][0] += 1
                for d in spoofs(cc, "sitl"):
                    sock.sendto(d, ("127.0.0.1", f.sitl_port))
                    sent[kind][1] += 1
            logs = list(tmp_path.glob("*.tlog"))
            if logs:
                old = [fr for t, fr in tlog_frames(logs[0]) if t < time.time() - 1.0 and
                       fr[5:7] == b"\x01\x01" and fr[2] & 1]  # the vehicle's signed frames
                for fr in old[-5:]:
                    sock.sendto(fr, ("127.0.0.1", f.daemon_port))
                    sent["replayed"] += 1
            while True:
                try:
                    _, src = sock.recvfrom(65536)
                    from_daemon += src[1] == f.daemon_port
                except BlockingIOError:
                    break
            f.daemon.drain()
            done = any("mission done" in s for s in f.daemon.all)
            time.sleep(0.05)
        assert done, "\n".join(f.daemon.all[-10:])
        time.sleep(1.5)  # one more status line after the last spoof
        status = f.sitl_line(timeout=5.0)
        f.daemon.drain()
        figures = [e for e in map(events, f.daemon.all) if e and e.get("event") == "figures"]
    finally:
        f.stop()
        sock.close()
    print(f"\nsent [to the daemon, to the SITL]: {sent}; SITL dropped {status['dropped']}; "
          f"daemon dropped {figures[-1]['dropped']}; "
          f"datagrams from the daemon to the spoofer: {from_daemon}")
    assert status["collisions"] == 0 and status["mode"] == "OFFBOARD"
    assert status["dropped"].get("unsigned", 0) == sent["unsigned"][1] > 50
    assert status["dropped"].get("bad_signature", 0) == sent["bad_signature"][1] > 50
    assert sent["replayed"] > 50
    daemon = figures[-1]["dropped"]  # one a second: the last came after the last spoof
    assert daemon.get("unsigned", 0) == sent["unsigned"][0] > 50
    assert daemon.get("bad_signature", 0) == sent["bad_signature"][0] > 50
    assert daemon.get("replayed", 0) == sent["replayed"]
    assert "corrupt" not in daemon and figures[-1]["pose_refused"] == {}
    assert from_daemon == 0  # spoofs and replays moved nothing
    f.daemon.drain()
    f.sitl.drain()
    logs = "\n".join(f.daemon.all + f.sitl.all)
    assert KEY.hex() not in logs.lower()
    tlog = f.tlog().read_bytes()
    assert KEY not in tlog and KEY.hex().encode() not in tlog.lower()
