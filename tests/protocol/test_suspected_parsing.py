"""A suspected observer in every place observers are written: the world file, the zenoh message
and the daemon's TOML. One set of rules (common/world.py): a grouped observer's weight is a
probability in [0, 1], a group's probabilities sum to at most 1; each break is one named line."""

import pytest

from common.world import Observer, ObserverError, load_world, parse_world
from protocol.observers_message import (
    ObserversMessageError,
    encode_observers,
    parse_observers_message,
)
from service.daemon.config import ConfigError, load_config

BASE = {"bounds": {"min": [0, 0, -3], "max": [12, 6, 0]}}


def cand(p, group="sentry", **kw):
    return {"position": [1, 2, -1], "weight": p, "group": group, **kw}


def test_a_group_parses_and_round_trips_through_the_message():
    w = parse_world({**BASE, "observers": [cand(0.5), cand(0.3), cand(0.0),
                                           {"position": [3, 3, -1], "weight": 4}]})
    assert [o.group for o in w.observers] == ["sentry", "sentry", "sentry", None]
    assert [o.weight for o in w.observers] == [0.5, 0.3, 0.0, 4.0]  # 4: an importance
    back = parse_observers_message(encode_observers(w.observers)).observers
    assert [(o.group, o.weight) for o in back] == [(o.group, o.weight) for o in w.observers]


@pytest.mark.parametrize("obs, match", [
    ([cand(0.6), cand(0.5)], r"group 'sentry': the probabilities sum to 1\.1 > 1"),
    ([cand(1.2)], r"a probability \(group 'sentry'\) must lie in \[0, 1\], got 1\.2"),
    ([cand(-0.1)], r"must lie in \[0, 1\]"),
    ([cand(0.5, group="")], "group: expected a non-empty string"),
    ([cand(0.5, group=3)], "group: expected a non-empty string"),
    ([{"position": [1, 2, -1], "weight": 0}], "weight: must be a finite number > 0"),
])
def test_bad_groups_are_named_on_one_line(obs, match):
    with pytest.raises(ObserverError, match=match) as err:
        parse_world({**BASE, "observers": obs}, "scene.json")
    assert "\n" not in str(err.value) and "scene.json" in str(err.value)
    with pytest.raises(ObserversMessageError, match=match):
        parse_observers_message(encode_observers_raw(obs))


def encode_observers_raw(obs) -> bytes:
    import json

    return json.dumps({"observers": obs}).encode()


def test_two_groups_are_summed_apart():
    w = parse_world({**BASE, "observers": [cand(0.7), cand(0.7, group="guard")]})
    assert {o.group for o in w.observers} == {"sentry", "guard"}


def test_the_config_takes_a_group_and_refuses_a_sum_over_one(tmp_path):
    body = """
[[guidance.observers]]
position_ned = [2.0, 5.0, -1.0]
weight = 0.6
group = "sentry"
[[guidance.observers]]
position_ned = [9.0, 5.0, -1.0]
weight = {p}
group = "sentry"
"""
    good = tmp_path / "good.toml"
    good.write_text(body.format(p=0.4))
    from service.daemon.build import configured_observers

    a, b = configured_observers(load_config(good))
    assert (a.group, a.weight, b.group, b.weight) == ("sentry", 0.6, "sentry", 0.4)
    bad = tmp_path / "bad.toml"
    bad.write_text(body.format(p=0.5))
    with pytest.raises(ConfigError, match=r"guidance.observers: group 'sentry': .* sum to 1\.1"):
        load_config(bad)
    bad.write_text(body.format(p=1.5).replace('group = "sentry"\n[[', '[[', 1))
    with pytest.raises(ConfigError, match=r"guidance.observers: .*\[0, 1\], got 1\.5"):
        load_config(bad)


def test_the_shipped_suspected_scene_is_one_sentry_that_may_be_absent():
    world = load_world("suspected")
    groups = {o.group for o in world.observers}
    assert groups == {"sentry"} and len(world.observers) >= 3
    assert 0.0 < sum(o.weight for o in world.observers) <= 1.0
    assert all(isinstance(o, Observer) for o in world.observers)
