"""Soak: ``tacguide run`` flies ``tacguide sitl`` back and forth between two waypoints of the
L-wall cage for ten minutes (real processes, real time, loopback), and what a long flight could
leak or lose is measured.

    python -m benchmarks.run soak         (make soak; or python -m benchmarks.bench_soak
                                           [--minutes M])

The mission: the start (1.5, 3.0, -1.0) and the hidden goal (7, 2, -1) round the wall, in turn,
0.5 s hold at each, as many legs as the time allows. Measured from the outside:
  deadlines  the daemon's own "figures" events ([log] level = "debug", one a second): ticks run,
             10 Hz deadlines missed, the worst lateness and tick compute time
  memory     resident set (VmRSS) of the daemon and the SITL every 2 s; growth from the end of
             the warm-up (the first WARMUP_FRACTION of the time) to the end, in %
  handles    open file descriptors and threads of each process: after the warm-up and at the end
  flight     legs flown (waypoints reached), the SITL's collision count and its mode at the end
Targets (exit 1 otherwise): misses <= ticks / 50, memory growth < 5 %, no growth in file
descriptors or threads, no collision, still in OFFBOARD. Writes benchmarks/results/soak.json.
"""

from __future__ import annotations

import argparse
import json
import os
import queue
import re
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
RESULTS = Path(__file__).resolve().parent / "results"
A_NED, B_NED = (1.5, 3.0, -1.0), (7.0, 2.0, -1.0)
WARMUP_FRACTION = 0.2
SAMPLE_S = 2.0
READY_TIMEOUT_S = 240.0  # a cold numba cache on a busy two-core machine


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _spawn(args: list[str]) -> tuple[subprocess.Popen, queue.Queue]:
    p = subprocess.Popen([sys.executable, "-m", "service.cli", *args], cwd=REPO,
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                         stdin=subprocess.DEVNULL, text=True)
    lines: queue.Queue[str] = queue.Queue()

    def read() -> None:
        for line in p.stdout:
            lines.put(line.rstrip("\n"))

    threading.Thread(target=read, daemon=True).start()
    return p, lines


def _proc(pid: int) -> dict:
    status = Path(f"/proc/{pid}/status").read_text()
    return {"rss_kb": int(re.search(r"VmRSS:\s+(\d+)", status)[1]),
            "threads": int(re.search(r"Threads:\s+(\d+)", status)[1]),
            "fds": len(os.listdir(f"/proc/{pid}/fd"))}


def _config(minutes: float) -> str:
    legs = int(minutes * 60 / 4) + 4  # a leg takes ~6 s: never run out of waypoints
    wps = "".join(f"[[mission.waypoints]]\ngoal = {list(B_NED if i % 2 == 0 else A_NED)}\n"
                  "hold_s = 0.5\n" for i in range(legs))
    return f'[log]\nlevel = "debug"\n\n[mission]\nat_end = "hold"\n\n{wps}'


def soak(minutes: float = 10.0, progress=print) -> dict:
    """Fly for ``minutes`` of wall time; the figures (see the module docstring)."""
    port = _free_port()
    tmp = Path(tempfile.mkdtemp(prefix="tacguide-soak-"))
    cfg = tmp / "soak.toml"
    cfg.write_text(_config(minutes))
    sitl, sitl_lines = _spawn(["sitl", "--world", "lwall_cage", "--mavlink",
                               f"udpout:127.0.0.1:{port}"])
    daemon = None
    samples: list[dict] = []
    events: list[dict] = []
    sitl_status = ""
    try:
        end = time.monotonic() + READY_TIMEOUT_S
        while time.monotonic() < end:
            try:
                if "ready" in sitl_lines.get(timeout=0.5):
                    break
            except queue.Empty:
                if sitl.poll() is not None:
                    raise RuntimeError("the SITL exited before it was ready") from None
        daemon, lines = _spawn(["run", "--world", "lwall_cage", "--config", str(cfg),
                                "--mavlink", f"udpin:127.0.0.1:{port}", "--log-dir", str(tmp)])

        def drain() -> None:
            nonlocal sitl_status
            while not lines.empty():
                try:
                    events.append(json.loads(lines.get_nowait()))
                except ValueError:
                    pass
            while not sitl_lines.empty():
                s = sitl_lines.get_nowait()
                if s.startswith("sitl t="):
                    sitl_status = s

        end = time.monotonic() + READY_TIMEOUT_S
        while time.monotonic() < end and not any(e.get("to") == "flying" for e in events):
            time.sleep(0.2)
            drain()
            if daemon.poll() is not None:
                raise RuntimeError(f"the daemon exited: {events[-3:]}")
        t0 = time.monotonic()
        next_sample, next_report = t0, t0 + 60.0
        while time.monotonic() < t0 + minutes * 60.0:
            now = time.monotonic()
            if now >= next_sample:
                samples.append({"t": round(now - t0, 2), "daemon": _proc(daemon.pid),
                                "sitl": _proc(sitl.pid)})
                next_sample += SAMPLE_S
            if now >= next_report:
                progress(f"  soak {now - t0:5.0f} s: daemon rss {samples[-1]['daemon']['rss_kb']}"
                         f" kB, {sitl_status[:60]}")
                next_report += 60.0
            drain()
            if daemon.poll() is not None:
                raise RuntimeError(f"the daemon exited mid-soak: {events[-3:]}")
            time.sleep(0.1)
        time.sleep(1.1)
        drain()
        daemon.send_signal(signal.SIGTERM)
        code = daemon.wait(timeout=10)
    finally:
        for p in (daemon, sitl):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait(timeout=5)
    return _figures(minutes, samples, events, sitl_status, code)


