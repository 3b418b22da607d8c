"""``tacguide observers`` tells a flying daemon who to hide from, as processes on loopback: the
SITL and ``tacguide run`` on the watched L-wall (the world's sentry: sight cover), zenoh between
the daemon and the command. Mid-flight a second observer is sent: the command prints the
daemon's acceptance and exits 0, the daemon logs the new set and replans, and the flight still
reaches the goal with no collision (the SITL's count). A world with no observers is a bad
flag, and no daemon listening is exit 2 with the reason. Every wait is bounded; only 127.0.0.1."""

from __future__ import annotations

import subprocess
import sys

import pytest

from common.world import load_world
from tests.service.test_daemon_process import REPO, Proc, events, free_port, stop_all

pytestmark = [pytest.mark.network, pytest.mark.slow]

WORLD = load_world("lwall_watched")
GOAL = WORLD.goal("north_east")


def tacguide(*argv, timeout=60.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "service.cli", *argv], cwd=REPO,
                          capture_output=True, text=True, timeout=timeout)


def test_no_daemon_listening_is_exit_2_with_the_reason():
    port = free_port()
    r = tacguide("observers", "--observer", "3,1,-1", "--listen", f"tcp/127.0.0.1:{port}",
                 "--vehicle", "nobody", "--timeout", "1")
    assert r.returncode == 2 and "no daemon subscribes to tacguide/nobody/observers" in r.stderr


def test_a_flying_daemon_takes_new_observers_replans_and_reaches(tmp_path):
    port, zport = free_port(), free_port()
    sitl = Proc(["sitl", "--world", "lwall_watched", "--mavlink", f"udpin:127.0.0.1:{port}"])
    daemon = None
    try:
        sitl.wait_for(lambda s: "ready" in s, 120.0)
        daemon = Proc(["run", "--world", "lwall_watched", "--goal", ",".join(map(str, GOAL)),
                       "--mavlink", f"udpout:127.0.0.1:{port}", "--log-dir", str(tmp_path),
                       "--zenoh-listen", f"tcp/127.0.0.1:{zport}", "--vehicle", "w"],
                      stderr_to_stdout=False)
        daemon.wait_for(lambda s: (e := events(s)) is not None and e.get("event") == "state"
                        and e.get("to") == "flying", 90.0)
        r = tacguide("observers", "--observer", "3,1,-1,8", "--observer", "9,1,-1",
                     "--connect", f"tcp/127.0.0.1:{zport}", "--vehicle", "w", "--timeout", "10")
        assert r.returncode == 0, r.stdout + r.stderr
        assert "2 sent on tacguide/w/observers: accepted" in r.stdout
        got = daemon.wait_for(lambda s: (e := events(s)) is not None and
                              e.get("event") == "observers", 10.0)
        assert events(got)["count"] == 2 and events(got)["cover"] == "sight"
        daemon.wait_for(lambda s: (e := events(s)) is not None and e.get("event") == "plan", 10.0)
        bad = tacguide("observers", "--world", "lwall_cage", "--connect",
                       f"tcp/127.0.0.1:{zport}", "--vehicle", "w", "--timeout", "5")
        assert bad.returncode == 2 and "lists no observers" in bad.stderr
        daemon.wait_mission_done(60.0)
        line = sitl.wait_for(lambda s: "collisions=" in s, 5.0)
        assert "collisions=0" in line
    finally:
        if daemon is not None:  # shown by pytest when the test fails
            daemon.drain()
            print("\n".join(x for x in daemon.all if "figures" not in x))
        stop_all(daemon, sitl)
