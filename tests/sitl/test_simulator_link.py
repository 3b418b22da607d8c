"""The whole Simulator seen by a companion over MAVLink, in memory: the boot state, external
vision counted, the clock a companion can synchronise to, and the offboard-loss failsafe flown
on the real physics."""

import math
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as M

from common.world import load_world
from protocol.mavlink import MavlinkCodec
from protocol.px4_modes import FlightMode, decode_custom_mode
from protocol.setpoints import TrajectorySetpoint, encode_position_target
from sitl.environment import Wind
from sitl.faults import FaultConfig
from sitl.simulator import Simulator
from tests.sitl.test_endpoint import joined_texts

PEER = "companion"
DT = 0.001


class Companion:
    """A MAVLink peer of the simulator; ``run`` advances it in 1 ms steps and collects."""

    def __init__(self, sim: Simulator):
        self.sim, self.codec, self.inbox = sim, MavlinkCodec(255, 190), []
        sim.add_mavlink_peer(PEER)
        self.stream: TrajectorySetpoint | None = None  # sent at 20 Hz while set

    def send(self, msg) -> None:
        self.sim.receive_mavlink(self.codec.pack(msg), PEER)

    def run(self, seconds: float, each=None) -> list:
        got = []
        for _ in range(int(round(seconds / DT))):
            if self.stream is not None and round(self.sim.time / DT) % 50 == 0:
                self.send(encode_position_target(self.codec.mav, self.stream, 0))
            if each:
                each(self)
            self.sim.advance(self.sim.time + DT)
            for data, _ in self.sim.mavlink_datagrams():
                got += [(self.sim.time, m) for m in self.codec.parse(data)]
        self.inbox += got
        return [m for _, m in got]

    def command(self, cmd, *p):
        self.send(self.codec.mav.command_long_encode(1, 1, cmd, 0, *(list(p) + [0.0] * 7)[:7]))
        (ack,) = [m for m in self.run(0.01) if m.get_type() == "COMMAND_ACK"]
        return ack.result

    def texts(self) -> str:
        return joined_texts(m for _, m in self.inbox)


def heartbeats(msgs):
    return [m for m in msgs if m.get_type() == "HEARTBEAT"]


def test_boot_refuses_arming_with_the_reason_freezes_physics_then_goes_standby():
    wind = Wind(steady_ned=np.array([2.0, 0.0, 0.0]), gust_std=np.full(3, 0.5), seed=1)
    sim = Simulator(load_world("lwall_cage"), mocap=None, wind=wind)
    c = Companion(sim)
    start = sim.state
    sim.hold_boot("still starting (compiling kernels)")
    hb = heartbeats(c.run(2.5))
    assert len(hb) == 3 and all(h.system_status == M.MAV_STATE_BOOT for h in hb)  # 1 Hz from t=0
    sys_status = [m for m in c.inbox if m[1].get_type() == "SYS_STATUS"][-1][1]
    assert not sys_status.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK
    for force in (0, 21196):  # not even a forced arm: the vehicle cannot fly yet
        assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, force) == \
            M.MAV_RESULT_TEMPORARILY_REJECTED
    assert c.command(M.MAV_CMD_NAV_TAKEOFF) == M.MAV_RESULT_TEMPORARILY_REJECTED
    assert "Arming denied: still starting (compiling kernels)" in c.texts()
    assert not sim.autopilot.armed
    for name in ("pos_ned", "vel_ned", "q_wxyz"):  # frozen, though the wind blows
        np.testing.assert_array_equal(getattr(sim.state, name), getattr(start, name))
    sim.end_boot("Ready")
    assert sim.physics.time == pytest.approx(sim.time)  # its clock (gusts) caught up
    hb = heartbeats(c.run(1.0))
    assert hb and hb[-1].system_status == M.MAV_STATE_STANDBY and "Ready" in c.texts()
    assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED


def odometry(codec, frame=M.MAV_FRAME_LOCAL_FRD, child=M.MAV_FRAME_BODY_FRD,
             estimator=M.MAV_ESTIMATOR_TYPE_VISION, pos=(1.5, 3.0, 0.0), q=(1.0, 0.0, 0.0, 0.0),
             vel=(0.0, 0.0, 0.0)):
    cov = [math.nan] + [0.0] * 20
    return codec.mav.odometry_encode(123, frame, child, *pos, list(q), *vel, 0.0, 0.0, 0.0, cov,
                                     cov, 0, estimator, 100)


