"""generate_region: the vehicle is inside and no inflated obstacle point is, on every scene."""

import numpy as np
import pytest

from common.world import load_world
from guidance.corridor import (
    FailureReason,
    Method,
    RegionKeeper,
    generate_region,
    stage_constraints,
)
from guidance.corridor.polytope import depth_inside, volume
from guidance.errors import InvalidInputError
from guidance.model import N_INPUT, N_STATE
from guidance.obstacle_map import ObstacleMap

RADIUS = 0.25
METHODS = (Method.SDP, Method.GREEDY)


def _assert_safe(region, points, radius=RADIUS):
    assert region.ok, region.reason
    assert region.contains(region.position)[0]  # strictly inside (b - A p > 0)
    assert np.min(region.b - region.A @ region.position) > 0
    np.testing.assert_allclose(np.linalg.norm(region.A, axis=1), 1.0)
    depth = depth_inside(region.A, region.b, points, radius)
    assert depth.max(initial=-np.inf) <= 1e-9, f"an inflated point is {depth.max():.4f} m inside"
    # The region stays in the local box.
    box = np.abs(region.A @ np.eye(3)).max()
    assert box == pytest.approx(1.0)
    # Soft rows (5.47): hard rows (all the obstacle rows) moved in by delta.
    n_obstacle_rows = region.n_planes - 6
    assert len(region.b_soft) >= n_obstacle_rows
    np.testing.assert_allclose(
        region.b_soft[-n_obstacle_rows:] if n_obstacle_rows else [], region.b[6:] - 0.1
    )
    np.testing.assert_array_equal(
        region.A_soft[len(region.b_soft) - n_obstacle_rows :], region.A[6:]
    )
    for a, b in zip(region.A_soft, region.b_soft, strict=True):
        match = np.all(np.isclose(region.A, a), axis=1) & np.isclose(region.b, b + 0.1)
        assert match.any()


def _free_positions(world, m, n, seed, clearance):
    rng = np.random.default_rng(seed)
    p = rng.uniform(world.bounds.min + 0.1, world.bounds.max - 0.1, size=(40 * n, 3))
    d, _ = m.nearest(p)
    return p[d > clearance][:n]


@pytest.mark.parametrize("name", ["lwall_cage", "box_room"])
@pytest.mark.parametrize("method", METHODS)
def test_shipped_scenes_at_many_positions(name, method):
    world = load_world(name)
    m = ObstacleMap.from_world(world, resolution=0.1, vehicle_radius=RADIUS, surface_spacing=0.05)
    positions = _free_positions(world, m, 40, seed=7, clearance=RADIUS + 0.01)
    if name == "lwall_cage":  # and the corner where the legs meet, on the open side
        positions = np.vstack(
            [positions, [[5.6, 4.2, -0.8], [6.8, 3.8, -1.0], [6.7, 3.9, -0.6], [5.7, 4.9, -1.2]]]
        )
    checked = 0
    for p in positions:
        region = generate_region(m, p, method=method)
        # The local box (default half-width 2 m) grown by the radius holds no map point: the
        # region is EMPTY_CLOUD, and only then (checked from the points, not the crop kernel).
        empty = not np.any(np.max(np.abs(m.points - p), axis=1) <= 2.0 + RADIUS)
        if empty:
            assert not region.ok and region.reason.code is FailureReason.EMPTY_CLOUD
            continue
        _assert_safe(region, m.points)
        # Every world box point is separated too (not just the samples): the box corners.
        for box in world.obstacles:
            corners = np.array(
                [
                    [x, y, z]
                    for x in (box.min[0], box.max[0])
                    for y in (box.min[1], box.max[1])
                    for z in (box.min[2], box.max[2])
                ]
            )
            assert not np.any(region.contains(corners))
        checked += 1
    assert checked >= 20  # regions really checked, the empty ones not counted


@pytest.mark.parametrize("method", METHODS)
def test_random_clouds(method):
    rng = np.random.default_rng(11)
    for _ in range(15):
        cloud = rng.uniform(-2.5, 2.5, size=(rng.integers(20, 400), 3))
        p = rng.uniform(-0.5, 0.5, 3)
        d = np.linalg.norm(cloud - p, axis=1)
        cloud = cloud[d > RADIUS + 0.02]
        region = generate_region(cloud, p, method=method, vehicle_radius=RADIUS, box_half=1.5)
        _assert_safe(region, cloud)
        assert volume(region.A, region.b, p) > 0


def test_sdp_ellipsoid_separates_every_cropped_point_and_holds_the_vehicle():
    rng = np.random.default_rng(5)
    cloud = rng.uniform(-2.0, 2.0, size=(3000, 3))
    cloud = cloud[np.linalg.norm(cloud, axis=1) > 0.6]
    region = generate_region(
        cloud, np.zeros(3), method="sdp", vehicle_radius=RADIUS, k_nearest=3, k_cut=4
    )
    e = region.ellipsoid
    near = cloud[np.max(np.abs(cloud), axis=1) <= 2.0 + RADIUS]
    assert np.all(e.f(near) >= -1e-6 * e.k)
    assert e.f(np.zeros(3))[0] < 0
    assert region.n_cuts >= 1


