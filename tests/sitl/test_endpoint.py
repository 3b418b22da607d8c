"""The vehicle endpoint against a pymavlink codec as the ground station, all in memory."""

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as M

from protocol.mavlink import SIGNING_EPOCH_UNIX, DropReason, MavlinkCodec
from protocol.px4_modes import FlightMode, decode_custom_mode
from protocol.setpoints import (
    MASK_POSITION_YAW,
    AttitudeSetpoint,
    TrajectorySetpoint,
    encode_position_target,
)
from sitl.autopilot import Autopilot
from sitl.endpoint import Endpoint, SigningSetup
from sitl.params_store import ParamStore
from sitl.types import VehicleState

PEER = ("gcs", ("127.0.0.1", 14550))
KEY = bytes(range(1, 33))
UNIX0 = SIGNING_EPOCH_UNIX + 3.5e8


def joined_texts(msgs) -> str:
    """Every STATUSTEXT in ``msgs``, chunks (same id, chunk_seq order) joined."""
    whole, parts = [], {}
    for m in msgs:
        if m.get_type() == "STATUSTEXT":
            if m.id == 0:
                whole.append(m.text)
            else:
                parts.setdefault(m.id, []).append((m.chunk_seq, m.text))
    whole += ["".join(t for _, t in sorted(p)) for p in parts.values()]
    return " | ".join(whole)


class World:
    """An endpoint plus a hand-driven vehicle state (no physics), and one ground station."""

    def __init__(self, params=None, signing=None, gcs_key=None):
        self.params = ParamStore(params)
        self.ap = Autopilot(self.params)
        self.ep = Endpoint(self.ap, self.params, signing=signing)
        self.ep.add_peer(PEER)
        self.gcs = MavlinkCodec(255, 190)
        if gcs_key:
            self.gcs.setup_signing(gcs_key, UNIX0 + 1)
            self.gcs.mav.signing.allow_unsigned_callback = None
        self.now = 0.0
        self.landed = True
        self.state = VehicleState(pos_ned=np.array([1.0, 2.0, 0.0]))
        self.inbox: list = []

    def send(self, msg) -> None:
        self.ep.receive_datagram(self.gcs.pack(msg), PEER, self.now, self.state)

    def run(self, seconds: float, step: float = 0.01, each=None) -> list:
        out = []
        end = self.now + seconds
        while self.now < end - 1e-9:
            self.now = round(self.now + step, 9)
            if each:
                each(self)
            self.ap.update(self.state, self.landed, self.now)
            out += self.pump()
        return out

    def pump(self) -> list:
        got = []
        for data, peer in self.ep.datagrams_to_send(self.now, self.state):
            assert peer == PEER
            got += self.gcs.parse(data)
        self.inbox += got
        return got

    def command(self, cmd, *params, target=(1, 1), kind="long"):
        p = list(params) + [0.0] * (7 - len(params))
        if kind == "long":
            self.send(self.gcs.mav.command_long_encode(*target, cmd, 0, *p))
        else:
            self.send(self.gcs.mav.command_int_encode(*target, 0, cmd, 0, 0, *p[:4], 0, 0, p[6]))
        return [m for m in self.pump() if m.get_type() == "COMMAND_ACK"]

    def texts(self) -> str:
        t = joined_texts(self.inbox)
        self.inbox.clear()
        return t

    def last(self, kind: str, msgs=None):
        return [m for m in (msgs if msgs is not None else self.inbox) if m.get_type() == kind][-1]


def ready_world(**kw) -> World:
    w = World(**kw)
    w.run(1.5)  # estimator warm-up
    return w


def test_heartbeat_identity_and_custom_mode():
    w = World()
    msgs = w.run(2.0)
    hb = [m for m in msgs if m.get_type() == "HEARTBEAT"]
    assert len(hb) in (2, 3)  # 1 Hz
    h = hb[-1]
    assert (h.get_srcSystem(), h.get_srcComponent()) == (1, 1)
    assert (h.type, h.autopilot, h.mavlink_version) == (M.MAV_TYPE_QUADROTOR,
                                                        M.MAV_AUTOPILOT_PX4, 3)
    assert h.base_mode == M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert h.custom_mode == 0x03040000 == (4 << 16) | (3 << 24)  # AUTO.LOITER
    assert h.system_status == M.MAV_STATE_STANDBY


