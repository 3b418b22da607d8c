"""Exposure metrics against closed forms: a straight flight past one observer in the open, a
range, a view cone, and a wall hiding exactly half of the route."""

import numpy as np
import pytest

from common.world import Box, Observer, World
from guidance.errors import InvalidInputError
from guidance.obstacle_map import ObstacleMap
from guidance.visibility import DetectionModel, RangeLaw, Visibility, exposure, trajectory_exposure
from guidance.visibility.detection import seen_by

SPEED = 1.0  # m/s along the route
H = 1.5  # m, the route's closest approach to the observer


def open_room():
    return ObstacleMap(np.zeros((0, 3)), [0, 0, -3], [12, 6, 0], vehicle_radius=0.2)


def straight_route(x0=1.0, x1=11.0, y=4.5, z=-1.05, dt=0.01):
    t = np.arange(0.0, (x1 - x0) / SPEED + dt / 2, dt)
    p = np.stack([x0 + SPEED * t, np.full_like(t, y), np.full_like(t, z)], 1)
    return t, p


def test_integrated_rate_in_the_open_matches_the_closed_form():
    # observer at (6, 3, -1.05); route y = 4.5: r^2 = (x - 6)^2 + H^2
    ob = Observer([6.0, 3.0, -1.05], weight=0.7)
    model = DetectionModel(lambda_0=2.0, law=RangeLaw.INVERSE_SQUARE, c=0.1)
    t, p = straight_route()
    e = trajectory_exposure(Visibility.of(open_room(), [ob]), model, t, p)
    # int dt / ((x0 + v t - 6)^2 + H^2 + c) = atan(s / q) / (v q), s = x - 6, q^2 = H^2 + c
    q = np.sqrt(H**2 + model.c)
    closed = model.lambda_0 * ob.weight * (np.arctan(5.0 / q) - np.arctan(-5.0 / q)) / (SPEED * q)
    assert e.integrated_rate == pytest.approx(closed, rel=1e-4)
    assert e.p_detect == pytest.approx(1 - np.exp(-closed), rel=1e-4)
    assert e.time_visible == pytest.approx(10.0)
    assert e.fraction_time == pytest.approx(1.0) and e.fraction_length == pytest.approx(1.0)
    assert e.longest_exposure == pytest.approx(10.0)


def test_cookie_cutter_range_sees_the_chord():
    R = 2.5
    ob = Observer([6.0, 3.0, -1.05], range=R)
    model = DetectionModel(lambda_0=0.3, law=RangeLaw.COOKIE_CUTTER)
    t, p = straight_route()
    e = trajectory_exposure(Visibility.of(open_room(), [ob]), model, t, p)
    chord = 2 * np.sqrt(R**2 - H**2) / SPEED  # s inside the range
    assert e.time_visible == pytest.approx(chord, abs=0.011)
    assert e.longest_exposure == pytest.approx(chord, abs=0.011)
    assert e.integrated_rate == pytest.approx(0.3 * chord, abs=0.3 * 0.011)
    assert e.fraction_length == pytest.approx(chord * SPEED / 10.0, abs=0.002)


def test_view_cone_sees_the_part_of_the_route_inside_it():
    # looking north (+x) with a 45 deg half angle: the route is in view where x - 6 >= H
    ob = Observer([6.0, 3.0, -1.05], fov_direction=[1, 0, 0], fov_half_angle=np.pi / 4)
    t, p = straight_route()
    e = trajectory_exposure(Visibility.of(open_room(), [ob]), DetectionModel(), t, p)
    assert e.time_visible == pytest.approx((11.0 - 6.0 - H) / SPEED, abs=0.011)
    smooth = DetectionModel(fov_edge=np.radians(5))
    g = smooth.fov_factor(ob, np.array([[6 + H, 4.5, -1.05], [6 + 3 * H, 4.5, -1.05]]))
    assert g[0] == pytest.approx(0.5) and g[1] > 0.99


def half_wall_room():
    """Observer at x = 6; a full-height wall at y = 3 for x >= 6 shades the route (y = 4.5)
    exactly where x >= 6: the shadow edge is the plane x = 6 through the observer."""
    bounds = Box("bounds", np.array([0, 0, -3.0]), np.array([12, 6, 0.0]))
    wall = Box("wall", np.array([6.0, 2.9, -3.0]), np.array([12.0, 3.1, 0.0]))
    return World("half", bounds, (wall,))


@pytest.mark.parametrize("radius", [0.0, 0.25])
def test_a_wall_hides_exactly_half_the_route(radius):
    omap = ObstacleMap.from_world(half_wall_room(), vehicle_radius=radius)
    ob = Observer([6.0, 1.0, -1.05])
    t, p = straight_route(x0=2.0, x1=10.0)
    e = trajectory_exposure(Visibility.of(omap, [ob]), DetectionModel(), t, p)
    # the ball at x is wholly in the shadow only once x - r >= 6: seen for (4 + r) m of 8
    # (tolerance: the observer snaps to its voxel centre, 5 cm, plus a voxel of shadow edge)
    assert e.time_visible == pytest.approx((4.0 + radius) / SPEED, abs=0.16)
    assert e.fraction_time == pytest.approx((4.0 + radius) / 8.0, abs=0.02)
    assert e.longest_exposure == pytest.approx(e.time_visible, abs=1e-9)


