"""The L-wall flights (thesis 6.4, figures 6.3, 7.1-7.3) on the linear model.

Collision is judged against the world's true boxes (clearance = box distance - radius),
never the sampled map the stack plans and makes regions with.
"""

import argparse

import numpy as np
import pytest

from common.world import box_clearance, load_world
from guidance.scenarios.lwall import LwallConfig, Variant, fly


@pytest.fixture(scope="module")
def world():
    return load_world("lwall_cage")


@pytest.fixture(scope="module")
def hidden(world):
    return fly("hidden", Variant.FULL, world=world)


def test_hidden_goal_is_reached_without_collision(hidden):
    assert hidden.reached
    assert hidden.min_clearance > 0.0
    assert hidden.n_plans >= 1 and len(hidden.plan_ned) > 0
    assert hidden.statuses.get("ok", 0) == len(hidden.time_s) - 1  # every tick OK
    # The flight follows the plan: every flown point is within one vehicle radius of the
    # planned path (the flown body always overlaps the planned one). The distance to the plan's
    # samples bounds the distance to the path from above, so this is the stricter check.
    gap = np.linalg.norm(hidden.pos_ned[:, None] - hidden.plan_ned[None], axis=2).min(axis=1)
    assert gap.max() < LwallConfig().stack.vehicle_radius
    # It went around the wall's south end (the plan's way), not over or through it.
    assert hidden.pos_ned[:, 1].min() < 1.5 - 0.25


def test_plain_fmpc_stalls_behind_the_wall(world, hidden):
    config = LwallConfig(max_time=2.0 * hidden.time_to_goal)
    greedy = fly("hidden", Variant.GREEDY, config, world=world)
    assert not greedy.reached  # twice the time, and still not there
    assert greedy.min_clearance > 0.0  # the corridor kept it off the wall
    # It stalled on the near side of the long leg, pressed toward the goal.
    assert np.all(greedy.pos_ned[:, 0] < world.obstacles[0].min[0])
    final_miss = np.linalg.norm(greedy.pos_ned[-1] - greedy.goal_ned)
    assert final_miss > 1.0


def test_open_goal_flies_in_cover_longer_than_straight(world):
    full = fly("open", Variant.FULL, world=world)
    straight = fly("open", Variant.STRAIGHT, world=world)
    assert full.reached and straight.reached
    assert full.min_clearance > 0.0 and straight.min_clearance > 0.0
    # Issue 12's criterion: twice the straight flight's time in cover, and at least a second.
    assert full.cover_time >= max(1.0, 2.0 * straight.cover_time)
    # Not an artefact of flying the same line slower: no point of that line is within cover's
    # reach, so a flight along it at any speed has none; the cover flight left the line.
    goal = world.goal("open")
    line = world.start + np.linspace(0.0, 1.0, 400)[:, None] * (goal - world.start)
    assert box_clearance(world, line, 0.0).min() > LwallConfig().cover_within
    # Cover costs time: the straight line is the faster one.
    assert straight.time_to_goal < full.time_to_goal


def test_behind_goal_is_reached_without_collision(world):
    run = fly("behind", Variant.FULL, world=world)  # the stack's own settings (2 s horizon)
    assert run.reached
    assert run.min_clearance > 0.0


def test_fly_command_draws_and_writes_the_flight(tmp_path, capsys):
    """``tacguide fly`` (a thin shell over ``fly``, so kept with the flight tests)."""
    import json

    from service.commands import fly as fly_command

    parser = argparse.ArgumentParser()
    fly_command.register(parser.add_subparsers())
    png, out_json = tmp_path / "fly.png", tmp_path / "fly.json"
    args = parser.parse_args(["fly", "--world", "lwall_cage", "--goal-name", "open",
                              "--png", str(png), "--json", str(out_json)])
    assert args.func(args) == 0
    printed = capsys.readouterr().out
    assert "open/full: t =  2.0 s" in printed  # progress as it flies
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    run = json.loads(out_json.read_text())["runs"]["full"]
    pos = np.array(run["pos_ned"])
    assert run["reached"] and np.linalg.norm(pos[-1] - run["goal_ned"]) < 0.3
    world = load_world("lwall_cage")
    assert np.isclose(run["min_clearance_m"], box_clearance(world, pos, 0.25).min(), atol=1e-3)
    # bad arguments: a one-line error and exit code 2
    bad = parser.parse_args(["fly", "--goal-name", "nowhere"])
    assert bad.func(bad) == 2
    assert "nowhere" in capsys.readouterr().err