def test_telemetry_rates_frames_and_prearm_bit():
    w = World()
    msgs = w.run(2.0)
    count = {k: sum(m.get_type() == k for m in msgs) for k in
             ("ATTITUDE", "LOCAL_POSITION_NED", "ODOMETRY", "SYS_STATUS", "EXTENDED_SYS_STATE")}
    assert 55 <= count["ATTITUDE"] <= 62 and 55 <= count["ODOMETRY"] <= 62  # 30 Hz
    assert count["SYS_STATUS"] in (2, 3) and count["EXTENDED_SYS_STATE"] in (2, 3)
    odo = w.last("ODOMETRY", msgs)
    assert (odo.frame_id, odo.child_frame_id) == (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_BODY_FRD)
    assert odo.q == [1.0, 0.0, 0.0, 0.0] and (odo.x, odo.y, odo.z) == (1.0, 2.0, 0.0)
    assert w.last("EXTENDED_SYS_STATE", msgs).landed_state == M.MAV_LANDED_STATE_ON_GROUND
    sys_status = w.last("SYS_STATUS", msgs)
    assert sys_status.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK  # armable
    early = World()
    s = early.last("SYS_STATUS", early.run(0.5))
    assert not s.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK  # warming up


def test_set_message_interval_changes_and_disables_a_stream():
    w = ready_world()
    (ack,) = w.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 100_000)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    n = sum(m.get_type() == "ATTITUDE" for m in w.run(2.0))
    assert 19 <= n <= 21  # 10 Hz
    w.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, -1)
    assert not any(m.get_type() == "ATTITUDE" for m in w.run(1.0))
    (ack,) = w.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, 99999, 1000)
    assert ack.result == M.MAV_RESULT_DENIED and "99999" in w.texts()


@pytest.mark.parametrize("kind", ["long", "int"])
def test_every_command_is_acked_unknown_ones_unsupported(kind):
    w = ready_world()
    for cmd in (31000, M.MAV_CMD_DO_SET_SERVO, M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN):
        (ack,) = w.command(cmd, kind=kind)
        assert (ack.command, ack.result) == (cmd, M.MAV_RESULT_UNSUPPORTED)
        assert (ack.target_system, ack.target_component) == (255, 190)  # to the sender


def test_repeated_commands_are_idempotent():
    w = ready_world()
    acks = [w.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)[0] for _ in range(4)]
    assert [a.result for a in acks] == [M.MAV_RESULT_ACCEPTED] * 4 and w.ap.armed
    hold = [w.command(M.MAV_CMD_DO_SET_MODE, 1, 4, 3)[0] for _ in range(3)]
    assert all(a.result == M.MAV_RESULT_ACCEPTED for a in hold) and w.ap.mode == FlightMode.HOLD


def test_nan_in_optional_parameters_means_unused_but_not_in_required_ones():
    """MAVSDK sends NaN for unused COMMAND_LONG parameters (ARM_DISARM's force, DO_SET_MODE's
    sub mode); PX4 reads them as defaults. A NaN where a value is required is still refused."""
    nan = float("nan")
    w = ready_world()
    (ack,) = w.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, nan, nan, nan, nan, nan, nan)
    assert ack.result == M.MAV_RESULT_ACCEPTED and w.ap.armed
    (ack,) = w.command(M.MAV_CMD_DO_SET_MODE, 1, 3, nan)  # POSCTL has no sub mode
    assert ack.result == M.MAV_RESULT_ACCEPTED and w.ap.mode == FlightMode.POSCTL
    (ack,) = w.command(M.MAV_CMD_DO_SET_MODE, 1, nan, nan)
    assert ack.result == M.MAV_RESULT_DENIED and "not a number" in w.texts()


def test_addressing_broadcast_and_other_targets():
    w = ready_world()
    assert w.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, target=(2, 1)) == []  # not for us
    assert w.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, target=(1, 50)) == []
    (ack,) = w.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, target=(0, 0))  # broadcast
    assert ack.result == M.MAV_RESULT_ACCEPTED and w.ap.armed


def test_arm_refused_without_pose_with_statustext():
    w = World()
    w.run(0.3)
    w.texts()
    (ack,) = w.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result == M.MAV_RESULT_TEMPORARILY_REJECTED and not w.ap.armed
    assert "Arming denied: estimator not ready" in w.texts()


def setpoint_msg(w: World, pos=(3.0, 2.0, -2.0), mask=MASK_POSITION_YAW):
    sp = TrajectorySetpoint(pos_ned=np.array(pos, float), yaw=0.0)
    msg = encode_position_target(w.gcs.mav, sp, int(w.now * 1000))
    msg.type_mask = mask
    return msg


def heartbeat_mode(w: World, seconds=1.1, each=None):
    hb = w.last("HEARTBEAT", w.run(seconds, each=each))
    return decode_custom_mode(hb.custom_mode), hb.system_status


