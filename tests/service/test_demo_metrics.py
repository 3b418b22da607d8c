"""The demo's planner and corridor figures from a daemon log written here by hand: only the
events inside the flight window (first ``flying`` to the first ``arrived``) count, and a log
from before the daemon reported the corridor gives None rather than a made-up figure."""

import json

import pytest

from service.demo.metrics import MetricsError, corridor_figures, daemon_events, planner_figures


def log(tmp_path, events):
    path = tmp_path / "daemon.log"
    path.write_text("".join(json.dumps({"level": "info", **e}) + "\n" for e in events))
    return daemon_events(path)


def fig(t, median, p99, mx, n=10):
    return {"t": t, "event": "figures", "misses": 0,
            "corridor": {"n": n, "median_ms": median, "p99_ms": p99, "max_ms": mx}}


def plan(t, ms, status="ok"):
    return {"t": t, "event": "plan", "status": status, "trigger": "new_goal", "ms": ms,
            "expansions": 100, "segments": 5, "duration_s": 2.5}


def test_only_the_flight_window_counts(tmp_path):
    events = log(tmp_path, [
        plan(0.5, 999.0),  # before flying: a takeoff-time plan is not the flight's
        fig(1.0, 50.0, 60.0, 70.0),
        {"t": 2.0, "event": "state", "from": "offboard", "to": "flying", "reason": "to"},
        plan(2.1, 120.0), fig(3.0, 1.0, 2.0, 3.0), plan(3.5, 40.0, "no_path"),
        fig(4.0, 3.0, 9.0, 12.0),
        {"t": 4.5, "event": "arrived", "goal": [0, 0, 0]},
        fig(5.0, 5.0, 5.0, 5.0),  # the second that holds the arrival still counts
        fig(6.5, 80.0, 90.0, 99.0), plan(7.0, 30.0),  # after it: not
    ])
    p = planner_figures(events)
    assert p["plans"] == 2 and p["ms"] == [120.0, 40.0] and p["status"] == ["ok", "no_path"]
    c = corridor_figures(events)
    assert c == {"median_ms": 3.0, "p99_ms": 9.0, "max_ms": 12.0, "ticks": 30}


def test_an_old_log_has_no_corridor_and_no_plan_ms(tmp_path):
    events = log(tmp_path, [
        {"t": 1.0, "event": "state", "from": "offboard", "to": "flying", "reason": "to"},
        {"t": 1.1, "event": "plan", "status": "ok", "trigger": "new_goal", "ms": None},
        {"t": 2.0, "event": "figures", "misses": 0, "compute": {"n": 0}},
    ])
    assert corridor_figures(events) is None
    assert planner_figures(events)["ms"] == [None]


def test_a_log_that_never_flew_is_named(tmp_path):
    with pytest.raises(MetricsError, match="flying"):
        planner_figures(log(tmp_path, [plan(1.0, 5.0)]))
