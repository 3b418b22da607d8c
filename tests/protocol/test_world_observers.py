"""Observers in world files: parsing, named errors, and the shipped scenes that list them."""

import numpy as np
import pytest

from common.world import Observer, ObserverError, WorldError, load_world, parse_world

BASE = {"bounds": {"min": [0, 0, -3], "max": [12, 6, 0]}}


def with_observers(obs):
    return parse_world({**BASE, "observers": obs}, "scene.json")


def test_an_observer_is_parsed_with_every_field():
    w = with_observers(
        [
            {
                "name": "guard",
                "position": [1, 2, -1],
                "range": 5,
                "fov": {"direction": [0, 2, 0], "half_angle_deg": 30},
                "weight": 0.5,
            },
            {"position": [3, 3, -1]},
        ]
    )
    a, b = w.observers
    np.testing.assert_allclose(a.position, [1, 2, -1])
    np.testing.assert_allclose(a.fov_direction, [0, 1, 0])  # normalised
    assert a.fov_half_angle == pytest.approx(np.pi / 6)
    assert (a.range, a.weight, a.name) == (5.0, 0.5, "guard")
    assert b.range is None and b.fov_direction is None and b.weight == 1.0
    assert b.name == "observer1"


def test_worlds_without_observers_have_none():
    assert parse_world(BASE).observers == ()


@pytest.mark.parametrize(
    "obs, match",
    [
        ({"position": [1, 2]}, r"observers\[0\]: observer position"),
        ({"range": 3}, "missing 'position'"),
        ({"position": [1, 2, 3], "range": 0}, "range: must be a finite number > 0"),
        ({"position": [1, 2, 3], "range": "far"}, "range: expected a number"),
        ({"position": [1, 2, 3], "weight": -1}, "weight"),
        ({"position": [1, 2, 3], "weight": True}, "weight"),
        ({"position": [1, 2, 3], "eye": 1}, r"unknown key\(s\) \['eye'\]"),
        ({"position": [1, 2, 3], "fov": {"direction": [1, 0, 0]}}, "takes exactly"),
        (
            {"position": [1, 2, 3], "fov": {"direction": [0, 0, 0], "half_angle_deg": 30}},
            "non-zero",
        ),
        (
            {"position": [1, 2, 3], "fov": {"direction": [1, 0, 0], "half_angle_deg": 181}},
            "<= 180",
        ),
        (
            {"position": [1, 2, 3], "fov": {"direction": [1, 0, 0], "half_angle_deg": 0}},
            "half angle: must",
        ),
        ("guard", "expected an object"),
    ],
)
def test_bad_observers_are_named(obs, match):
    with pytest.raises(ObserverError, match=match):
        with_observers([obs])


def test_observers_must_be_a_list_and_errors_are_world_errors():
    with pytest.raises(WorldError, match="must be a list"):
        with_observers({"position": [1, 2, 3]})
    with pytest.raises(ObserverError, match="both a direction and a half angle"):
        Observer([0, 0, 0], fov_direction=[1, 0, 0])


@pytest.mark.parametrize(
    "name", ["lwall_watched", "crossfire", "doorway", "clutter_room", "suspected"])
def test_scenes_with_observers_load_and_observers_stand_in_free_space(name):
    world = load_world(name)
    assert world.observers
    for ob in world.observers:
        assert world.in_bounds(ob.position)[0]
        assert not world.collides(ob.position, radius=0.1)[0], ob