def test_offboard_entry_needs_a_recent_setpoint_confirmed_by_heartbeat():
    w = ready_world()
    w.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    w.texts()
    (ack,) = w.command(M.MAV_CMD_DO_SET_MODE, 129, 6)
    assert ack.result == M.MAV_RESULT_TEMPORARILY_REJECTED
    assert "Offboard refused" in w.texts()
    w.send(setpoint_msg(w))
    (ack,) = w.command(M.MAV_CMD_DO_SET_MODE, 129, 6)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    mode, status = heartbeat_mode(w, each=lambda w: w.send(setpoint_msg(w)))
    assert mode == (6, 0) and status == M.MAV_STATE_ACTIVE


def test_invalid_setpoints_are_not_proof_of_life():
    w = ready_world()
    w.send(setpoint_msg(w, mask=0x0DFF))  # ignores everything
    att = w.gcs.mav.set_attitude_target_encode(0, 1, 1, 64, [1, 0, 0, 0], 0, 0, 0, 0.5)
    w.send(att)  # attitude without thrust (PX4 #27622)
    w.send(w.gcs.mav.set_position_target_local_ned_encode(0, 1, 1, 7, MASK_POSITION_YAW,
                                                          *[0.0] * 11))  # unsupported frame
    w.pump()
    said = w.texts()
    assert "ignores every field" in said and "without thrust" in said and "frame 7" in said
    assert math.isinf(w.ap.last_setpoint_time)
    (ack,) = w.command(M.MAV_CMD_DO_SET_MODE, 1, 6)
    assert ack.result == M.MAV_RESULT_TEMPORARILY_REJECTED


def test_attitude_setpoint_is_proof_of_life():
    w = ready_world()
    w.send(w.gcs.mav.set_attitude_target_encode(0, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, 0.5))
    assert isinstance(w.ap.offboard_setpoint, AttitudeSetpoint)
    (ack,) = w.command(M.MAV_CMD_DO_SET_MODE, 1, 6)
    assert ack.result == M.MAV_RESULT_ACCEPTED


@pytest.mark.parametrize("action,expect", [(None, (4, 3)), (4, (4, 6))])
def test_offboard_loss_failsafe_visible_in_heartbeat_and_statustext(action, expect):
    w = ready_world()
    if action is not None:  # configured over the parameter protocol, as a GCS would
        w.send(w.gcs.mav.param_set_encode(1, 1, b"COM_OBL_RC_ACT", action, M.MAV_PARAM_TYPE_INT32))
    w.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    w.landed, w.state = False, VehicleState(pos_ned=np.array([1.0, 2.0, -2.0]))
    w.send(setpoint_msg(w))
    w.command(M.MAV_CMD_DO_SET_MODE, 1, 6)
    mode, status = heartbeat_mode(w, 2.0, each=lambda w: w.send(setpoint_msg(w)))
    assert mode == (6, 0) and status == M.MAV_STATE_ACTIVE
    w.texts()
    mode, status = heartbeat_mode(w, 2.5)  # the stream stopped
    assert mode == expect and status == M.MAV_STATE_CRITICAL
    said = w.texts()
    assert "Failsafe: offboard setpoints lost" in said


def test_params_list_read_set_round_trip():
    w = ready_world()
    w.send(w.gcs.mav.param_request_list_encode(1, 1))
    values = [m for m in w.pump() if m.get_type() == "PARAM_VALUE"]
    assert len(values) == len(w.params) == values[0].param_count
    assert sorted(v.param_index for v in values) == list(range(len(w.params)))
    by_name = {v.param_id: v for v in values}
    assert by_name["COM_OF_LOSS_T"].param_value == pytest.approx(1.0)
    assert by_name["COM_OBL_RC_ACT"].param_type == M.MAV_PARAM_TYPE_INT32
    w.send(w.gcs.mav.param_set_encode(1, 1, b"COM_OF_LOSS_T", 2.5, M.MAV_PARAM_TYPE_REAL32))
    echo = w.last("PARAM_VALUE", w.pump())
    assert (echo.param_id, echo.param_value) == ("COM_OF_LOSS_T", pytest.approx(2.5))
    w.send(w.gcs.mav.param_request_read_encode(1, 1, b"COM_OF_LOSS_T", -1))
    assert w.last("PARAM_VALUE", w.pump()).param_value == pytest.approx(2.5)
    w.send(w.gcs.mav.param_request_read_encode(1, 1, b"", echo.param_index))
    assert w.last("PARAM_VALUE", w.pump()).param_id == "COM_OF_LOSS_T"
    assert w.params.get("COM_OF_LOSS_T") == pytest.approx(2.5)
    w.inbox.clear()
    w.send(w.gcs.mav.param_set_encode(1, 1, b"COM_OF_LOSS_T", 99.0, M.MAV_PARAM_TYPE_REAL32))
    echo = w.last("PARAM_VALUE", w.pump())
    assert echo.param_value == pytest.approx(2.5)  # refused: the value in force is echoed
    assert "outside" in w.texts()


