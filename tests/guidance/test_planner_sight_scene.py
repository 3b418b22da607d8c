"""lwall_watched (issue 14): the sight plan against the shortest path and the wall plan.

Exposure is measured apart from the planner: guidance.visibility.trajectory_exposure samples
the flown trajectory every 0.02 s from the visibility fields (the planner's own j_seen uses
five samples per primitive). Criteria of the issue: seen at least 5 x less than the shortest
path and 2 x less than the wall-proximity plan, at most 50 % longer in time.
"""

import pytest

from common.world import load_world
from guidance.obstacle_map import ObstacleMap
from guidance.planner import CoverMode, PlannerConfig, cover_cost, plan
from guidance.visibility import DetectionModel, Visibility, trajectory_exposure


@pytest.fixture(scope="module")
def flights():
    world = load_world("lwall_watched")
    omap = ObstacleMap.from_world(world)
    obs = tuple(world.observers)
    vis = Visibility.of(omap, obs)
    out = {}
    for mode in (CoverMode.NONE, CoverMode.WALL, CoverMode.SIGHT):
        res = plan(
            omap, world.start, world.goal("north_east"),
            PlannerConfig(cost=cover_cost(mode), observers=obs),
        )  # fmt: skip
        assert res.ok, mode
        t = res.trajectory.times(0.02)
        out[mode] = trajectory_exposure(vis, DetectionModel(), t, res.trajectory.sample(t)[0])
    return out


def test_the_sight_plan_is_detected_far_less_at_little_extra_time(flights):
    short, wall, sight = (flights[m] for m in (CoverMode.NONE, CoverMode.WALL, CoverMode.SIGHT))
    # expected detections (int lambda dt): measured 2.55 / 4.40 / 0.42
    assert short.integrated_rate >= 5 * sight.integrated_rate
    assert wall.integrated_rate >= 2 * sight.integrated_rate
    assert sight.p_detect < 0.5 * short.p_detect
    # seconds in line of sight: measured 3.72 / 5.50 / 1.92
    assert wall.time_visible >= 2 * sight.time_visible
    assert short.time_visible >= 1.5 * sight.time_visible
    assert sight.longest_exposure < short.longest_exposure
    assert sight.duration <= 1.5 * short.duration


@pytest.mark.xfail(
    strict=True,
    reason="gap: both ends of the route are in the sentry's view (the start grazes the long "
    "leg's end, V = 0.53; the goal is 2 m from the sentry in the open), so even w_seen = 1000 "
    "is seen 1.2 s of 7.0 s against the shortest path's 3.7 s: 3.1 x, not 5 x, in seconds",
)
def test_the_sight_plan_is_seen_five_times_fewer_seconds_than_the_shortest_path(flights):
    assert flights[CoverMode.NONE].time_visible >= 5 * flights[CoverMode.SIGHT].time_visible
