"""``tacguide sitl`` as a user meets it: start-up time (cold and warm numba cache), CPU use and
real-time factor of the running process.

    python -m benchmarks.run sitl_live    (or: python -m benchmarks.bench_sitl_live [--quick])

Each run is a real process (``python -m service.cli sitl``) on loopback with one udpout link
to this benchmark (a ground station listening) and the 100 Hz Vicon stream, idle on the floor.
  start-up   wall time from just before the process is spawned to its first HEARTBEAT, and to
             the first HEARTBEAT saying MAV_STATE_STANDBY (ready: kernels compiled, armable
             once the estimator is up); "cold" with NUMBA_CACHE_DIR a new empty directory,
             "warm" with the same directory again. Also the longest gap between heartbeats
             before ready (the link must not look lost: clients give up after ~3 s).
  loop       once ready, over WINDOW_S wall seconds at --speed 1 and 10: CPU use of the process
             (utime + stime from /proc, as a fraction of one core) and the real-time factor
             achieved (simulated seconds, from telemetry's time_boot_ms, per wall second).
Targets: first heartbeat within FIRST_HEARTBEAT_S of the spawn whatever the cache (exit 1
otherwise). Writes benchmarks/results/sitl_live.json.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from protocol.mavlink import MavlinkCodec

REPO = Path(__file__).resolve().parents[1]
RESULTS = Path(__file__).resolve().parent / "results"
FIRST_HEARTBEAT_S = 2.0
READY_TIMEOUT_S = 240.0  # a cold compile on a busy two-core machine
WINDOW_S = 10.0
MAV_STATE_STANDBY = 3


class Gcs:
    """A listening UDP socket that parses what the vehicle sends."""

    def __init__(self):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.port = self.sock.getsockname()[1]
        self.codec = MavlinkCodec(255, 190)
        self.boot_ms = 0  # the vehicle's clock, from its telemetry

    def receive(self, until: float) -> list:
        """Messages received until the monotonic time ``until``."""
        out = []
        while time.monotonic() < until:
            try:
                data = self.sock.recv(4096)
            except TimeoutError:
                continue
            for msg in self.codec.parse(data):
                if hasattr(msg, "time_boot_ms"):
                    self.boot_ms = max(self.boot_ms, msg.time_boot_ms)
                out.append(msg)
        return out

    def close(self):
        self.sock.close()


def spawn(port: int, mocap_port: int, speed: float, cache_dir: str, log) -> subprocess.Popen:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir, PYTHONPATH=str(REPO))
    cmd = [sys.executable, "-m", "service.cli", "sitl", "--world", "lwall_cage", "--mavlink",
           f"udpout:127.0.0.1:{port}", "--mocap", f"udpout:127.0.0.1:{mocap_port}",
           "--speed", f"{speed:g}"]
    return subprocess.Popen(cmd, cwd=REPO, env=env, stdout=log, stderr=subprocess.STDOUT)


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def stop(proc: subprocess.Popen) -> int:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            return proc.wait(10.0)
        except subprocess.TimeoutExpired:
            proc.kill()
    return proc.wait(10.0)


def run(cache_dir: str, speed: float, window_s: float) -> dict:
    """One process: start-up figures, then the loop's CPU and real-time factor."""
    gcs = Gcs()
    mocap = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    mocap.bind(("127.0.0.1", 0))
    with tempfile.TemporaryFile("w+") as log:
        t0 = time.monotonic()
        proc = spawn(gcs.port, mocap.getsockname()[1], speed, cache_dir, log)
        first = ready = None
        beats, statuses = [], set()
        try:
            deadline = t0 + READY_TIMEOUT_S
            while ready is None and time.monotonic() < deadline and proc.poll() is None:
                for msg in gcs.receive(time.monotonic() + 0.1):
                    if msg.get_type() == "HEARTBEAT" and msg.get_srcComponent() == 1:
                        now = time.monotonic() - t0
                        beats.append(now)
                        statuses.add(int(msg.system_status))
                        first = now if first is None else first
                        if msg.system_status == MAV_STATE_STANDBY:
                            ready = now
            row = {"speed": speed, "first_heartbeat_s": first, "ready_s": ready,
                   "statuses_seen": sorted(statuses),
                   "max_heartbeat_gap_before_ready_s": max(
                       (b - a for a, b in zip(beats[:-1], beats[1:], strict=True)), default=None)}
            if ready is not None and window_s > 0:
                gcs.receive(time.monotonic() + 0.5)
                c0, w0, s0 = cpu_seconds(proc.pid), time.monotonic(), gcs.boot_ms
                gcs.receive(w0 + window_s)
                c1, w1, s1 = cpu_seconds(proc.pid), time.monotonic(), gcs.boot_ms
                row["cpu_fraction"] = (c1 - c0) / (w1 - w0)
                row["real_time_factor"] = (s1 - s0) * 1e-3 / (w1 - w0)
        finally:
            rc = stop(proc)
            gcs.close()
            mocap.close()
            log.seek(0)
            row["log_tail"] = log.read().splitlines()[-3:]
        row["exit_code"] = rc
    return row


def show(name: str, row: dict) -> None:
    def f(v, unit=" s"):
        return "-" if v is None else f"{v:.2f}{unit}"

    line = (f"  {name:<12} first heartbeat {f(row['first_heartbeat_s'])}  ready "
            f"{f(row['ready_s'])}  max gap {f(row['max_heartbeat_gap_before_ready_s'])}")
    if "cpu_fraction" in row:
        line += (f"  loop at x{row['speed']:g}: CPU {100 * row['cpu_fraction']:.1f} % of a core,"
                 f" x{row['real_time_factor']:.2f} real time")
    print(line, flush=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="bench_sitl_live", description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="shorter loop windows (3 s)")
    args = ap.parse_args(argv)
    window = 3.0 if args.quick else WINDOW_S
    print("bench sitl_live: tacguide sitl as a process (lwall_cage, one link, Vicon 100 Hz)",
          flush=True)
    rows = {}
    with tempfile.TemporaryDirectory(prefix="numba-cold-") as cache:
        rows["cold"] = run(cache, 1.0, 0.0)
        show("cold", rows["cold"])
        rows["warm x1"] = run(cache, 1.0, window)
        show("warm x1", rows["warm x1"])
        rows["warm x10"] = run(cache, 10.0, window)
        show("warm x10", rows["warm x10"])
    RESULTS.mkdir(parents=True, exist_ok=True)
    out = {"benchmark": "sitl_live", "first_heartbeat_target_s": FIRST_HEARTBEAT_S,
           "window_s": window, "runs": rows}
    (RESULTS / "sitl_live.json").write_text(json.dumps(out, indent=2))
    print(f"  wrote {RESULTS / 'sitl_live.json'}", flush=True)
    late = [k for k, r in rows.items()
            if r["first_heartbeat_s"] is None or r["first_heartbeat_s"] > FIRST_HEARTBEAT_S]
    if late:
        print(f"  FAIL: first heartbeat later than {FIRST_HEARTBEAT_S:g} s in {late}", flush=True)
    return 1 if late else 0


if __name__ == "__main__":
    sys.exit(main())