def _growth(samples: list[dict], who: str, key: str) -> tuple[int, int]:
    """(after the warm-up, at the end): the plan worker thread and the allocator's first
    arenas appear during the warm-up; growth after it is what a long flight would accumulate."""
    warm = [s for s in samples if s["t"] >= samples[-1]["t"] * WARMUP_FRACTION]
    return warm[0][who][key], samples[-1][who][key]


def _figures(minutes, samples, events, sitl_status, exit_code) -> dict:
    figs = [e for e in events if e.get("event") == "figures" and e.get("state") in
            ("flying", "holding")]
    legs = sum(1 for e in events if e.get("event") == "state" and e.get("to") == "flying"
               and str(e.get("reason", "")).startswith("to "))
    first, last = figs[0], figs[-1]
    out = {"minutes": minutes, "plant": "tacguide sitl (real process, real time, loopback)",
           "legs": legs, "ticks": last["ticks"] - first["ticks"],
           "misses": last["misses"] - first["misses"],
           "late_max_ms": max(e["late"].get("max_ms", 0) for e in figs),
           "compute_max_ms": max(e["compute"].get("max_ms", 0) for e in figs),
           "brakes": last["brakes"] - first["brakes"],
           "daemon_exit": exit_code, "sitl_status": sitl_status}
    m = re.search(r"collisions=(\d+)", sitl_status)
    out["collisions"] = int(m[1]) if m else None
    out["offboard"] = " OFFBOARD " in sitl_status
    for who in ("daemon", "sitl"):
        rss0, rss1 = _growth(samples, who, "rss_kb")
        out[who] = {"rss_after_warmup_kb": rss0, "rss_end_kb": rss1,
                    "rss_growth_pct": round(100.0 * (rss1 - rss0) / rss0, 2),
                    "fds": list(_growth(samples, who, "fds")),
                    "threads": list(_growth(samples, who, "threads"))}
    out["samples"] = samples
    # where a miss or a failsafe happened: the figures once a second, every state change
    out["timeline"] = [[e["t"], e["state"], e["misses"], e["compute"].get("max_ms"),
                        e["late"].get("max_ms")] for e in events if e.get("event") == "figures"]
    out["states"] = [[e["t"], e["to"], e.get("reason")] for e in events
                     if e.get("event") == "state" and e.get("to") != "flying"]
    return out


def verdict(r: dict) -> list[str]:
    """What missed its target (empty: all held)."""
    bad = []
    if r["misses"] > r["ticks"] // 50:
        bad.append(f"misses {r['misses']} > ticks/50 ({r['ticks']})")
    for who in ("daemon", "sitl"):
        w = r[who]
        if w["rss_growth_pct"] >= 5.0:
            bad.append(f"{who} memory grew {w['rss_growth_pct']} %")
        if w["fds"][1] > w["fds"][0]:
            bad.append(f"{who} file descriptors {w['fds'][0]} -> {w['fds'][1]}")
        if w["threads"][1] > w["threads"][0]:
            bad.append(f"{who} threads {w['threads'][0]} -> {w['threads'][1]}")
    if r["collisions"] != 0:
        bad.append(f"collisions {r['collisions']}")
    if not r["offboard"]:
        bad.append("not in OFFBOARD at the end")
    if r["legs"] < 2:
        bad.append(f"only {r['legs']} legs flown")
    return bad


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="bench_soak")
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--quick", action="store_true", help="one minute")
    args = ap.parse_args(argv)
    minutes = 1.0 if args.quick else args.minutes
    r = soak(minutes)
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "soak.json").write_text(json.dumps(r, indent=1))
    print(f"soak {minutes:g} min: {r['legs']} legs, {r['ticks']} ticks, {r['misses']} missed, "
          f"late max {r['late_max_ms']} ms, compute max {r['compute_max_ms']} ms, "
          f"collisions {r['collisions']}, offboard {r['offboard']}")
    for who in ("daemon", "sitl"):
        w = r[who]
        print(f"  {who:6s} rss {w['rss_after_warmup_kb']} -> {w['rss_end_kb']} kB "
              f"({w['rss_growth_pct']:+.2f} %), fds {w['fds']}, threads {w['threads']}")
    bad = verdict(r)
    for b in bad:
        print(f"  MISSED TARGET: {b}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
