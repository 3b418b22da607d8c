"""The daemon as users run it: ``tacguide sitl`` and ``tacguide run`` as processes on loopback.

Measured, from the daemon's own exit summary (service/daemon/runner.py) and its event lines:
    start-up   process start -> sockets open ("listening") and -> ready (link and pose live,
               kernels warm), on a cold numba cache (a fresh NUMBA_CACHE_DIR) and a warm one
    hidden     the L-wall hidden-goal flight: tick compute (median, p99, max), tick start
               lateness p99, setpoint-stream interval (median, p99, max), deadline misses, pose
               age at use (median, p99), and the worst stream gap while a plan ran (the plan
               events' times against the stream's)
    waypoints  back and forth between two waypoints for ``--minutes`` (default 5), the same
               figures over the long run
Anchor: every time is reported beside the stream period (20 ms) and the tick period (100 ms) it
must fit in, and beside the same machine's one-process tick (``tacguide fly``'s figures are in
bench_flights): absolute times do not carry between machines.

    python -m benchmarks.run daemon [--minutes M] [--skip-cold]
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
import threading
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"
REPO = Path(__file__).resolve().parents[1]


def _port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _spawn(args, env=None):
    p = subprocess.Popen([sys.executable, "-m", "service.cli", *args], cwd=REPO, env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines: list[tuple[float, str]] = []

    def read():
        for line in p.stdout:
            lines.append((time.monotonic(), line.rstrip("\n")))

    threading.Thread(target=read, daemon=True).start()
    return p, lines


def _wait(lines, pred, timeout):
    end = time.monotonic() + timeout
    seen = 0
    while time.monotonic() < end:
        while seen < len(lines):
            t, line = lines[seen]
            seen += 1
            if pred(line):
                return t, line
        time.sleep(0.02)
    raise TimeoutError(f"no matching line in {timeout} s; last: {lines[-5:]}")


def _event(line: str) -> dict | None:
    try:
        e = json.loads(line)
    except ValueError:
        return None
    return e if isinstance(e, dict) else None


def _is(kind: str, **match):
    def pred(line):
        e = _event(line)
        return bool(e and e.get("event") == kind and all(
            str(v) in str(e.get(k, "")) for k, v in match.items()))
    return pred


def flight(goals: list[str], seconds: float | None, env=None, progress=print) -> dict:
    """One SITL + daemon run; ``goals`` N,E,D strings flown in turn (a mission file), or until
    ``seconds`` have passed at the end of the mission."""
    port = _port()
    sitl, slines = _spawn(["sitl", "--world", "lwall_cage", "--mavlink",
                           f"udpin:127.0.0.1:{port}"], env)
    cfg = Path(tempfile.mkdtemp()) / "bench.toml"
    wps = "".join(f"[[mission.waypoints]]\ngoal = [{g}]\nhold_s = 0.5\n" for g in goals)
    cfg.write_text('[log]\nlevel = "debug"\n' + wps)
    try:
        _wait(slines, lambda s: "ready" in s, 240)
        t0 = time.monotonic()
        daemon, dlines = _spawn(["run", "--config", str(cfg), "--world", "lwall_cage",
                                 "--mavlink", f"udpout:127.0.0.1:{port}"], env)
        t_listen, _ = _wait(dlines, _is("listening"), 60)
        t_ready, _ = _wait(dlines, _is("ready"), 240)
        progress(f"  daemon listening after {t_listen - t0:.2f} s, ready after "
                 f"{t_ready - t0:.2f} s")
        _wait(dlines, _is("state", to="flying"), 60)
        _wait(dlines, _is("state", reason="mission done"), 60 + 2 * (seconds or 0))
        daemon.send_signal(signal.SIGTERM)
        daemon.wait(timeout=10)
        _, line = _wait(dlines, _is("summary"), 10)
        summary = _event(line)
        plans = [_event(x) for _, x in dlines if _is("plan")(x)]
        stalls = [_event(x) for _, x in dlines if _is("stall")(x)]
        return {"listening_s": round(t_listen - t0, 3), "ready_s": round(t_ready - t0, 3),
                "summary": summary, "plans": len(plans),
                "stalls": [(s["t"], s["gap_ms"]) for s in stalls]}
    finally:
        for p in (locals().get("daemon"), sitl):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait(timeout=5)


def _row(name: str, r: dict) -> str:
    s = r["summary"]
    c, late, gap, age = s["compute"], s["late"], s["stream_gap"], s["pose_age"]
    return (f"{name:<10} tick {c['median_ms']:6.2f} / {c['p99_ms']:6.2f} / {c['max_ms']:7.2f} ms"
            f"  late p99 {late['p99_ms']:6.2f}  stream {gap['median_ms']:5.1f} / "
            f"{gap['p99_ms']:5.1f} / {gap['max_ms']:6.1f} ms  misses {s['misses']}  pose age "
            f"{age['median_ms']:5.1f} / {age['p99_ms']:5.1f} ms  plans {r['plans']}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="bench_daemon")
    ap.add_argument("--minutes", type=float, default=5.0, help="the waypoint flight's length")
    ap.add_argument("--skip-cold", action="store_true", help="no cold-cache start-up run")
    args = ap.parse_args(argv or [])
    hidden, start, open_ = "7.0, 2.0, -1.0", "1.5, 3.0, -1.0", "5.4, 0.4, -1.0"
    out: dict = {"stream_period_ms": 20.0, "tick_period_ms": 100.0}
    def attempt(name, *a):
        try:
            out[name] = flight(*a)
        except TimeoutError as exc:  # a flight that did not finish is a result too
            out[name] = {"failed": str(exc)[:2000]}
            print(f"  {name}: did not finish: {str(exc)[:300]}", flush=True)

    if not args.skip_cold:
        print("daemon: cold start (fresh numba cache: every kernel compiles)", flush=True)
        with tempfile.TemporaryDirectory() as cache:
            attempt("cold", [hidden], None, dict(os.environ, NUMBA_CACHE_DIR=cache))
    print("daemon: warm start, the hidden goal", flush=True)
    attempt("hidden", [hidden], None)
    n = max(1, int(args.minutes * 60 / 16))  # ~8 s a leg, there and back
    print(f"daemon: {args.minutes:g} min between waypoints ({2 * n} legs)", flush=True)
    attempt("waypoints", [hidden, start, open_, start] * ((n + 1) // 2), args.minutes * 60)
    out["minutes"] = args.minutes
    out["load_average"] = os.getloadavg()
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "daemon.json").write_text(json.dumps(out, indent=1))
    ok = [k for k in ("cold", "hidden", "waypoints") if k in out and "failed" not in out[k]]
    for k in ok:
        print(f"  start-up {k:<9} listening {out[k]['listening_s']:.2f} s  ready "
              f"{out[k]['ready_s']:.2f} s")
    for k in ("hidden", "waypoints"):
        if k in ok:
            print(_row(k, out[k]))
    print(f"  load average during the run: {out['load_average']}")
    _draw({k: out[k] for k in ok})
    return 0 if len(ok) == 3 - args.skip_cold else 1


def _draw(out: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4))
    names = [k for k in ("hidden", "waypoints") if k in out]
    keys = ("compute", "late", "stream_gap", "pose_age")
    width = 0.35
    for i, name in enumerate(names):
        s = out[name]["summary"]
        ax.bar([j + i * width for j in range(len(keys))], [s[k]["p99_ms"] for k in keys], width,
               label=f"{name} p99")
    ax.axhline(20.0, color="k", ls=":", label="stream period 20 ms")
    ax.set_xticks([j + width / 2 for j in range(len(keys))], keys)
    ax.set_ylabel("ms")
    ax.set_title("tacguide run on the SITL: p99 of the daemon's figures")
    ax.legend()
    fig.tight_layout()
    fig.savefig(RESULTS / "daemon.png", dpi=100)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
