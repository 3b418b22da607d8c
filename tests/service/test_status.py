"""``tacguide status`` against a real ZenohBridge on 127.0.0.1 publishing its state."""

import argparse
import socket
import threading

import pytest

zenoh = pytest.importorskip("zenoh")

from service.commands import status  # noqa: E402
from service.zenoh_bridge import ZenohBridge  # noqa: E402
from service.zenoh_session import ZenohSettings  # noqa: E402

pytestmark = pytest.mark.network


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _run(*argv) -> int:
    parser = argparse.ArgumentParser()
    status.register(parser.add_subparsers())
    args = parser.parse_args(["status", *argv])
    return args.func(args)


def test_render_flattens_the_state():
    text = status.render(
        {"mission": "FLYING", "goal": [1.0, 2.0, -1.0], "tick": {"solve_ms": 1.23456}, "n": 3,
         "plan": [[0, 0, 0]] * 40}, "uav1", 0.25, True)  # fmt: skip
    lines = text.splitlines()
    assert lines[0] == "tacguide/uav1: state 0.2 s old, alive"
    rows = {line.split()[0]: line.split(None, 1)[1] for line in lines[1:]}
    assert rows == {"mission": "FLYING", "goal": "[1, 2, -1]", "tick.solve_ms": "1.235",
                    "n": "3", "plan": "[40 items]"}


def test_status_shows_a_running_bridges_state(capsys):
    port = _port()
    settings = ZenohSettings(mode="peer", connect=(), listen=(f"tcp/127.0.0.1:{port}",))
    stop = threading.Event()
    with ZenohBridge(settings, "uav1") as bridge:
        assert bridge.ready.wait(10.0), "the bridge's session did not open"

        def publish():
            while not stop.wait(0.05):
                bridge.publish_state({"mission": "HOLD", "map_age_s": 1.5})
        t = threading.Thread(target=publish, daemon=True)
        t.start()
        try:
            rc = _run("--vehicle", "uav1", "--connect", f"tcp/127.0.0.1:{port}", "--once",
                      "--timeout", "10")
        finally:
            stop.set()
            t.join(5)
    out = capsys.readouterr().out
    assert rc == 0 and "tacguide/uav1: state" in out and ", alive" in out
    assert "mission" in out and "HOLD" in out and "map_age_s" in out


def test_no_daemon_is_said_in_one_line(capsys):
    port = _port()
    settings = ZenohSettings(mode="peer", connect=(), listen=(f"tcp/127.0.0.1:{port}",))
    with ZenohBridge(settings, "other") as bridge:  # a session to connect to, not that vehicle
        assert bridge.ready.wait(10.0), "the bridge's session did not open"
        rc = _run("--vehicle", "uav9", "--connect", f"tcp/127.0.0.1:{port}", "--once",
                  "--timeout", "0.5")
    err = capsys.readouterr().err
    assert rc == 1 and "no state on tacguide/uav9/state within 0.5 s" in err
    assert err.count("\n") == 1
