"""The demo's scenes flown by the daemon's core in simulated time (service/demo/simulated.py):
the tactical flight keeps its plan's pace (its lag behind its own plan, measured on the plan's
samples with the demo's definitions, is the baseline's), and keeps issue 12's cover figures."""

import pytest

from service.demo.scenes import scene_named
from service.demo.simulated import fly_scene


@pytest.fixture(scope="module")
def open_goal():
    s = scene_named("lwall_open")
    return {k: fly_scene(s, k) for k in ("tactical", "baseline")}


def test_the_open_goal_is_flown_at_its_plans_pace(open_goal):
    # before the attraction acted across the plan only: 0.85 s behind the plan (0.05 s baseline)
    lag = {k: f["time_to_goal_s"] - f["plan_time_to_goal_s"] for k, f in open_goal.items()}
    assert lag["tactical"] <= lag["baseline"] + 0.15, lag


def test_the_open_goal_keeps_twice_the_cover_and_its_clearance(open_goal):
    t, b = open_goal["tactical"], open_goal["baseline"]
    assert t["collisions"] == b["collisions"] == 0
    assert t["min_clearance_m"] > 0.0 and b["min_clearance_m"] > 0.0
    assert t["cover_fraction"] * t["time_to_goal_s"] >= 2.0 * b["cover_fraction"] * \
        b["time_to_goal_s"]
    assert t["mean_obstacle_distance_m"] < b["mean_obstacle_distance_m"]


def test_the_open_goal_is_reached_within_1_3_x_the_baseline_with_a_second_in_cover(open_goal):
    # issue 12: time to goal (departure to within 0.25 m, metrics.py) at most 30 % longer; the
    # baseline has no time in cover here, so "twice its cover" asks for some: a second of it
    t, b = open_goal["tactical"], open_goal["baseline"]
    assert t["time_to_goal_s"] <= 1.3 * b["time_to_goal_s"], (t, b)
    assert t["cover_fraction"] * t["time_to_goal_s"] >= 1.0, t


def test_the_box_room_still_hugs_the_walls():
    s = scene_named("box_room")
    t, b = fly_scene(s, "tactical"), fly_scene(s, "baseline")
    assert t["mean_obstacle_distance_m"] < 0.8 * b["mean_obstacle_distance_m"], (t, b)
    assert t["cover_fraction"] >= b["cover_fraction"] and t["min_clearance_m"] > 0.0
