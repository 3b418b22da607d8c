"""Site mode through the daemon (issue 15 part 3): a generated site written as a world of boxes,
flown by DaemonCore on the SITL in simulated time (service/sitl_flight.py), the stack on a
scrolling window steered by the coarse route (guidance/scale/pilot.py); the view worker's
thread; the map updater's hook handing scans to it; the [site] options' errors.

References: the SITL's own collision count, and the exact distance to the site's solids and the
ground (guidance/scenarios/site.py ``Site.distance``, the boxes the SITL checks), not the map
the daemon flew on."""

import os
import resource
import threading
import time

import numpy as np
import pytest

from common.world import parse_world
from guidance.map_frames import Frames, FrameTransform
from guidance.map_layers import LayerConfig, LayerMode, MapLayers
from guidance.model import N_STATE, POS
from guidance.obstacle_map import ObstacleMap
from guidance.scale.pilot import SITE_ALLOWANCE
from guidance.scenarios.site import crowns_as_boxes, generate_site, site_points, site_world
from protocol.pointcloud import PointCloud
from service.daemon.config import ConfigError, DaemonConfig, SiteSection, load_config
from service.daemon.site_source import SiteWorker, site_core
from service.map_updater import MapUpdater
from service.sitl_flight import fly_sitl
from service.zenoh_bridge import MapMessage

SEED, SIZE = 7, 72.0
START, GOAL = (3.0, 3.0, -2.5), (66.0, 36.0, -2.5)  # 71 m apart, across two streets


def site_and_world():
    site = generate_site(SEED, SIZE, block=30.0, street=10.0, border=6.0)
    return site, parse_world(site_world(site, "site7", START, {"far": GOAL}))


def test_the_site_world_is_the_sites_boxes_with_each_crown_in_a_cube():
    site, world = site_and_world()
    boxed = crowns_as_boxes(site)
    got = np.array([[b.min, b.max] for b in world.obstacles])
    assert np.allclose(got, boxed.boxes, atol=1e-4)
    assert len(world.obstacles) == len(site.boxes) + len(site.trees)
    # a cube holds its sphere: nowhere is the boxed site farther than the true one
    p = np.random.default_rng(0).uniform([0, 0, -12], [SIZE, SIZE, 0], (4000, 3))
    assert np.all(boxed.distance(p) <= site.distance(p) + 1e-9)
    # the daemon's samples lie on the surfaces the SITL checks (the ground included)
    pts = site_points(boxed, 0.5)
    assert np.abs(boxed.distance(pts.astype(float))).max() < 1e-5


def test_a_flight_across_the_site_through_the_daemon_on_the_sitl():
    site, world = site_and_world()
    t0 = time.perf_counter()
    f = fly_sitl(world, "far", max_time=100.0, hold_time=0.5, site=SiteSection())
    wall = time.perf_counter() - t0
    goal = np.array(GOAL)
    assert np.linalg.norm(goal - np.array(START)) >= 60.0
    assert f.reached, f.site
    assert np.linalg.norm(f.pos_ned[-1] - goal) <= 0.3
    assert f.collisions == 0
    assert f.min_clearance > 0.0  # the SITL's boxes (crowns as cubes), beyond the radius
    truth = crowns_as_boxes(site).distance(f.pos_ned) - f.radius  # with the ground
    assert truth.min() > 0.0
    assert np.all(f.pos_ned[:, 2] < -0.5)  # never near the ground
    path = float(np.linalg.norm(np.diff(f.pos_ned, axis=0), axis=1).sum())
    views = f.site["views"]
    assert views >= 10 and f.site["local_goals"] >= 8  # the window scrolled all the way
    assert f.site["no_route"] == 0
    # every tick timed (the inline view builds included: in the daemon they run off the tick)
    assert np.isfinite(f.tick_stats.median) and f.tick_stats.max > 0
    assert f.site["tick_ms_daemon"]["n"] == sum(f.statuses.values())
    rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"\nsite flight: {path:.1f} m in {f.time_to_goal:.1f} s (sim), {views} windows, "
          f"{f.site['local_goals']} local goals, min clearance {truth.min():.3f} m, tick "
          f"median {f.tick_stats.median:.1f} / p90 {f.tick_stats.p90:.1f} / max "
          f"{f.tick_stats.max:.0f} ms, less the inline view builds and plans "
          f"{f.site['tick_ms_daemon']}, view build {f.site['build_ms']}, "
          f"RSS {rss_mb:.0f} MB, "
          f"{wall:.0f} s wall; {f.statuses}")