def test_overheads_against_a_reference_path():
    t, p = straight_route(x0=2.0, x1=10.0)  # 8 m in 8 s
    t_ref, p_ref = straight_route(x0=2.0, x1=8.0)  # 6 m in 6 s
    e = exposure(t, p, np.zeros(len(t)), np.zeros(len(t), bool), reference=(t_ref, p_ref))
    assert e.time_overhead == pytest.approx(8 / 6 - 1)
    assert e.length_overhead == pytest.approx(8 / 6 - 1)
    assert e.integrated_rate == 0.0 and e.p_detect == 0.0 and e.longest_exposure == 0.0


def test_longest_exposure_is_the_longest_run():
    t = np.arange(11.0)
    seen = np.array([1, 1, 0, 1, 1, 1, 1, 0, 0, 1, 1], bool)
    p = np.zeros((11, 3))
    p[:, 0] = t
    e = exposure(t, p, np.zeros(11), seen)
    # sample i stands for [t_i - 1/2, t_i + 1/2] (halves at the ends): runs of 1.5, 4 and 1.5 s
    assert e.longest_exposure == pytest.approx(4.0)
    assert e.time_visible == pytest.approx(1.5 + 4 + 1.5)


def test_two_observers_add_their_rates_and_either_sees():
    a = Observer([3.0, 3.0, -1.0])
    b = Observer([9.0, 3.0, -1.0], range=1.0)
    model = DetectionModel(law=RangeLaw.COOKIE_CUTTER)
    p = np.array([[9.0, 3.5, -1.0], [3.0, 5.9, -1.0]])
    v = np.ones((2, 2))
    np.testing.assert_allclose(model.rate([a, b], p, v), [2.0, 1.0])
    np.testing.assert_array_equal(seen_by([a, b], p, v), [[True, True], [True, False]])


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: DetectionModel(lambda_0=0), "lambda_0"),
        (lambda: DetectionModel(c=-1), "c: must"),
        (lambda: DetectionModel(law="cookie"), "law"),
        (lambda: exposure([0, 0], np.zeros((2, 3)), [0, 0], [0, 0]), "strictly increasing"),
        (lambda: exposure([0, 1], np.zeros((2, 3)), [0, -1], [0, 0]), "negative"),
        (lambda: exposure([0], np.zeros((1, 3)), [0], [0]), "at least 2"),
        (lambda: DetectionModel().rate([Observer([0, 0, 0])], np.zeros((1, 3)), [[2.0]]), "[0, 1]"),
        (lambda: DetectionModel().rate(["x"], np.zeros((1, 3)), [[1.0]]), "Observer"),
    ],
)
def test_bad_inputs_raise_named_errors(call, match):
    with pytest.raises(InvalidInputError, match=match):
        call()


def test_rate_field_in_the_open_is_the_range_law_at_voxel_centres():
    omap = ObstacleMap(np.zeros((0, 3)), [0, 0, -1], [3, 2, 0], vehicle_radius=0.2)
    ob = Observer([1.0, 1.0, -0.5], weight=2.0, range=1.2)
    model = DetectionModel(lambda_0=0.5, c=0.1)
    field = Visibility.of(omap, [ob]).rate_field(model)
    idx = np.indices(omap.grid.shape).reshape(3, -1).T
    r = np.linalg.norm(omap.grid.centres(idx) - ob.position, axis=1)
    want = np.where(r <= 1.2, 0.5 * 2.0 / (r**2 + 0.1), 0.0).reshape(omap.grid.shape)
    np.testing.assert_allclose(field, want, rtol=1e-6)


def test_exposure_to_a_subset_of_the_observers():
    omap = open_room()
    a, b = Observer([6.0, 3.0, -1.05]), Observer([2.0, 3.0, -1.05], range=1.0)
    vis = Visibility.of(omap, [a, b])
    t, p = straight_route()
    model = DetectionModel(law=RangeLaw.COOKIE_CUTTER)
    both = trajectory_exposure(vis, model, t, p)
    only_b = trajectory_exposure(vis, model, t, p, observers=[b])
    assert both.integrated_rate == pytest.approx(10.0 + only_b.integrated_rate, abs=0.011)
    assert only_b.time_visible == 0.0  # b's range (1 m) never reaches the route (1.5 m away)
    with pytest.raises(InvalidInputError, match="fields' observers"):
        trajectory_exposure(vis, model, t, p, observers=[Observer([6.0, 3.0, -1.05])])
