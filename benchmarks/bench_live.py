"""The live view's cost to the daemon: the tick's figures with the view off and on, side by side.

    python -m benchmarks.run live    (or: python -m benchmarks.bench_live [--quick])

Flights of the daemon's core to lwall_cage's hidden goal in one process (service/live/flight.py),
paced to the wall clock as the daemon runs, alternately without and with a LiveView (serving on
a loopback port to one viewer process subscribed to every topic, recording an MCAP file).
Per mode, over every tick:
  on_tick     the hook's wall time and its thread's CPU time, ms (off: the runner calls
              nothing; shown as the cost of a bare snapshot, ``take_snapshot``, any hook's floor)
  control     a bare snapshot timed just before the hook in the same tick: the scheduler's
              share of the tails (">2 ms ctl/hook": the fraction of calls over 2 ms of each)
  compute     the guidance tick's compute time (DaemonCore.figures["compute"]), ms
  worker      the view's worker per snapshot, ms; snapshots dropped (newest wins)
Target: on_tick's CPU time p99 under ON_TICK_P99_MS with the view on (exit 1 otherwise). The
machine's load is printed with the figures: on a shared two-core machine the wall-time tails
are mostly the scheduler's. Writes benchmarks/results/live.json.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from common.world import load_world
from service.live.flight import fly_hooked
from service.live.probe import Viewer
from service.live.snapshot import take_snapshot
from service.live.view import LiveView

RESULTS = Path(__file__).resolve().parent / "results"
ON_TICK_P99_MS = 2.0


def _summary(values_s) -> dict:
    v = np.asarray(values_s, float) * 1e3
    return {"n": int(len(v)), "median_ms": round(float(np.median(v)), 3),
            "p99_ms": round(float(np.percentile(v, 99)), 3), "max_ms": round(float(v.max()), 3)}


def fly(world, live: bool, directory: str) -> dict:
    hook_s: list[float] = []
    hook_cpu: list[float] = []
    control_s: list[float] = []  # a bare snapshot just before the hook, same tick
    view = viewer = None
    if live:
        view = LiveView(world, port=0, mcap_path=Path(directory) / f"bench_{time.time_ns()}.mcap",
                        scene_name="bench")
        viewer = Viewer(view.port)
        viewer.wait_ready()

    def on_tick(core, now):
        t0 = time.perf_counter()
        take_snapshot(core, now)
        control_s.append(time.perf_counter() - t0)
        t0, c0 = time.perf_counter(), time.thread_time()
        if view is not None:
            view(core, now)
        else:
            take_snapshot(core, now)
        hook_s.append(time.perf_counter() - t0)
        hook_cpu.append(time.thread_time() - c0)

    try:
        core, _ = fly_hooked(world, "hidden", on_tick)
    finally:
        if view is not None:
            view.close()
    row = {"live": live, "on_tick": _summary(hook_s), "on_tick_cpu": _summary(hook_cpu),
           "control": _summary(control_s),
           "over_2ms": [float(np.mean(np.asarray(v) > 2e-3)) for v in (control_s, hook_s)],
           "compute": core.figures["compute"].summary(), "ticks": core.counts["ticks"]}
    if view is not None:
        row.update(worker=view.busy.summary(), dropped=view.counts["dropped"],
                   errors=view.counts["errors"], viewer_messages=len(viewer.result().messages))
    return row


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="bench_live", description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one flight per mode (default two)")
    args = ap.parse_args(argv)
    world = load_world("lwall_cage")
    fly(world, False, "")  # warm the kernels (numba) before anything is measured
    rows = []
    with tempfile.TemporaryDirectory() as d:
        for _ in range(1 if args.quick else 2):
            for live in (False, True):
                rows.append(fly(world, live, d))
    out = {"load_average": os.getloadavg(), "cpus": os.cpu_count(), "flights": rows}
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
    print(f"{'view':5} {'on_tick med/p99/max ms':>24} {'cpu p99':>8} {'compute med/p99/max ms':>24}"
          f" {'worker med/p99 ms':>18} {'dropped':>7} {'>2 ms ctl/hook':>15}")
    for r in rows:
        o, c = r["on_tick"], r["compute"]
        w = r.get("worker", {})
        print(f"{'on' if r['live'] else 'off':5} {o['median_ms']:7.3f} {o['p99_ms']:7.3f} "
              f"{o['max_ms']:8.3f} {r['on_tick_cpu']['p99_ms']:8.3f} "
              f"{c['median_ms']:7.3f} {c['p99_ms']:7.3f} {c['max_ms']:8.3f} "
              f"{w.get('median_ms', float('nan')):8.3f} {w.get('p99_ms', float('nan')):8.3f} "
              f"{r.get('dropped', 0):7d} {r['over_2ms'][0]:7.1%} {r['over_2ms'][1]:7.1%}")
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "live.json").write_text(json.dumps(out, indent=1))
    worst = max(r["on_tick_cpu"]["p99_ms"] for r in rows if r["live"])
    return 0 if worst < ON_TICK_P99_MS else 1


if __name__ == "__main__":
    raise SystemExit(main())
