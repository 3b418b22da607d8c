"""The L-wall open-side criterion of issue 14, flown on the SITL through the daemon's core.

lwall_open_side (common/worlds/lwall_open_side.json: a sentry at the south end of the cage's
open east side, watching up it; the goal hidden beyond the short leg): the line-of-sight
flight must be seen at least 5 x less than the shortest path and 2 x less than the
wall-proximity flight, with time to goal at most 50 % longer. Exposure is measured apart from
the guidance: guidance.visibility.trajectory_exposure of the simulator's true positions up to
arrival, from the exact visibility fields of the world's observer. The scene's premise (start
out of the cone, goal in its direction but behind the wall, the lane in plain view) is checked
on the box geometry alone, with no visibility code.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from benchmarks.bench_threat_flights import until_arrival
from common.world import load_world
from guidance.obstacle_map import ObstacleMap
from guidance.planner import CoverMode
from guidance.stack import StackSettings
from guidance.visibility import DetectionModel, Visibility
from guidance.visibility.exposure import trajectory_exposure


@pytest.fixture(scope="module")
def flights():  # about 10 s: three SITL flights
    from service.sitl_flight import fly_sitl

    world = load_world("lwall_open_side")
    omap = ObstacleMap.from_world(world, resolution=0.1, vehicle_radius=0.35)
    vis, model = Visibility.of(omap, world.observers), DetectionModel()
    out = {}
    for mode in (CoverMode.NONE, CoverMode.WALL, CoverMode.SIGHT):
        s = StackSettings(cover=mode)  # the defaults: W_SEEN, w_exposure
        if mode is CoverMode.NONE:
            s = replace(s, w_obs=0.0, planner=s.planner.baseline())
        f = fly_sitl(world, "beyond", s, observers=world.observers, max_time=30.0)
        n = until_arrival(f)
        out[mode] = (f, trajectory_exposure(vis, model, f.time_s[:n], f.pos_ned[:n]))
    return out


def _blocked(world, eye, p, n=2000) -> bool:
    """The segment eye -> p passes through a box (dense samples; no visibility code)."""
    seg = eye + np.linspace(0.0, 1.0, n)[:, None] * (p - eye)
    return bool(world.collides(seg).any())


def test_the_scene_hides_the_start_by_the_cone_and_the_goal_by_the_wall():
    world = load_world("lwall_open_side")
    (sentry,) = world.observers
    eye, axis, half = sentry.position, sentry.fov_direction, sentry.fov_half_angle
    rng = np.random.default_rng(0)
    ball = rng.normal(size=(200, 3))
    ball = 0.25 * ball / np.linalg.norm(ball, axis=1)[:, None]  # the vehicle's 0.25 m sphere

    def angle(p):
        d = p - eye
        return float(np.arccos(d @ axis / np.linalg.norm(d)))

    assert all(angle(world.start + b) > half for b in ball)  # out of the cone
    goal = world.goal("beyond")
    assert angle(goal) < half  # in the cone's direction, so only the wall hides it
    assert all(_blocked(world, eye, goal + b) for b in ball)
    # the lane along the wall's near side is in plain view: the hiding is not free
    lane = [np.array([x, 5.2, -1.0]) for x in (4.0, 5.0, 6.0, 7.0)]
    assert not any(_blocked(world, eye, p) for p in lane)
    assert all(angle(p) < half for p in lane)


@pytest.mark.slow
def test_every_flight_reaches_the_hidden_goal_without_collision(flights):
    for mode, (f, _) in flights.items():
        assert f.reached and f.collisions == 0, (mode, f.time_to_goal, f.collisions)
        assert set(f.statuses) == {"ok"}, (mode, f.statuses)


@pytest.mark.slow
def test_the_sight_flight_meets_the_open_side_criterion(flights):
    (short_f, short), (_, wall), (sight_f, sight) = (
        flights[m] for m in (CoverMode.NONE, CoverMode.WALL, CoverMode.SIGHT))
    # measured (seconds in sight): shortest 2.00, wall 4.60, sight 0.00
    assert short.time_visible >= 5 * sight.time_visible, (short, sight)
    assert wall.time_visible >= 2 * sight.time_visible, (wall, sight)
    assert sight_f.time_to_goal <= 1.5 * short_f.time_to_goal  # measured 7.6 against 7.0 s
    assert sight.integrated_rate < 0.2 * short.integrated_rate  # expected detections too
    assert sight.integrated_rate < 0.5 * wall.integrated_rate
    assert sight.longest_exposure < short.longest_exposure
