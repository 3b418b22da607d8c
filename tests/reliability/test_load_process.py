"""The machine under load during a real-process flight: another process burns a core (a busy
loop, as long as the flight) while ``tacguide run`` flies the SITL round the L-wall. Tick misses
and lateness are read from the daemon's own "figures" events (``[log] level = "debug"``, one a
second: ``misses`` counts skipped 10 Hz deadlines, ``late`` the lateness of the ticks that ran).
The same flight without the burner is the reference."""

from __future__ import annotations

import subprocess
import sys

import pytest

from tests.reliability.procs import Flight, events

pytestmark = [pytest.mark.network, pytest.mark.slow]
DEBUG = '[log]\nlevel = "debug"\n'


def figures(proc) -> list[dict]:
    proc.drain()
    return [e for e in map(events, proc.all) if e and e.get("event") == "figures"]


def fly(tmp_path, burn: bool) -> dict:
    f = Flight(tmp_path, config=DEBUG)
    burner = None
    try:
        f.start_sitl()
        if burn:
            burner = subprocess.Popen([sys.executable, "-c", "while True: pass"])
        f.start_daemon()
        f.wait_state(lambda e: e["to"] == "flying", 90.0)
        start = figures(f.daemon)[-1]
        f.done(120.0)
        status = f.sitl_line(timeout=5.0)
        end = figures(f.daemon)[-1]
    finally:
        if burner is not None:
            burner.kill()
            burner.wait(timeout=5)
        f.stop()
    flying = [e for e in figures(f.daemon) if e["t"] > start["t"]]
    return {"ticks": end["ticks"] - start["ticks"], "misses": end["misses"] - start["misses"],
            "late_p99_ms": max(e["late"].get("p99_ms", 0) for e in flying),
            "late_max_ms": max(e["late"].get("max_ms", 0) for e in flying),
            "compute_max_ms": max(e["compute"].get("max_ms", 0) for e in flying),
            "collisions": status["collisions"], "mode": status["mode"],
            "per_second": [(e["misses"], e["compute"].get("max_ms"), e["late"].get("max_ms"))
                           for e in flying]}


def test_a_core_burnt_by_another_process_costs_no_tick_beyond_the_budget(tmp_path):
    quiet = fly(tmp_path / "quiet", burn=False)
    loaded = fly(tmp_path / "loaded", burn=True)
    print(f"\nflying, no load: {quiet}\nflying, a core burnt: {loaded}")
    for r in (quiet, loaded):
        assert r["collisions"] == 0 and r["mode"] == "OFFBOARD"
        assert r["ticks"] > 30
        # the budget: at most one 10 Hz deadline in 50 missed, no tick later than a period
        assert r["misses"] <= r["ticks"] // 50
        assert r["late_max_ms"] < 100.0
