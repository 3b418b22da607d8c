"""The whole guidance stack across a site on a scrolling window (guidance/scale/fly.py), on the
discrete linear model: it arrives, the window scrolled on the way, and the flown path clears the
site's true geometry (not the sampled map)."""

import numpy as np

from guidance.scale.fly import SiteFlightConfig, SiteGuidance, fly_site
from tests.guidance.scale_site import N_POINTS, small_map, small_site


def test_the_stack_flies_across_the_site_on_a_scrolling_window():
    site, smap = small_site(), small_map()
    start, goal = np.array([2.5, 2.5, -2.5]), np.array([27.5, 27.5, -3.5])
    config = SiteFlightConfig(max_time=90.0)
    run = fly_site(smap, start, goal, config)
    assert run.time_to_goal is not None, run.statuses
    assert np.linalg.norm(run.pos_ned[-1] - goal) <= config.stack.goal_tolerance
    # 35 m of straight line through 12 m windows: it must have scrolled on the way
    assert run.scrolls >= 3 and run.routes >= run.scrolls
    # the truth is cleared by the radius less what the samples can miss (max_gap)
    clearance = site.distance(run.pos_ned) - config.stack.vehicle_radius
    assert clearance.min() > -site.max_gap(N_POINTS)
    # flown mostly under a plan: the planner's failures are retried, not the rule
    assert run.statuses.get("ok", 0) > 0.8 * sum(run.statuses.values())


def test_a_scan_reaches_the_site_map_and_the_stacks_window():
    guide = SiteGuidance(small_map())  # its own map: the scan changes it
    pos = np.array([10.0, 3.0, -3.0])
    guide.set_goal([27.5, 27.5, -3.5], pos, 0.0)
    x = np.zeros(12)
    x[:3] = pos
    guide.tick(x, 0.0)  # the first window and route
    version, routes = guide.window.version, guide.routes
    assert routes == 1
    guide.merge_scan(pos + [1.5, 0.0, 0.0] + np.random.default_rng(0).uniform(-0.3, 0.3, (500, 3)))
    guide.tick(x, 0.1)
    assert guide.window.version > version  # a new window, with the scan
    assert guide.stack.omap is guide.window.omap  # the stack's map
    assert guide.stack.omap.clearance([pos + [1.5, 0, 0]])[0] < 0
    assert guide.routes == routes + 1  # and the route redone from it
