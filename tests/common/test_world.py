"""World files: the shipped scenes load; every malformed field is named in the error."""

import json

import numpy as np
import pytest

from common.world import WorldError, box_clearance, load_world, parse_world, shipped_worlds


def test_shipped_worlds_load_and_their_points_are_clear():
    assert {"box_room", "lwall_cage"} <= set(shipped_worlds())
    for name in shipped_worlds():
        world = load_world(name)
        assert world.start is not None
        for p in [world.start, *world.goals.values()]:
            assert not world.collides(p, radius=0.2)[0], (name, p)


def test_box_room_is_8_ft():
    world = load_world("box_room")
    np.testing.assert_allclose(world.bounds.max[:2] - world.bounds.min[:2], 8 * 0.3048)
    assert world.walls


def test_lwall_blocks_the_straight_line_to_the_hidden_goal():
    world = load_world("lwall_cage")
    line = world.start + np.linspace(0, 1, 200)[:, None] * (world.goal("hidden") - world.start)
    assert world.collides(line).any()


@pytest.mark.parametrize(
    "data, match",
    [
        ({}, "missing 'bounds'"),
        ({"bounds": {"min": [0, 0, 0], "max": [1, 1]}}, "bounds.max"),
        ({"bounds": {"min": [0, 0, 0], "max": [1, 1, 1]}, "obstacels": []}, "unknown key"),
        ({"bounds": {"min": [2, 0, 0], "max": [1, 1, 1]}}, "exceeds"),
        (
            {"bounds": {"min": [0, 0, 0], "max": [1, 1, 1]}, "start": [5, 5, 5]},
            "outside the bounds",
        ),
        ({"bounds": {"min": [0, 0, 0], "max": [1, 1, 1]}, "mocap": {"axes": "XYZ"}}, "mocap.axes"),
    ],
)
def test_malformed_worlds_are_named(data, match):
    with pytest.raises(WorldError, match=match):
        parse_world(data)


def test_missing_file_and_bad_json(tmp_path):
    with pytest.raises(WorldError, match="shipped"):
        load_world("no_such_world")
    bad = tmp_path / "w.json"
    bad.write_text("{not json")
    with pytest.raises(WorldError, match="not valid JSON"):
        load_world(bad)
    good = tmp_path / "g.json"
    good.write_text(json.dumps({"bounds": {"min": [0, 0, -1], "max": [1, 1, 0]}}))
    assert load_world(good).name == "g"


def test_mocap_enu_conversion_round_trips():
    world = load_world("lwall_cage")
    p_room = np.array([1.0, 2.0, 0.5])  # ENU: 1 m east, 2 m north, 0.5 m up
    p_ned = world.mocap.room_to_ned(p_room)
    np.testing.assert_allclose(p_ned - world.mocap.origin_ned, [2.0, 1.0, -0.5])
    np.testing.assert_allclose(world.mocap.ned_to_room(p_ned), p_room)


def test_box_clearance_matches_the_boxes():
    world = load_world("lwall_cage")
    long_leg = world.obstacles[0]
    p = np.array([[long_leg.min[0] - 1.0, 3.0, -1.0], [6.2, 3.0, -1.0]])
    np.testing.assert_allclose(box_clearance(world, p, 0.25), [0.75, -0.25])
    with pytest.raises(WorldError, match="no obstacles"):
        box_clearance(parse_world({"bounds": {"min": [0, 0, -1], "max": [1, 1, 0]}}), p, 0.1)