def test_mission_list_timesync_and_ping():
    w = ready_world()
    w.send(w.gcs.mav.mission_request_list_encode(1, 1, 0))
    assert w.last("MISSION_COUNT", w.pump()).count == 0
    w.send(w.gcs.mav.timesync_encode(0, 123456789))
    ts = w.last("TIMESYNC", w.pump())
    assert ts.ts1 == 123456789 and ts.tc1 == int(w.now * 1e9)
    w.send(w.gcs.mav.timesync_encode(5, 6))  # a reply, not a request: no answer
    assert not [m for m in w.pump() if m.get_type() == "TIMESYNC"]
    w.send(w.gcs.mav.ping_encode(42, 7, 0, 0))
    p = w.last("PING", w.pump())
    assert (p.time_usec, p.seq, p.target_system, p.target_component) == (42, 7, 255, 190)


def test_request_message_acks_then_sends_it():
    w = ready_world()
    w.send(w.gcs.mav.command_long_encode(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0,
                                         M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0))
    got = [m.get_type() for m in w.pump()]
    assert got.index("COMMAND_ACK") < got.index("AUTOPILOT_VERSION")
    av = w.last("AUTOPILOT_VERSION")
    for cap in (M.MAV_PROTOCOL_CAPABILITY_MAVLINK2, M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT,
                M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED,
                M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET,
                M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT):
        assert av.capabilities & cap
    w.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    w.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION)
    home = w.last("HOME_POSITION")
    assert (home.x, home.y, home.z) == (1.0, 2.0, 0.0)
    (ack,) = w.command(M.MAV_CMD_REQUEST_MESSAGE, 4242)
    assert ack.result == M.MAV_RESULT_DENIED


def test_long_statustext_is_chunked_and_reassembles():
    w = World()
    text = "Offboard refused: " + "x" * 90 + " end"
    w.ep.say(6, text)
    chunks = [m for m in w.pump() if m.get_type() == "STATUSTEXT"]
    assert len(chunks) == 3 and len({c.id for c in chunks}) == 1 and chunks[0].id != 0
    assert [c.chunk_seq for c in chunks] == [0, 1, 2]
    assert "".join(c.text for c in chunks) == text


def test_signing_accepts_signed_and_drops_and_counts_the_rest():
    signing = SigningSetup(KEY, UNIX0)
    w = ready_world(signing=signing, gcs_key=KEY)
    assert w.gcs.mav.signing.goodsig_count > 0  # the vehicle's telemetry is signed
    frame = w.gcs.pack(w.gcs.mav.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
    w.ep.receive_datagram(frame, PEER, w.now, w.state)
    assert w.ap.armed and w.last("COMMAND_ACK", w.pump()).result == M.MAV_RESULT_ACCEPTED
    w.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0)
    assert not w.ap.armed
    w.ep.receive_datagram(frame, PEER, w.now, w.state)  # replay of the arm command
    plain = MavlinkCodec(255, 190)
    w.ep.receive_datagram(plain.pack(plain.mav.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0,
                                                                   0, 0, 0)), PEER, w.now, w.state)
    forger = MavlinkCodec(255, 190)
    forger.setup_signing(bytes(32), UNIX0 + 5)
    forged = forger.pack(forger.mav.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
    w.ep.receive_datagram(forged, PEER, w.now, w.state)
    assert not w.ap.armed and not [m for m in w.pump() if m.get_type() == "COMMAND_ACK"]
    assert w.ep.dropped[DropReason.REPLAYED] == 1
    assert w.ep.dropped[DropReason.UNSIGNED] == 1
    assert w.ep.dropped[DropReason.BAD_SIGNATURE] == 1


def test_home_position_is_announced_when_armed():
    w = ready_world()
    w.inbox.clear()
    w.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    w.run(2.0)
    homes = [m for m in w.inbox if m.get_type() == "HOME_POSITION"]
    assert len(homes) == 1  # once, when home is set; later on request
    assert (homes[0].x, homes[0].y, homes[0].z) == (1.0, 2.0, 0.0)


def simulator_gcs():
    from common.world import load_world
    from sitl.simulator import Simulator

    return load_world("lwall_cage"), Simulator


def test_a_vehicle_starting_inside_an_obstacle_refuses_to_arm():
    world, Simulator = simulator_gcs()
    inside = np.array([6.2, 3.0, 0.0])  # in the long leg of the L wall, on the floor
    sim = Simulator(world, start_ned=inside, mocap=None)
    gcs = MavlinkCodec(255, 190)
    sim.advance(2.0)
    sim.receive_mavlink(gcs.pack(gcs.mav.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0,
                                                             0)), PEER)
    got = [m for d, _ in sim.mavlink_datagrams() for m in gcs.parse(d)]
    ack = [m for m in got if m.get_type() == "COMMAND_ACK"][0]
    assert ack.result == M.MAV_RESULT_TEMPORARILY_REJECTED and not sim.autopilot.armed
    assert "Arming denied: vehicle starts inside obstacle 'long_leg'" in joined_texts(got)