def test_external_vision_odometry_is_counted_and_refusals_by_field():
    sim = Simulator(load_world("lwall_cage"), mocap=None)
    c = Companion(sim)
    nan = math.nan
    cases = {  # what each message is, and the field PX4 would refuse it by (None: fused)
        "vision": (dict(), None),
        "vio, LOCAL_NED": (dict(frame=M.MAV_FRAME_LOCAL_NED, estimator=M.MAV_ESTIMATOR_TYPE_VIO),
                           None),
        "velocity unknown": (dict(vel=(nan, nan, nan)), None),
        "mocap estimator": (dict(estimator=M.MAV_ESTIMATOR_TYPE_MOCAP), "estimator_type"),
        "old MOCAP_NED (14)": (dict(frame=14), "frame_id"),
        "ENU child": (dict(child=M.MAV_FRAME_LOCAL_ENU), "child_frame_id"),
        "NaN position": (dict(pos=(nan, 0.0, 0.0)), "position"),
        "half quaternion": (dict(q=(0.5, 0.0, 0.0, 0.0)), "q"),
        "infinite velocity": (dict(vel=(math.inf, 0.0, 0.0)), "velocity"),
    }
    for _ in range(30):  # a 30 Hz second of each
        for kw, _field in cases.values():
            c.send(odometry(c.codec, **kw))
        c.run(1 / 30)
    ev = sim.endpoint.vision
    expect_valid = 30 * sum(f is None for _, f in cases.values())
    expect_refused = {f: 30 for _, f in cases.values() if f is not None}
    assert ev.valid == expect_valid and ev.refused == expect_refused
    said = c.texts()
    assert "PX4 routes MOCAP to vehicle_mocap_odometry" in said
    assert said.count("refused: estimator_type") == 1  # told at most once a second per kind
    assert said.count("External vision: receiving ODOMETRY") == 1


def test_timesync_and_odometry_share_the_vehicle_clock_so_the_offset_is_recoverable():
    """A companion whose clock reads the vehicle's + 1234.5 s, over a link with 20 ms latency
    each way: the TIMESYNC round trip gives the offset to within a physics step, and ODOMETRY
    stamps mapped through it fall 20 ms (the latency) before their arrival."""
    sim = Simulator(load_world("lwall_cage"), mocap=None,
                    link_faults=FaultConfig(latency_s=0.02))
    c = Companion(sim)
    offset_true = 1234.5
    c.run(0.5)

    def ours(_):
        return sim.time + offset_true

    sent_at = ours(None)
    c.send(c.codec.mav.timesync_encode(0, int(sent_at * 1e9)))
    got = c.run(0.1)
    (reply,) = [(t, m) for t, m in c.inbox if m.get_type() == "TIMESYNC"]
    arrived = reply[0] + offset_true
    assert reply[1].ts1 == int(sent_at * 1e9)  # ours, echoed
    estimate = (reply[1].ts1 * 1e-9 + arrived) / 2 - reply[1].tc1 * 1e-9  # ours - vehicle's
    assert estimate == pytest.approx(offset_true, abs=DT)
    odom = [(t + offset_true, m) for t, m in c.inbox if m.get_type() == "ODOMETRY"]
    assert len(odom) >= 2 and got
    for arrival, m in odom:
        age = arrival - (m.time_usec * 1e-6 + estimate)
        assert age == pytest.approx(0.02, abs=2 * DT)


def fly_offboard_then_stop(action: int | None):
    sim = Simulator(load_world("lwall_cage"), mocap=None)
    if action is not None:
        sim.params.set("COM_OBL_RC_ACT", action)
    c = Companion(sim)
    c.run(1.5)
    assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert c.command(M.MAV_CMD_NAV_TAKEOFF) == M.MAV_RESULT_ACCEPTED
    c.run(8.0)
    target = np.array([3.0, 2.0, -1.5])
    c.stream = TrajectorySetpoint(pos_ned=target, yaw=0.0)
    c.run(0.2)
    assert c.command(M.MAV_CMD_DO_SET_MODE, 129, 6) == M.MAV_RESULT_ACCEPTED
    c.run(6.0)
    assert sim.autopilot.mode == FlightMode.OFFBOARD
    np.testing.assert_allclose(sim.state.pos_ned, target, atol=0.1)
    c.stream = None  # the companion stops
    lost_at, lost_pos = sim.time, sim.state.pos_ned
    return sim, c, lost_at, lost_pos