def test_views_are_built_on_the_worker_thread_and_scans_ask_for_a_new_one():
    _, world = site_and_world()
    cfg = DaemonConfig(site=SiteSection(enabled=True, spacing_m=0.2))
    core = site_core(cfg, world, inline=False, plan_inline=False)
    pilot = core.stack
    worker = SiteWorker(pilot)
    worker.start()
    try:
        x = np.zeros(N_STATE)
        x[POS] = START
        pilot.set_goal(np.array(GOAL), 0.0)
        now, first_map = 0.0, pilot.stack.omap

        def tick_until(done, what):
            nonlocal now
            deadline = time.monotonic() + 20.0
            while not done():
                assert time.monotonic() < deadline, f"no {what} within 20 s: {worker.errors}"
                now += 0.1
                pilot.tick(x, now)
                time.sleep(0.01)

        tick_until(lambda: pilot.view is not None, "view")
        nice = os.getpriority(os.PRIO_PROCESS, 0)  # the builds yield the CPU to the tick
        assert os.getpriority(os.PRIO_PROCESS, worker._thread.native_id) == min(19, nice + 5)
        assert os.getpriority(os.PRIO_PROCESS, threading.get_native_id()) == nice
        assert worker.views >= 1 and pilot.stack.omap is pilot.view.omap is not first_map
        assert pilot.stack.goal_ned is not None and pilot.goal_ned is not None
        assert np.array_equal(pilot.goal_ned, GOAL)  # the core sees the site goal
        assert np.linalg.norm(pilot.stack.goal_ned - np.array(START)) > 4.0  # a local one
        # a far goal is free to the core (the site's cells), not refused by the window's map
        assert pilot.is_free(np.array([GOAL]))[0]
        assert not pilot.stack.omap.is_free(np.array([GOAL]))[0]  # beyond the window
        seen = pilot.view
        wall = np.array(START) + [2.0, 0.0, 0.0]
        worker.submit_scan(wall + np.random.default_rng(1).uniform(-0.3, 0.3, (400, 3)))
        tick_until(lambda: pilot.view is not seen and worker.merged == 1, "view after the scan")
        assert pilot.stack.omap.clearance(wall[None])[0] < 0.0  # the scan is in the window
    finally:
        assert worker.close(5.0)


@pytest.mark.parametrize("table, key", [
    ("lookahead_m = 5.0", "site.lookahead_m"),
    ("window_edge_m = 4.0", "site.window_edge_m"),
    ("alt_min_m = 5.0\nalt_max_m = 4.0", "site.alt_max_m"),
    ("spacing_m = 0.0", "site.spacing_m"),
    ("window = 3", "site.window"),
])
def test_site_options_are_refused_naming_the_key(tmp_path, table, key):
    path = tmp_path / "t.toml"
    path.write_text(f"[site]\nenabled = true\n{table}\n")
    with pytest.raises(ConfigError) as err:
        load_config(path)
    msg = str(err.value)
    assert msg.startswith(key) and "\n" not in msg, msg


def test_the_map_updater_hands_scans_to_the_site_in_ned_and_composes_nothing():
    _, world = site_and_world()
    base = ObstacleMap(np.zeros((0, 3)), world.bounds.min, world.bounds.max, resolution=1.0)
    enu = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # ENU -> NED
    frames = Frames({"map_enu": FrameTransform(enu, np.array([1.0, 2.0, 0.0]))})
    layers = MapLayers(base, [LayerConfig("add", LayerMode.ADD)], frames)
    got = []
    updater = MapUpdater(layers, site=got.append)
    updater.start()
    pts = np.random.default_rng(2).uniform(0, 10, (50, 3))
    try:
        for p, frame in ((pts, "map_enu"), (np.full((2, 3), np.nan), "tacguide_ned")):
            updater.submit(MapMessage("add", "k", time.monotonic(), PointCloud(p, frame)))
        deadline = time.monotonic() + 10.0
        while updater.handled < 2 and time.monotonic() < deadline:
            time.sleep(0.02)
    finally:
        assert updater.close()
    assert len(got) == 1 and updater.builds == 0 and updater.latest is None
    assert np.allclose(got[0], pts @ enu.T + [1.0, 2.0, 0.0])  # p_ned = R p + t
    assert "NaN" in str(updater.layer_stats()["add"])  # the bad cloud refused, with its reason


def test_the_windows_corridor_keeps_the_site_allowance_beyond_the_radius():
    """Every point of the regions the site's stack flies in lies SITE_ALLOWANCE beyond the
    vehicle radius from every point of the window's map (a KD-tree's distance, not the
    corridor's): near a building's wall, where the corridor is cut."""
    _, world = site_and_world()
    cfg = DaemonConfig(site=SiteSection(enabled=True))
    wall_side = np.array([6.0, 13.0, -2.5])  # 0.7 m from the first building's wall
    core = site_core(cfg, world, inline=True, plan_inline=True, start_ned=wall_side)
    stack = core.stack.stack
    r = stack.settings.vehicle_radius
    assert stack.settings.region_radius == pytest.approx(r + SITE_ALLOWANCE)
    d0 = stack.omap.tree.query(wall_side)[0]
    assert r + SITE_ALLOWANCE < d0 < 1.5  # a wall inside the region's box
    x = np.zeros(N_STATE)
    x[POS] = wall_side
    core.stack.hold(wall_side, 0.0)
    rng = np.random.default_rng(5)
    checked = 0
    for i in range(3):
        out = stack.tick(x, 0.1 * i)
        reg = out.region
        assert reg is not None and reg.ok
        p = wall_side + rng.uniform(-reg.box_half, reg.box_half, (20000, 3))
        inside = p[reg.contains(p)]
        d, _ = stack.omap.tree.query(inside)
        assert d.min() >= r + SITE_ALLOWANCE - 1e-9, d.min() - r
        checked += len(inside)
    assert checked > 1000
