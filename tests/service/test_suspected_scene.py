"""A suspected sentry (common/worlds/suspected.json), flown on the SITL through the daemon's core.

One sentry at one of three posts (lane 0.45, on_wall 0.4, west_gap 0.1; absent 0.05). The
flight that plans on the mixture (sight cover, the expected rate) must be less likely to be
detected than the shortest path and the wall-proximity flight, and than every flight planned as
if the sentry stood at one post for certain: the route that hides from one post runs past
another (the hedge). Detection is measured apart from the guidance: the exact mixture
P = sum_k p_k (1 - exp(-Lambda_k)) (guidance.visibility.detection) of the simulator's true
positions up to arrival, from the exact visibility fields. The scene's premise (start and goal
hidden from every post, each of the three ways north in some post's view) is checked on the box
geometry alone, with no visibility code.
"""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks.bench_threat_flights import Mode, until_arrival
from common.world import load_world
from guidance.obstacle_map import ObstacleMap
from guidance.visibility import DetectionModel, Visibility
from guidance.visibility.exposure import trajectory_exposure

WORLD = load_world("suspected")
POSTS = {o.name: o for o in WORLD.observers}
MODES = (Mode("shortest", "none"), Mode("wall", "wall"), Mode("sight", "sight"),
         *(Mode(f"if only {n}", "sight", only=n) for n in POSTS))  # fmt: skip


@pytest.fixture(scope="module")
def flights():  # about 30 s: six SITL flights
    from service.sitl_flight import fly_sitl

    omap = ObstacleMap.from_world(WORLD, resolution=0.1, vehicle_radius=0.35)
    vis, model = Visibility.of(omap, WORLD.observers), DetectionModel()
    out = {}
    for mode in MODES:
        f = fly_sitl(WORLD, "beyond", mode.settings(), observers=mode.observers(WORLD),
                     max_time=30.0)  # fmt: skip
        n = until_arrival(f)
        out[mode.label] = (f, trajectory_exposure(vis, model, f.time_s[:n], f.pos_ned[:n]))
    return out


def _sees(post, p, n=2000) -> bool:
    """Post sees point p: within range and cone, the segment clear of every box (dense
    samples of the box geometry)."""
    d = p - post.position
    r = float(np.linalg.norm(d))
    if post.range is not None and r > post.range:
        return False
    if post.fov_direction is not None and np.arccos(d @ post.fov_direction / r) > \
            post.fov_half_angle:
        return False
    seg = post.position + np.linspace(0.0, 1.0, n)[:, None] * d
    return not bool(WORLD.collides(seg).any())


def test_the_posts_watch_every_way_north_but_neither_end():
    assert sum(o.weight for o in WORLD.observers) < 1.0  # the sentry may be absent
    rng = np.random.default_rng(0)
    ball = rng.normal(size=(100, 3))
    ball = 0.25 * ball / np.linalg.norm(ball, axis=1)[:, None]
    for end in (WORLD.start, WORLD.goal("beyond")):
        assert not any(_sees(o, end + b) for o in WORLD.observers for b in ball)
    over = np.array([6.2, 3.0, -2.0])  # over the long leg, 0.5 m above its top
    lane = np.array([6.5, 5.3, -1.0])  # up the open east side
    gap = np.array([6.2, 0.75, -1.0])  # through the west gap
    assert _sees(POSTS["on_wall"], over)  # (and the lane post, from 3.2 m)
    assert _sees(POSTS["lane"], lane) and not _sees(POSTS["on_wall"], lane)
    # the west gap is only the unlikeliest post's (p 0.1): the hedge
    assert [n for n, o in POSTS.items() if _sees(o, gap)] == ["west_gap"]


@pytest.mark.slow
def test_every_flight_reaches_the_goal_without_collision(flights):
    for label, (f, _) in flights.items():
        assert f.reached and f.collisions == 0, (label, f.time_to_goal, f.collisions)
        assert set(f.statuses) == {"ok"}, (label, f.statuses)


@pytest.mark.slow
def test_the_mixture_flight_is_the_least_likely_to_be_detected(flights):
    p = {label: e.p_detect for label, (_, e) in flights.items()}
    # measured: shortest 0.442, wall 0.418, sight 0.022; if only lane 0.385, on_wall 0.349,
    # west_gap 0.442 (benchmarks/bench_threat_flights.py --scene suspected)
    assert p["sight"] < 0.25 * p["shortest"] and p["sight"] < 0.25 * p["wall"], p
    # the hedge: under the real belief no plan made for one post is better than the mixture's,
    # and believing the wrong post costs (one of them is several times worse)
    alone = [p[f"if only {n}"] for n in POSTS]
    assert p["sight"] <= min(alone) and p["sight"] < 0.5 * max(alone), p
    short_f, sight_f = flights["shortest"][0], flights["sight"][0]
    assert sight_f.time_to_goal <= 1.5 * short_f.time_to_goal  # measured 7.8 against 6.6 s
    sight = flights["sight"][1]
    assert sight.expected_seen < sight.time_visible  # seen from the unlikely post only