def test_offboard_loss_holds_where_the_stream_stopped():
    sim, c, lost_at, lost_pos = fly_offboard_then_stop(None)  # default COM_OBL_RC_ACT: Hold
    loss_t = sim.params.get("COM_OF_LOSS_T")
    c.run(loss_t - 0.05)
    assert sim.autopilot.mode == FlightMode.OFFBOARD  # not before COM_OF_LOSS_T
    c.run(0.1)
    assert sim.autopilot.mode == FlightMode.HOLD and sim.autopilot.failsafe
    worst = 0.0

    def track(_):
        nonlocal worst
        worst = max(worst, float(np.linalg.norm(sim.state.pos_ned - lost_pos)))

    c.run(5.0, each=track)
    assert worst < 0.1  # it was at rest on the target: Hold keeps it there
    hb = heartbeats(m for _, m in c.inbox)[-1]
    assert decode_custom_mode(hb.custom_mode) == (4, 3) and hb.system_status == M.MAV_STATE_CRITICAL


def test_offboard_loss_lands_below_where_the_stream_stopped_and_disarms():
    sim, c, lost_at, lost_pos = fly_offboard_then_stop(4)  # COM_OBL_RC_ACT 4: Land
    fall = -lost_pos[2]  # metres above the floor (z = 0)
    bound = sim.params.get("COM_OF_LOSS_T") + fall / sim.params.get("MPC_LAND_SPEED") + 1.5
    c.run(bound)  # the descent at MPC_LAND_SPEED, touchdown confirmation, and slack
    assert not sim.autopilot.armed and sim.physics.landed
    assert "Landing complete" in c.texts()
    np.testing.assert_allclose(sim.state.pos_ned[:2], lost_pos[:2], atol=0.1)
    assert sim.collisions.count == 0


def test_a_deferred_vehicle_is_on_the_link_without_numba_then_flies_once_attached():
    """The link half imports no kernel module (a fresh interpreter proves it); in process, the
    deferred vehicle heartbeats BOOT at its start position, then flies once attached."""
    import subprocess
    import sys

    probe = ("import sys; from common.world import load_world; from sitl.simulator import "
             "Simulator; s = Simulator(load_world('lwall_cage'), defer_vehicle=True); "
             "s.add_mavlink_peer('p'); s.advance(1.0); assert s.mavlink_datagrams() is not None; "
             "print(sorted(m for m in ('numba', 'scipy', 'sitl.physics') if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                          timeout=60, cwd=Path(__file__).resolve().parents[2])
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"

    sim = Simulator(load_world("lwall_cage"), mocap=None, defer_vehicle=True)
    c = Companion(sim)
    hb = heartbeats(c.run(1.5))
    assert hb and all(h.system_status == M.MAV_STATE_BOOT for h in hb)
    pos = [m for _, m in c.inbox if m.get_type() == "LOCAL_POSITION_NED"][-1]
    np.testing.assert_allclose([pos.x, pos.y, pos.z], [1.5, 3.0, 0.0])  # the floor below start
    assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_TEMPORARILY_REJECTED
    sim.end_boot("Ready", sim.prepare_vehicle())
    assert sim.warmed and sim.physics.time == pytest.approx(sim.time)
    assert sim.params.get("MPC_THR_HOVER") == pytest.approx(
        min(0.9, max(0.1, sim.vehicle.hover_thrust_fraction)))  # from the airframe, as built
    assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert c.command(M.MAV_CMD_NAV_TAKEOFF) == M.MAV_RESULT_ACCEPTED
    c.run(8.0)
    alt = sim.params.get("MIS_TAKEOFF_ALT")
    assert sim.autopilot.mode == FlightMode.HOLD
    np.testing.assert_allclose(sim.state.pos_ned, [1.5, 3.0, -alt], atol=0.1)
