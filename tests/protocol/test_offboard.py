"""The companion's OFFBOARD session against hand-made vehicle messages: it streams before it
asks, resends, believes only the heartbeat, and reports every change with a reason."""

import numpy as np
from pymavlink.dialects.v20 import common as M

from protocol.mavlink import MavlinkCodec
from protocol.offboard import OffboardPhase, OffboardSession

VEHICLE, OTHER, US = MavlinkCodec(1, 1), MavlinkCodec(2, 1), MavlinkCodec(1, 191)
HOLD, OFFBOARD = (4 << 16) | (3 << 24), 6 << 16


def heard(codec, msg):
    return codec.parse(codec.pack(msg))[0]  # through the wire: source ids set


def heartbeat(custom_mode, armed=True, codec=VEHICLE):
    base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (M.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
    return heard(codec, codec.mav.heartbeat_encode(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4,
                                                   base, custom_mode, 4))  # fmt: skip


def ack(result):
    return heard(VEHICLE, VEHICLE.mav.command_ack_encode(M.MAV_CMD_DO_SET_MODE, result))


def requests(msgs):
    return [m for m in msgs if m.get_type() == "COMMAND_LONG"]


def session():
    s = OffboardSession(US.mav)
    s.receive(heartbeat(HOLD), 0.0)
    assert s.phase is OffboardPhase.STREAMING and s.armed
    return s


def test_streams_first_then_asks_and_believes_the_heartbeat():
    s = session()
    s.streamed(0.0)
    assert not requests(s.poll(0.0))  # one setpoint is not a stream yet
    s.streamed(0.1)
    (req,) = requests(s.poll(0.1))
    assert (req.command, req.param1, req.param2) == (M.MAV_CMD_DO_SET_MODE, 1, 6)
    assert s.phase is OffboardPhase.REQUESTING
    s.receive(ack(M.MAV_RESULT_ACCEPTED), 0.15)
    assert s.phase is OffboardPhase.REQUESTING  # an ack is not the mode
    assert not requests(s.poll(0.7))  # acked: no resend
    s.receive(heartbeat(OFFBOARD), 1.0)
    assert s.phase is OffboardPhase.ACTIVE
    assert [e.phase for e in s.events] == [OffboardPhase.STREAMING, OffboardPhase.REQUESTING,
                                           OffboardPhase.ACTIVE]  # fmt: skip


def test_unanswered_requests_are_resent_then_given_up():
    s = session()
    s.streamed(0.0), s.streamed(0.1)
    sent = []
    for k in range(40):
        if k % 10 == 0:
            s.receive(heartbeat(HOLD), 0.1 + 0.1 * k)  # the vehicle is there, just not answering
        sent += requests(s.poll(0.1 + 0.1 * k))
    assert len(sent) == 4 and [m.confirmation for m in sent] == [0, 1, 2, 3]
    assert s.phase is OffboardPhase.REFUSED and "no COMMAND_ACK to 4" in s.events[-1].reason


def test_a_refusal_carries_the_vehicles_reason():
    s = session()
    s.streamed(0.0), s.streamed(0.1), s.poll(0.1)
    s.receive(heard(VEHICLE, VEHICLE.mav.statustext_encode(
        M.MAV_SEVERITY_WARNING, b"OFFBOARD rejected: no setpoint in 1.0 s")), 0.12)  # fmt: skip
    s.receive(ack(M.MAV_RESULT_TEMPORARILY_REJECTED), 0.13)
    assert s.phase is OffboardPhase.REFUSED
    assert "no setpoint in 1.0 s" in s.events[-1].reason


def test_an_ack_without_the_mode_times_out():
    s = session()
    s.streamed(0.0), s.streamed(0.1), s.poll(0.1)
    s.receive(ack(M.MAV_RESULT_ACCEPTED), 0.2)
    for k in range(60):
        s.receive(heartbeat(HOLD), 0.2 + 0.1 * k) if k % 10 == 0 else None
        s.poll(0.2 + 0.1 * k)
    assert s.phase is OffboardPhase.REFUSED and "no heartbeat showed OFFBOARD" in \
        s.events[-1].reason  # fmt: skip


def test_leaving_offboard_is_reported_and_not_undone_by_itself():
    s = session()
    s.streamed(0.0), s.streamed(0.1), s.poll(0.1)
    s.receive(heartbeat(OFFBOARD), 0.5)
    s.receive(heartbeat(HOLD), 1.5)  # the pilot switched to Hold (or a failsafe did)
    assert s.phase is OffboardPhase.LEFT and "HOLD" in s.events[-1].reason
    s.streamed(1.6)
    assert not requests(s.poll(1.6))
    s.request_again(2.0)
    assert requests(s.poll(2.0)) and s.phase is OffboardPhase.REQUESTING


def test_silence_is_lost_and_a_heartbeat_brings_it_back():
    s = session()
    s.poll(1.0)
    s.poll(3.5)
    assert s.phase is OffboardPhase.LOST and "no heartbeat for 3.5 s" in s.events[-1].reason
    s.receive(heartbeat(OFFBOARD), 4.0)
    assert s.phase is OffboardPhase.ACTIVE


def test_other_systems_are_ignored_and_we_heartbeat_at_1_hz():
    s = OffboardSession(US.mav)
    s.receive(heartbeat(OFFBOARD, codec=OTHER), 0.0)
    assert s.phase is OffboardPhase.NO_VEHICLE
    beats = [m for t in np.arange(0.0, 3.0, 0.1) for m in s.poll(float(t))
             if m.get_type() == "HEARTBEAT"]  # fmt: skip
    assert len(beats) == 3 and beats[0].type == M.MAV_TYPE_ONBOARD_CONTROLLER
