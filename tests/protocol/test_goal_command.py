"""Goal commands: every documented form parses to its typed command; every bad one is refused
with a reason that names the problem."""

import json

import numpy as np
import pytest

from protocol.goal_command import (
    GoalCommand,
    GoalCommandError,
    HoldCommand,
    LandCommand,
    WaypointsCommand,
    encode_ack,
    parse_goal_command,
    refused_id,
)

BOUNDS = ([0, 0, -3], [12, 6, 0])


def test_the_documented_forms():
    c = parse_goal_command(b'{"goal": [1, 2.5, -1], "id": "a1"}', BOUNDS)
    assert isinstance(c, GoalCommand) and c.id == "a1"
    np.testing.assert_array_equal(c.goal_ned, [1, 2.5, -1])
    w = parse_goal_command('{"waypoints": [[1, 1, -1], {"ned": [2, 2, -1], "hold": 2}]}', BOUNDS)
    assert isinstance(w, WaypointsCommand) and len(w.waypoints) == 2
    assert [p.hold_s for p in w.waypoints] == [0.0, 2.0]
    np.testing.assert_array_equal(w.waypoints[1].ned, [2, 2, -1])
    assert isinstance(parse_goal_command(b'"hold"'), HoldCommand)
    assert isinstance(parse_goal_command(b'"land"'), LandCommand)
    assert parse_goal_command(b'{"land": true, "id": 7}').id == 7
    ack = json.loads(encode_ack(True, "", c))
    assert ack == {"id": "a1", "accepted": True, "command": "goal", "reason": ""}


@pytest.mark.parametrize("payload, reason", [
    (b"{goal", "not JSON"),
    (b"\xff\xfe", "not JSON"),
    (b'"fly"', 'expected an object, "hold" or "land"'),
    (b"[1, 2, 3]", 'expected an object, "hold" or "land"'),
    (b'{"goal": [1, 2]}', "goal: expected [n, e, d]"),
    (b'{"goal": [1, 2, NaN]}', "goal: expected [n, e, d], 3 finite"),
    (b'{"goal": [1, "2", 3]}', "goal: expected [n, e, d]"),
    (b'{"goal": [1, true, 3]}', "goal: expected [n, e, d]"),
    (b'{"goal": [50, 2, -1]}', "outside the world's bounds"),
    (b'{"goal": [1, 2, -1], "speed": 3}', "unknown keys ['speed']"),
    (b'{"goal": [1, 2, -1], "land": true}', "exactly one of"),
    (b"{}", "exactly one of"),
    (b'{"waypoints": []}', "waypoints: expected a list of 1..1000"),
    (b'{"waypoints": [[1, 1, -1], {"ned": [1, 1, -1], "hold": -1}]}', "waypoints[1].hold"),
    (b'{"waypoints": [{"at": [1, 1, -1]}]}', "waypoints[0]: expected"),
    (b'{"hold": 1}', "hold: expected true"),
    (b'{"hold": true, "id": [1]}', "id: expected a string or an integer"),
    (b" " * 70000, "at most"),
])  # fmt: skip
def test_bad_commands_are_refused_with_the_reason(payload, reason):
    with pytest.raises(GoalCommandError) as err:
        parse_goal_command(payload, BOUNDS)
    assert reason in str(err.value)


def test_a_refused_command_keeps_its_id_in_the_ack():
    raw = b'{"goal": [1, 2], "id": "x9"}'
    with pytest.raises(GoalCommandError) as err:
        parse_goal_command(raw)
    ack = json.loads(encode_ack(False, str(err.value), cid=refused_id(raw)))
    assert ack["id"] == "x9" and not ack["accepted"] and "goal" in ack["reason"]
    assert refused_id(b"{nope") is None
