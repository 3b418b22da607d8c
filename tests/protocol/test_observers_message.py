"""Observers messages (issue 14): the documented forms parse to observers equal to the world
file's, what encode_observers writes parses back to the same observers, and every bad message
is refused with a reason naming the problem."""

import json

import numpy as np
import pytest

from common.world import Observer, load_world
from protocol.observers_message import (
    MAX_OBSERVERS,
    ObserversMessageError,
    encode_observers,
    parse_observers_message,
)


def same(a: Observer, b: Observer) -> None:
    np.testing.assert_allclose(a.position, b.position)
    assert a.range == b.range and a.weight == b.weight and a.name == b.name
    if b.fov_direction is None:
        assert a.fov_direction is None and a.fov_half_angle is None
    else:
        np.testing.assert_allclose(a.fov_direction, b.fov_direction)
        assert a.fov_half_angle == pytest.approx(b.fov_half_angle, rel=1e-12)


@pytest.mark.parametrize("world", ["lwall_watched", "doorway", "crossfire"])
def test_what_is_encoded_parses_back_to_the_same_observers(world):
    sent = load_world(world).observers
    assert sent  # the shipped scenes list observers (one of them with a field of view)
    msg = parse_observers_message(encode_observers(sent, cid=3))
    assert msg.id == 3 and msg.kind == "observers"
    for a, b in zip(msg.observers, sent, strict=True):
        same(a, b)


def test_the_bare_list_and_the_empty_list():
    raw = [{"position": [1, 2, -1], "range": 5, "fov": {"direction": [0, 2, 0],
                                                      "half_angle_deg": 30}}]
    (o,) = parse_observers_message(json.dumps(raw)).observers
    np.testing.assert_allclose(o.fov_direction, [0, 1, 0])  # normalised
    assert o.fov_half_angle == pytest.approx(np.radians(30)) and o.range == 5.0
    assert parse_observers_message(b'{"observers": []}').observers == ()


@pytest.mark.parametrize("payload, reason", [
    (b"{obs", "not JSON"),
    (b'"someone"', "expected a list of observers"),
    (b'{"observers": [], "speed": 2}', "expected keys 'observers'"),
    (b'{"id": 1}', "expected keys 'observers'"),
    (b'{"observers": [], "id": [1]}', "id: expected a string or an integer"),
    (b'[{"position": [1, 2]}]', "observers[0]"),
    (b'[{"position": [1, 2, NaN]}]', "observers[0]"),
    (b'[{"position": [1, 2, 3], "range": -1}]', "range"),
    (b'[{"position": [1, 2, 3], "fov": {"direction": [0, 0, 0], "half_angle_deg": 10}}]',
     "non-zero"),
    (b'[{"position": [1, 2, 3], "colour": "red"}]', "unknown key"),
    (json.dumps([{"position": [0, 0, 0]}] * (MAX_OBSERVERS + 1)).encode(), "at most"),
])  # fmt: skip
def test_bad_messages_are_refused_with_the_reason(payload, reason):
    with pytest.raises(ObserversMessageError) as err:
        parse_observers_message(payload)
    assert reason in str(err.value)
