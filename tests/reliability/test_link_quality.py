"""The daemon's view of a poor MAVLink link (service/companion/link_quality.py), the stack's
speed-limit hook and the resent PARAM_SET, each against an independent count or closed form:
losses counted from seq against the frames a seeded channel really dropped; the one-way delay
against the latency the replies were given; the speed cap against v tau = v_max tau_ok; the
MPC's plan against its own cap; MIS_TAKEOFF_ALT against the SITL's parameter after the first
PARAM_SET was lost. Then the in-process flight through 20 % loss and 50 ms each way."""

from __future__ import annotations

import numpy as np
import pytest

from common.world import load_world
from guidance.errors import InvalidInputError
from guidance.model import VEL, state_from_pose
from guidance.stack import GuidanceStack
from protocol.mavlink import MavlinkCodec
from protocol.timesync import TimeSync
from service.companion.link import CommandState, Companion
from service.companion.link_quality import LinkQuality, SlowDown
from service.companion.pose_sources import OdometryPose
from service.companion.setpoint_kinds import PositionTarget
from service.sitl_flight import fly_sitl
from sitl.faults import FaultConfig
from sitl.simulator import Simulator

WORLD = load_world("lwall_cage")


def test_losses_counted_from_seq_are_the_frames_the_channel_dropped():
    rng = np.random.default_rng(4)
    q, dropped = LinkQuality(), 0
    for i in range(20_000):
        if rng.random() < 0.2:
            dropped += 1
            continue
        q.on_frame(i % 256, now=i * 0.01)
    assert q.lost == dropped  # every drop counted (no run of 128 lost in a row here)
    assert q.received == 20_000 - dropped
    assert abs(q.loss - 0.2) < 0.06  # the recent average (100 frames) near the true rate


def test_a_late_frame_is_not_255_losses():
    q = LinkQuality()
    for seq in [0, 1, 3, 2, 4, 5, 7, 6, 8]:  # UDP reordering, nothing lost
        q.on_frame(seq, 0.0)
    assert q.lost == 0 and q.received == 9 and q.loss < 1e-12


def test_one_way_delay_is_half_the_median_round_trip():
    vehicle, companion = MavlinkCodec(1, 1), MavlinkCodec(1, 191)
    clock = TimeSync(window=10)
    legs = [0.05, 0.05, 0.07, 0.05, 0.06, 0.05, 0.2, 0.05, 0.05]  # s, each way, one slow one
    now = 10.0
    for d in legs:
        req = clock.request(companion.mav, now)
        frame = vehicle.pack(vehicle.mav.timesync_encode(int((now + d) * 1e9), req.ts1))
        (reply,) = companion.parse(frame)
        assert clock.receive(reply, now + 2 * d)
        now += 1.0
    assert LinkQuality.one_way_s(clock) == pytest.approx(0.05)
    assert LinkQuality.one_way_s(TimeSync()) is None


@pytest.mark.parametrize("one_way,loss", [(0.0, 0.0), (0.02, 0.0), (0.05, 0.2), (0.1, 0.3),
                                          (0.15, 0.2), (1.0, 0.5)])
def test_the_speed_cap_keeps_the_distance_flown_over_the_dead_time(one_way, loss):
    s, v_max = SlowDown(), 2.5
    cap = s.cap(v_max, one_way, loss)
    tau = 2 * one_way + loss * s.gap_s
    assert s.v_min <= cap <= v_max
    if tau <= s.tau_ok_s:
        assert cap == v_max
    elif cap > s.v_min:  # the largest step that keeps v tau within v_max tau_ok
        assert cap * tau <= v_max * s.tau_ok_s + 1e-9
        assert (cap + s.step) * tau > v_max * s.tau_ok_s
    else:
        assert v_max * s.tau_ok_s / tau < s.v_min + s.step
    assert s.cap(v_max, None, 0.5) == v_max  # nothing measured yet: no cap


def test_the_mpc_plan_keeps_the_stacks_speed_limit():
    stack = GuidanceStack(WORLD)
    stack.set_goal(WORLD.goal("open"), 0.0)
    x = state_from_pose(WORLD.start, np.array([1.0, 0, 0, 0]), np.zeros(3), np.zeros(3))
    stack.set_speed_limit(0.6)
    assert stack.speed_limit == 0.6
    top = 0.0
    for k in range(15):
        out = stack.tick(x, 0.1 * k)
        top = max(top, float(np.abs(out.x_pred[:, VEL]).max()))
        x = out.x_pred[0]  # the plant follows the plan exactly
    assert 0.5 < top <= 0.6 + 1e-3  # it flew at the cap and not beyond
    stack.set_speed_limit(None)
    assert stack.speed_limit == stack.settings.max_speed
    stack.set_speed_limit(99.0)  # never above the settings'
    assert stack.speed_limit == stack.settings.max_speed
    with pytest.raises(InvalidInputError, match="max_speed"):
        stack.set_speed_limit(0.0)


def test_a_lost_param_set_is_sent_again_until_the_vehicle_echoes_it():
    sim = Simulator(WORLD, mocap=None)
    sim.add_mavlink_peer("companion")
    c = Companion(OdometryPose(), PositionTarget())
    p = c.set_param(b"MIS_TAKEOFF_ALT", 1.25, now=0.0)
    c.datagrams_to_send()  # the first PARAM_SET is lost on the way
    t = 0.0
    while p.state is CommandState.PENDING and t < 3.0:
        t += 0.05
        sim.advance(t)
        c.poll(t)
        for data in c.datagrams_to_send():
            sim.receive_mavlink(data, "companion")
        for data, _ in sim.mavlink_datagrams():
            c.receive_mavlink(data, t)
    assert p.state is CommandState.ACCEPTED and p.sent == 2
    assert sim.params.get("MIS_TAKEOFF_ALT") == pytest.approx(1.25)
    assert 0.5 <= p.answered_at <= 0.6  # the resend went at retry_s
    # a value the vehicle will not take is echoed as the old one: refused
    q = c.set_param(b"MIS_TAKEOFF_ALT", 1e6, now=t)
    for data in c.datagrams_to_send():
        sim.receive_mavlink(data, "companion")
    sim.advance(t + 0.05)
    for data, _ in sim.mavlink_datagrams():
        c.receive_mavlink(data, t + 0.05)
    assert q.state is CommandState.REFUSED


@pytest.mark.slow
def test_twenty_percent_loss_and_50_ms_each_way_in_process_keeps_the_margin():
    """Seed 0 failed its takeoff before PARAM_SET was resent (a climb to the default 2.5 m)."""
    run = fly_sitl(WORLD, "hidden", link_faults=FaultConfig(loss=0.2, latency_s=0.05), seed=0)
    assert run.reached and run.collisions == 0 and run.offboard_kept
    assert run.min_clearance > 0.1


@pytest.mark.slow
def test_the_setpoint_predicted_over_the_way_back_widens_the_margin_at_100_ms():
    faults = FaultConfig(loss=0.2, latency_s=0.1)
    aware = fly_sitl(WORLD, "hidden", link_faults=faults, seed=0, max_time=30.0)
    blind = fly_sitl(WORLD, "hidden", link_faults=faults, seed=0, max_time=30.0,
                     link_aware=False)
    print(f"\nmin clearance {aware.min_clearance:.3f} m (link-aware) against "
          f"{blind.min_clearance:.3f} m; to the goal {aware.time_to_goal} s / "
          f"{blind.time_to_goal} s")
    assert aware.reached and aware.collisions == 0
    assert aware.min_clearance > blind.min_clearance + 0.05