def test_simulated_link_faults_delay_and_drop_datagrams():
    from sitl.faults import FaultConfig

    world, Simulator = simulator_gcs()
    lossy = Simulator(world, mocap=None, link_faults=FaultConfig(loss=1.0))
    lossy.add_mavlink_peer(PEER)
    lossy.advance(1.0)
    assert lossy.mavlink_datagrams() == []
    slow = Simulator(world, mocap=None, link_faults=FaultConfig(latency_s=0.2))
    slow.add_mavlink_peer(PEER)
    slow.advance(0.1)
    assert slow.mavlink_datagrams() == []  # the t = 0 burst is still on its way
    slow.advance(0.3)
    assert [m.get_type() for d, _ in slow.mavlink_datagrams()
            for m in MavlinkCodec(255, 190).parse(d)].count("HEARTBEAT") == 1


def test_hover_thrust_parameter_reaches_the_controller():
    world, Simulator = simulator_gcs()
    sim = Simulator(world, mocap=None)
    assert sim.controller.hover_thrust == pytest.approx(sim.params.get("MPC_THR_HOVER"))
    gcs = MavlinkCodec(255, 190)
    sim.receive_mavlink(gcs.pack(gcs.mav.param_set_encode(1, 1, b"MPC_THR_HOVER", 0.42,
                                                          M.MAV_PARAM_TYPE_REAL32)), PEER)
    assert sim.controller.hover_thrust == pytest.approx(0.42)


def test_message_intervals_are_kept_per_link():
    """As PX4 keeps one stream configuration per MAVLink instance: a ground station that
    turns ODOMETRY off and slows ATTITUDE leaves the companion computer's streams as they
    were, and GET_MESSAGE_INTERVAL answers each link with its own interval."""
    w = ready_world()
    companion_peer = ("companion", ("127.0.0.1", 14540))
    companion = MavlinkCodec(1, 191)
    got = {PEER: [], companion_peer: []}

    def pump():
        for data, peer in w.ep.datagrams_to_send(w.now, w.state):
            got[peer] += (w.gcs if peer == PEER else companion).parse(data)

    w.pump = lambda: pump() or []  # both links' traffic, by peer
    ping = companion.mav.heartbeat_encode(M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID,
                                          0, 0, 0)
    w.ep.receive_datagram(companion.pack(ping), companion_peer, w.now, w.state)  # link learned
    w.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ODOMETRY, -1)
    w.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 500_000)
    for k in got:
        got[k].clear()

    def keep_alive(world):  # the companion speaks once a second, so it is not forgotten
        if abs(world.now - round(world.now)) < 1e-9:
            world.ep.receive_datagram(companion.pack(ping), companion_peer, world.now,
                                      world.state)

    w.run(2.0, each=keep_alive)
    count = {k: {t: sum(m.get_type() == t for m in v) for t in ("ODOMETRY", "ATTITUDE")}
             for k, v in got.items()}
    assert count[PEER]["ODOMETRY"] == 0 and 3 <= count[PEER]["ATTITUDE"] <= 5  # 2 Hz
    assert 55 <= count[companion_peer]["ODOMETRY"] <= 62  # 30 Hz, untouched
    assert 55 <= count[companion_peer]["ATTITUDE"] <= 62
    w.ep.receive_datagram(companion.pack(companion.mav.command_long_encode(
        1, 1, M.MAV_CMD_GET_MESSAGE_INTERVAL, 0, M.MAVLINK_MSG_ID_ATTITUDE, 0, 0, 0, 0, 0, 0)),
        companion_peer, w.now, w.state)
    pump()
    (iv,) = [m for m in got[companion_peer] if m.get_type() == "MESSAGE_INTERVAL"]
    assert iv.interval_us == round(1e6 / 30)