def test_failures_are_typed_values():
    p = np.array([0.0, 0.0, -1.0])
    empty = generate_region(np.zeros((0, 3)), p)
    assert not empty.ok and empty.reason.code is FailureReason.EMPTY_CLOUD
    np.testing.assert_allclose(np.sort(empty.b - empty.A @ p), 2.0)  # the local box
    far = generate_region(np.array([[10.0, 0.0, 0.0]]), p)
    assert far.reason.code is FailureReason.EMPTY_CLOUD
    hit = generate_region(np.array([[0.1, 0.0, -1.0], [1.0, 1.0, -1.0]]), p, method="sdp")
    assert not hit.ok and hit.reason.code is FailureReason.OBSTACLE_IN_VEHICLE
    assert "radius" in hit.reason.text
    nan = generate_region(np.array([[np.nan, 0.0, 0.0]]), p)
    assert nan.reason.code is FailureReason.INVALID_INPUT
    nan_p = generate_region(np.array([[1.0, 0.0, 0.0]]), [np.inf, 0.0, 0.0])
    assert nan_p.reason.code is FailureReason.INVALID_INPUT
    for bad in (empty, hit, nan):
        assert len(bad.A_soft) == 0
    with pytest.raises(InvalidInputError, match="method"):
        generate_region(np.zeros((1, 3)), p, method="ransac")
    with pytest.raises(InvalidInputError, match="obstacles"):
        generate_region(np.zeros((4, 2)), p)
    with pytest.raises(InvalidInputError, match="box_half"):
        generate_region(np.zeros((1, 3)), p, box_half=0.0)


@pytest.mark.filterwarnings("ignore:Solution may be inaccurate")  # SCS capped
def test_solver_failure_is_a_typed_value(monkeypatch):
    """Both solvers really fail (Clarabel and SCS capped at one iteration: the patch only
    passes the caps); generate_region turns that into SOLVER_FAILED with both reasons."""
    from functools import partial

    from guidance.corridor import discrimination

    capped = partial(discrimination.solve, clarabel_max_iter=1, scs_max_iters=1)
    monkeypatch.setattr(discrimination, "solve", capped)
    out = generate_region(np.array([[1.0, 0.0, 0.0]]), np.zeros(3), method="sdp")
    assert not out.ok and out.reason.code is FailureReason.SOLVER_FAILED
    assert "clarabel: MaxIterations" in out.reason.text and "scs:" in out.reason.text


def test_keeper_keeps_the_last_good_region():
    keeper = RegionKeeper()
    cloud = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    first = keeper.update(generate_region(cloud, np.zeros(3)))
    assert first.ok
    failed = generate_region(cloud, np.array([0.9, 0.0, 0.0]))
    assert not failed.ok
    assert keeper.update(failed) is first
    assert keeper.last_failure is failed
    fresh = RegionKeeper()
    assert fresh.update(failed) is failed  # nothing good yet: the failure itself
    second = generate_region(cloud, np.array([-0.5, 0.5, 0.0]))
    assert keeper.update(second) is second and keeper.region is second


def test_stage_constraints_act_on_position_only():
    cloud = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.3, 0.4, 1.0]])
    region = generate_region(cloud, np.zeros(3))
    s = stage_constraints(region)
    assert s.Fx.shape == (region.n_planes, N_STATE) and s.Fu.shape == (region.n_planes, N_INPUT)
    assert not s.Fu.any() and not s.Fx[:, 3:].any()
    x = np.zeros(N_STATE)
    rng = np.random.default_rng(0)
    for _ in range(20):
        x[:3] = rng.uniform(-2, 2, 3)
        x[3:] = rng.normal(size=9)  # attitude, velocity and rates do not matter
        assert np.all(s.Fx @ x <= s.f) == region.contains(x[:3])[0]
    np.testing.assert_allclose(s.Fx_soft[:, :3], region.A_soft)
    np.testing.assert_allclose(s.f_soft, region.b_soft)
    np.testing.assert_allclose(s.Ff_soft, s.Fx_soft)
    assert set(s.problem_fields()) >= {"Fx", "Fu", "f", "Ff", "ff", "Fx_soft", "f_soft"}
    failed = generate_region(cloud, np.array([0.9, 0.0, 0.0]))
    with pytest.raises(InvalidInputError, match="region"):
        stage_constraints(failed)


@pytest.mark.parametrize("method", METHODS)
def test_bounds_cut_the_local_box_to_the_flight_volume(method):
    world = load_world("lwall_cage")  # its floor z = 0 is a bound, not an obstacle
    m = ObstacleMap.from_world(world, resolution=0.1, vehicle_radius=RADIUS)
    bounds = (world.bounds.min, world.bounds.max)
    p = np.array([6.8, 3.8, -0.5])
    region = generate_region(m, p, method=method, bounds=bounds)
    _assert_safe(region, m.points)
    # Every vertex of the region keeps the vehicle's ball inside the flight volume.
    from guidance.corridor.polytope import vertices

    v = vertices(region.A, region.b, p)
    assert np.all(v >= world.bounds.min + RADIUS - 1e-9) and np.all(
        v <= world.bounds.max - RADIUS + 1e-9
    )
    assert v[:, 2].max() == pytest.approx(-RADIUS)  # the floor, moved up by the radius
    floor_soft = np.all(np.isclose(region.A_soft, [0.0, 0.0, 1.0]), axis=1)
    assert region.b_soft[floor_soft] == pytest.approx(-RADIUS - 0.1)  # and it has a soft partner
    out = generate_region(m, np.array([6.8, 3.8, -0.1]), method=method, bounds=bounds)
    assert not out.ok and out.reason.code is FailureReason.OUTSIDE_BOUNDS
