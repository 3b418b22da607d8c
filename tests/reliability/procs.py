"""The SITL and the daemon as processes on loopback, for the reliability tests and the soak
(tests/service/test_daemon_process.py's Proc, free_port and events, plus what these add):

    flight = Flight(tmp_path, sitl_args=[...], run_args=[...], config="toml text")
    flight.start()  /  flight.wait_state(pred, timeout)  /  flight.stop()
    sitl_status(line) -> dict      the SITL's status line as numbers (pos, mode, drops)
    proc_figures(pid) -> dict      resident memory (kB), threads, open file descriptors
Every wait is bounded; only 127.0.0.1.
"""

from __future__ import annotations

import os
import re
import time
from pathlib import Path

from tests.service.test_daemon_process import HIDDEN, Proc, events, free_port, stop_all

__all__ = ["HIDDEN", "Flight", "Proc", "events", "free_port", "proc_figures", "sitl_status"]

_STATUS = re.compile(r"sitl t=\s*(?P<t>[\d.]+)s x\s*[\d.]+ (?P<mode>\S+)\s+(?P<state>.*?) "
                     r"pos_ned=\((?P<pos>[^)]*)\).*collisions=(?P<coll>\d+)")


def sitl_status(line: str) -> dict | None:
    m = _STATUS.search(line)
    if m is None:
        return None
    drops = {}
    if " dropped=" in line:
        for item in line.split(" dropped=")[1].split()[0].split(","):
            k, _, n = item.partition(":")
            drops[k] = int(n)
    return {"t": float(m["t"]), "mode": m["mode"], "state": m["state"],
            "pos": [float(v) for v in m["pos"].split(",")], "collisions": int(m["coll"]),
            "dropped": drops}


def proc_figures(pid: int) -> dict:
    status = Path(f"/proc/{pid}/status").read_text()
    rss = int(re.search(r"VmRSS:\s+(\d+)", status)[1])
    threads = int(re.search(r"Threads:\s+(\d+)", status)[1])
    return {"rss_kb": rss, "threads": threads, "fds": len(os.listdir(f"/proc/{pid}/fd"))}


class Flight:
    """``tacguide sitl`` (udpout to the daemon's udpin port, plus its own udpin port) and
    ``tacguide run`` listening on udpin: the daemon answers only where the vehicle speaks from.
    ``sitl_port`` / ``daemon_port``: where junk can be sent to each."""

    def __init__(self, tmp: Path, *, goal=HIDDEN, config: str = "", sitl_args=(),
                 run_args=()):
        self.tmp = Path(tmp)
        self.tmp.mkdir(parents=True, exist_ok=True)
        self.daemon_port, self.sitl_port = free_port(), free_port()
        self.goal, self.config = goal, config
        self.sitl_args, self.run_args = list(sitl_args), list(run_args)
        self.sitl: Proc | None = None
        self.daemon: Proc | None = None

    def start_sitl(self) -> None:
        self.sitl = Proc(["sitl", "--world", "lwall_cage",
                          "--mavlink", f"udpout:127.0.0.1:{self.daemon_port}",
                          "--mavlink", f"udpin:127.0.0.1:{self.sitl_port}", *self.sitl_args])
        self.sitl.wait_for(lambda s: "ready" in s, 120.0)

    def start_daemon(self) -> Proc:
        cfg = self.tmp / "daemon.toml"
        cfg.write_text(self.config)
        args = ["run", "--world", "lwall_cage", "--mavlink",
                f"udpin:127.0.0.1:{self.daemon_port}", "--log-dir", str(self.tmp),
                "--config", str(cfg), *self.run_args]
        if self.goal is not None:
            args += ["--goal", ",".join(map(str, self.goal))]
        self.daemon = Proc(args, stderr_to_stdout=False)
        return self.daemon

    def start(self) -> None:
        self.start_sitl()
        self.start_daemon()

    def wait_state(self, pred, timeout: float, proc: Proc | None = None) -> dict:
        proc = proc or self.daemon

        def match(line: str) -> bool:
            e = events(line)
            return bool(e and e.get("event") == "state" and pred(e))

        return events(proc.wait_for(match, timeout))

    def done(self, timeout: float = 120.0) -> dict:
        return self.wait_state(lambda e: "mission done" in e.get("reason", ""), timeout)

    def sitl_line(self, pred=lambda s: True, timeout: float = 5.0) -> dict:
        """The SITL's newest status line (one a second) that matches ``pred``."""
        self.sitl.drain()
        mark = len(self.sitl.all)
        self.sitl.wait_for(lambda s: sitl_status(s) is not None and pred(s), timeout)
        return sitl_status([s for s in self.sitl.all[mark:] if sitl_status(s)][-1])

    def stop(self) -> None:
        stop_all(self.daemon, self.sitl)

    def tlog(self) -> Path:
        logs = sorted(self.tmp.glob("*.tlog"), key=lambda p: p.stat().st_mtime)
        return logs[-1]


def wait_until(pred, timeout: float, every: float = 0.05) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(every)
    return pred()


class Listener:
    """A ground station on the SITL's udpin port (a thread): heartbeats it once a second so the
    SITL streams to it, and records (monotonic time, message) of what the vehicle sends.
    Unsigned links only (it has no key)."""

    def __init__(self, port: int):
        import socket
        import threading

        from protocol.mavlink import MavlinkCodec

        self.codec = MavlinkCodec(255, 190)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.1)
        self.port = port
        self.msgs: list[tuple[float, object]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        from pymavlink.dialects.v20 import common as M

        next_hb = 0.0
        while not self._stop.is_set():
            now = time.monotonic()
            if now >= next_hb:
                hb = self.codec.mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID,
                                                     0, 0, 0)
                self.sock.sendto(self.codec.pack(hb), ("127.0.0.1", self.port))
                next_hb = now + 1.0
            try:
                data, _ = self.sock.recvfrom(65536)
            except OSError:
                continue
            t = time.monotonic()
            self.msgs.extend((t, m) for m in self.codec.parse(data))

    def of(self, kind: str, since: float = 0.0) -> list[tuple[float, object]]:
        return [(t, m) for t, m in list(self.msgs) if t >= since and m.get_type() == kind]

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.sock.close()
