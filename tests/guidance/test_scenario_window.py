"""The demo's flight window (guidance/scenarios/window.py) against closed forms: a track at
constant speed departs and arrives at the times its straight-line geometry gives."""

import numpy as np
import pytest

from guidance.planner import PlannerConfig, plan
from guidance.scenarios.window import ARRIVE_M, DEPART_M, flight_window, plan_window_s


def _line(speed, dt=0.01, length=5.0):
    t = np.arange(0.0, length / speed + dt, dt)
    p = np.zeros((len(t), 3))
    p[:, 0] = np.minimum(speed * t, length)
    return t, p


def test_constant_speed_track_departs_and_arrives_at_the_closed_form_times():
    t, p = _line(2.0)
    goal = np.array([4.0, 0.0, 0.0])
    i0, i1 = flight_window(t, p, np.zeros(3), goal)
    # first sample strictly past DEPART_M, first within ARRIVE_M of x = 4
    assert t[i0] == pytest.approx(DEPART_M / 2.0, abs=0.011)
    assert t[i1] == pytest.approx((4.0 - ARRIVE_M) / 2.0, abs=0.011)
    assert np.linalg.norm(p[i0, :2]) > DEPART_M >= np.linalg.norm(p[i0 - 1, :2])
    assert np.linalg.norm(p[i1] - goal) <= ARRIVE_M < np.linalg.norm(p[i1 - 1] - goal)


def test_departure_is_horizontal_and_the_limit_and_a_missed_goal_give_none():
    t, p = _line(1.0)
    climb = p.copy()
    climb[:, 2] = -p[:, 0]  # straight up: never departs horizontally
    climb[:, 0] = 0.0
    assert flight_window(t, climb, np.zeros(3), np.array([0.0, 0.0, -3.0])) == (None, None)
    i0, i1 = flight_window(t, p, np.zeros(3), np.array([3.0, 2.0, 0.0]))
    assert i0 is not None and i1 is None  # passes 2 m from the goal
    goal = np.array([4.0, 0.0, 0.0])
    assert flight_window(t, p, np.zeros(3), goal, limit_s=1.0)[1] is None  # 3.65 s > 1 s
    assert flight_window(t, p, np.zeros(3), goal, limit_s=5.0)[1] is not None


def test_a_plan_window_is_shorter_than_its_duration_by_its_ends(empty_map):
    start, goal = np.array([1.0, 1.0, -1.0]), np.array([4.0, 1.0, -1.0])
    res = plan(empty_map, start, goal, PlannerConfig().baseline())
    tr = res.trajectory
    w = plan_window_s(tr, start, goal)
    t = tr.times(0.001)
    p = tr.sample(t)[0]
    # brute force on a dense sampling: the same definition, 1 ms apart
    d0 = t[np.argmax(np.linalg.norm(p[:, :2] - start[:2], axis=1) > DEPART_M)]
    d1 = t[np.argmax(np.linalg.norm(p - goal, axis=1) <= ARRIVE_M)]
    assert w == pytest.approx(d1 - d0, abs=0.051)
    assert w < tr.duration
    assert plan_window_s(tr, start, goal + np.array([0.0, 3.0, 0.0])) is None


@pytest.fixture(scope="module")
def empty_map():
    from common.world import Box, World
    from guidance.obstacle_map import ObstacleMap

    world = World(name="empty", bounds=Box("bounds", np.array([0.0, 0.0, -3.0]),
                                           np.array([6.0, 3.0, 0.0])),
                  obstacles=(Box("post", np.array([5.5, 2.5, -3.0]), np.array([5.9, 2.9, 0.0])),),
                  start=np.array([1.0, 1.0, -1.0]))
    return ObstacleMap.from_world(world, resolution=0.1)
