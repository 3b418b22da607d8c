"""Observers in the daemon (issue 14): the configuration's (or the world's) observers reach the
stack with the cover they imply, a message on tacguide/<vehicle>/observers replaces them in any
state, and, as processes on loopback, ``tacguide observers`` tells a flying daemon who to hide
from: it answers, replans, and the flight still reaches with no collision. Every wait is
bounded."""

from __future__ import annotations

import numpy as np
import pytest

from common.world import Observer, load_world
from guidance.obstacle_map import ObstacleMap
from guidance.planner import CoverMode
from protocol.observers_message import parse_observers_message
from service.daemon.config import DaemonConfig, ObserverSection
from service.daemon.core import DaemonCore

WATCHED = load_world("lwall_watched")


@pytest.fixture(scope="module")
def omap():
    return ObstacleMap.from_world(WATCHED, resolution=0.1, vehicle_radius=0.35)


def core_for(cfg, omap, observers):
    return DaemonCore(cfg, omap, plan_inline=True, observers=observers)


def test_the_worlds_observers_reach_the_stack_with_sight_cover(omap):
    from dataclasses import replace

    from service.daemon.build import configured_observers

    cfg = DaemonConfig()
    cfg = replace(cfg, guidance=replace(cfg.guidance, world="lwall_watched"))
    observers = configured_observers(cfg, WATCHED.observers)
    core = core_for(cfg, omap, observers)
    assert core.stack.settings.cover is CoverMode.SIGHT
    assert core.stack.observers == WATCHED.observers
    wall = core_for(replace(cfg, guidance=replace(cfg.guidance, cover="wall")), omap, observers)
    assert wall.stack.settings.cover is CoverMode.WALL


def test_a_message_replaces_the_observers_in_any_state(omap):
    from dataclasses import replace

    cfg = DaemonConfig()
    sections = (ObserverSection(position_ned=(2.0, 5.0, -1.0), range_m=6.0, name="a"),)
    cfg = replace(cfg, guidance=replace(cfg.guidance, world="lwall_watched",
                                        observers=sections))
    from service.daemon.build import configured_observers

    (a,) = configured_observers(cfg, WATCHED.observers)  # the file's, not the world's
    assert a.range == 6.0 and a.name == "a"
    core = core_for(cfg, omap, (a,))
    msg = parse_observers_message(b'{"observers": [{"position": [9, 1, -1], "name": "b"}, '
                                  b'{"position": [3, 1, -1], "weight": 0.5}], "id": 4}')
    ok, why = core.command(msg, 1.0)  # still waiting for the link: taken all the same
    assert ok and "2 observer(s)" in why, why
    assert [o.name for o in core.stack.observers] == ["b", "observer1"]
    ev = [e for e in core.drain_events() if e["event"] == "observers"][-1]
    assert ev["count"] == 2 and ev["source"] == "zenoh" and ev["cover"] == "sight"
    ok, why = core.command(parse_observers_message(b"[]"), 2.0)
    assert ok and core.stack.observers == ()


def test_observers_under_wall_cover_are_kept_and_said_to_change_nothing(omap):
    from dataclasses import replace

    cfg = DaemonConfig()
    cfg = replace(cfg, guidance=replace(cfg.guidance, cover="wall"))
    core = core_for(cfg, omap, ())
    ok, why = core.command(parse_observers_message(b'[{"position": [9, 1, -1]}]'), 0.5)
    assert ok and "cover is wall" in why
    assert isinstance(core.stack.observers[0], Observer)
    np.testing.assert_array_equal(core.stack.observers[0].position, [9, 1, -1])


@pytest.mark.slow
def test_the_daemon_flies_the_sitl_out_of_the_sentrys_sight():
    """The daemon's core on the simulator's clock (service/sitl_flight.py), the watched L-wall:
    with sight cover the flight reaches with no collision, every MPC solve usable (the capped
    exposure pull, guidance/fmpc/tactical.py), and is seen less, with fewer expected
    detections, than the shortest and the wall-cover flights (exposure from the exact fields
    of the flown track, guidance.visibility)."""
    from dataclasses import replace

    from guidance.stack import StackSettings
    from guidance.visibility import DetectionModel, Visibility
    from guidance.visibility.exposure import trajectory_exposure
    from service.sitl_flight import fly_sitl

    omap = ObstacleMap.from_world(WATCHED, resolution=0.1, vehicle_radius=0.35)
    vis, model = Visibility.of(omap, WATCHED.observers), DetectionModel()
    seen = {}
    for mode in (CoverMode.NONE, CoverMode.WALL, CoverMode.SIGHT):
        s = StackSettings(cover=mode)
        if mode is CoverMode.NONE:
            s = replace(s, w_obs=0.0, planner=s.planner.baseline())
        f = fly_sitl(WATCHED, "north_east", s, observers=WATCHED.observers, max_time=25.0)
        assert f.time_to_goal is not None and f.collisions == 0, mode
        assert set(f.statuses) == {"ok"}, (mode, f.statuses)  # no tick without a usable solve
        seen[mode] = trajectory_exposure(vis, model, f.time_s, f.pos_ned)
    sight = seen[CoverMode.SIGHT]
    for other in (CoverMode.NONE, CoverMode.WALL):
        assert sight.time_visible < 0.5 * seen[other].time_visible, (other, seen)
        assert sight.integrated_rate < 0.25 * seen[other].integrated_rate, (other, seen)
