"""The whole guidance stack flies the simulated vehicle, end to end, in one process
(service/sitl_flight.py): ODOMETRY in, SET_POSITION_TARGET_LOCAL_NED out, OFFBOARD asked for
and confirmed, the SITL's nonlinear physics under its PX4-like controller as the plant."""

from __future__ import annotations

import numpy as np
import pytest

from common.world import load_world
from guidance.scenarios.lwall import LwallConfig, Variant, fly
from guidance.stack import Feedback, StackSettings
from service.sitl_flight import fly_sitl
from sitl.controller import ControllerGains

pytestmark = pytest.mark.slow  # each SITL flight is 5-25 s of simulated physics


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
    # As fast as the same stack on the linear model (the baseline, flown here with the same
    # settings), but for the autopilot's lag: its position loop (MPC_XY_P) follows a moving
    # setpoint one time constant 1 / P behind, and each run's arrival is seen on a stack tick.
    linear = fly(goal_name, Variant.FULL, LwallConfig(stack=StackSettings()), world=world)
    lag = 1.0 / ControllerGains().pos_p[0] + 2 * StackSettings().dt
    assert linear.reached and run.time_to_goal <= linear.time_to_goal + lag
    # the vehicle flies what was streamed: each setpoint is the plan's x_1, the position one
    # tick on, and the vehicle is recorded one tick on
    track = np.linalg.norm(run.pos_ned - run.setpoint_ned, axis=1)
    assert np.median(track) < 0.05


def test_either_feedback_flies_under_the_daemons_stream(world):
    """Feedback.FULL (the measured attitude into a plan that assumes the MPC's own torques)
    collided 1-3 times under the old 10 Hz x_1 stream; under the daemon's 50 Hz stream
    sampled from the plan (service/companion/setpoint_kinds.py) both feedbacks reach the goal
    without contact (docs/decisions.md "Feedback"). POSITION_VELOCITY stays the default: the
    autopilot owns the attitude."""
    for feedback in Feedback:
        run = fly_sitl(world, "hidden", StackSettings(feedback=feedback), max_time=12.0)
        assert run.reached and run.collisions == 0 and run.min_clearance > 0.0, feedback


@pytest.mark.parametrize("yaw0", [np.pi / 2, np.pi])
def test_any_heading_flies_as_heading_zero(world, yaw0):
    """The state's velocity is NED and the tilt heading-free (guidance/model.py "Frames"): a
    vehicle facing east or south on the ground flies the hidden goal as one facing north does
    (the same planner, the same MPC problem), and keeps its heading."""
    north = fly_sitl(world, "hidden")
    turned = fly_sitl(world, "hidden", yaw0=yaw0)
    assert turned.reached and turned.collisions == 0 and turned.min_clearance > 0.05
    assert abs(turned.time_to_goal - north.time_to_goal) <= 0.5  # five ticks
    n = min(len(north.pos_ned), len(turned.pos_ned))
    gap = np.linalg.norm(north.pos_ned[:n] - turned.pos_ned[:n], axis=1)
    assert np.max(gap) < 0.3  # less than the vehicle's radius apart all the way


def test_attitude_setpoints_fly_the_hidden_goal(world):
    """SET_ATTITUDE_TARGET from the MPC's own inputs (tilt and thrust) instead of position
    targets: the SITL's attitude loop alone flies the plan round the wall."""
    run = fly_sitl(world, "hidden", setpoint_kind="attitude")
    assert run.offboard_kept and run.reached and run.collisions == 0
    assert run.min_clearance > 0.0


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
