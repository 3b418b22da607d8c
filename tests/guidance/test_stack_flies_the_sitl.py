"""The whole guidance stack flies the simulated vehicle, end to end, in one process
(service/sitl_flight.py): ODOMETRY in, SET_POSITION_TARGET_LOCAL_NED out, OFFBOARD asked for
and confirmed, the SITL's nonlinear physics under its PX4-like controller as the plant."""

from __future__ import annotations

import numpy as np
import pytest

from common.world import load_world
from guidance.stack import Feedback, StackSettings
from service.sitl_flight import fly_sitl


@pytest.fixture(scope="module")
def world():
    return load_world("lwall_cage")


@pytest.mark.parametrize("goal_name", ["open", "hidden", "behind"])
def test_the_stack_flies_the_sitl_to_the_thesis_goals(world, goal_name):
    run = fly_sitl(world, goal_name)
    assert run.offboard_kept  # no failsafe on the way
    assert run.collisions == 0
    assert run.radius == 0.35  # the F450's collision radius, the stack's default
    assert run.min_clearance > 0.0, f"came within {run.min_clearance:.2f} m of a box's reach"
    assert run.reached, f"never arrived; ended at {run.pos_ned[-1]}, goal {run.goal_ned}"
    assert np.linalg.norm(run.pos_ned[-1] - run.goal_ned) < 0.3
    assert run.time_to_goal < 10.0  # ~6 s, as on the linear model (guidance/scenarios/lwall)
    # the vehicle flies what was streamed: each setpoint is the plan's x_1, the position one
    # tick on, and the vehicle is recorded one tick on
    track = np.linalg.norm(run.pos_ned - run.setpoint_ned, axis=1)
    assert np.median(track) < 0.05


def test_measured_attitude_fed_back_fights_the_autopilot(world):
    """Feedback.FULL (the measured attitude into a plan that assumes the MPC's own torques)
    is what the POSITION_VELOCITY default fixes: the same flight is worse with it."""
    good = fly_sitl(world, "hidden")
    bad = fly_sitl(world, "hidden", StackSettings(feedback=Feedback.FULL), max_time=12.0)
    assert not bad.reached or bad.collisions > 0 or bad.time_to_goal > 1.5 * good.time_to_goal


def test_fly_command_flies_the_sitl_and_draws_it(tmp_path, capsys):
    import argparse
    import json

    from common.world import box_clearance
    from service.commands import fly as fly_command

    parser = argparse.ArgumentParser()
    fly_command.register(parser.add_subparsers())
    png, out_json = tmp_path / "sitl.png", tmp_path / "sitl.json"
    args = parser.parse_args(["fly", "--plant", "sitl", "--goal-name", "open", "--png",
                              str(png), "--json", str(out_json)])  # fmt: skip
    assert args.func(args) == 0
    printed = capsys.readouterr().out
    assert "t =  2.0 s" in printed and "0 collision(s), OFFBOARD kept True" in printed
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    run = json.loads(out_json.read_text())["runs"]["sitl"]
    pos = np.array(run["pos_ned"])
    world = load_world("lwall_cage")
    assert run["reached"] and np.linalg.norm(pos[-1] - run["goal_ned"]) < 0.3
    assert np.isclose(run["min_clearance_m"], box_clearance(world, pos, 0.35).min(), atol=1e-3)
    bad = parser.parse_args(["fly", "--plant", "sitl", "--goal-name", "open", "--baseline"])
    assert bad.func(bad) == 2
    assert "only with --plant model" in capsys.readouterr().err


def test_a_lossy_link_still_flies(world):
    """30 % of MAVLink datagrams lost both ways: commands are repeated until acked (as SDKs
    do), ODOMETRY comes less often, setpoints still arrive well inside COM_OF_LOSS_T; the
    flight is the same as on a clean link (latency is another matter: see the module doc)."""
    from sitl.faults import FaultConfig

    run = fly_sitl(world, "hidden", link_faults=FaultConfig(loss=0.3), seed=3)
    assert run.offboard_kept and run.collisions == 0 and run.reached
    assert run.time_to_goal < 10.0


def test_odometry_predicted_over_its_age_keeps_the_margin_on_a_slow_link(world):
    """30 ms latency, 20 ms jitter both ways: each ODOMETRY is 30-50 ms old when read. Taken
    as the state now, the hidden flight touched the wall's reach; predicted over its age
    (GuidanceStack.tick's measured_at) it keeps the clean link's margin."""
    from sitl.faults import FaultConfig

    slow = FaultConfig(latency_s=0.03, jitter_s=0.02)
    run = fly_sitl(world, "hidden", link_faults=slow)
    blind = fly_sitl(world, "hidden", link_faults=slow, predict=False)
    assert run.collisions == 0 and run.reached and run.min_clearance > 0.05
    assert blind.min_clearance < run.min_clearance


def test_the_stack_flies_on_motion_capture(world):
    """The thesis's setup: the pose from the Vicon stream (noisy, late, lossy), velocity from
    guidance.estimation, no ODOMETRY at all."""
    from sitl.faults import FaultConfig
    from sitl.mocap import MocapConfig

    vicon = MocapConfig(pos_noise_m=0.002, faults=FaultConfig(loss=0.1, latency_s=0.01,
                                                              jitter_s=0.005))  # fmt: skip
    run = fly_sitl(world, "hidden", pose_source="mocap", mocap=vicon)
    assert run.offboard_kept and run.collisions == 0 and run.reached
    assert run.min_clearance > 0.05 and run.time_to_goal < 10.0
