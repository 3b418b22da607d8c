"""A udpin link's reply address (service/daemon/runner.py): the vehicle's first address holds;
only its HEARTBEAT from a new address after LINK_SILENT_S of silence moves it."""

from protocol.mavlink import MavlinkCodec
from service.daemon.runner import LINK_SILENT_S, _reply_address

VEHICLE = MavlinkCodec(1, 1)
A, B = ("127.0.0.1", 14540), ("127.0.0.1", 40000)


def heard(msg):
    return VEHICLE.parse(VEHICLE.pack(msg))


BEAT = heard(VEHICLE.mav.heartbeat_encode(2, 12, 0, 0, 4))
POSE = heard(VEHICLE.mav.local_position_ned_encode(0, 0, 0, -1, 0, 0, 0))


def test_the_first_address_holds_against_frames_from_elsewhere():
    remote, t = _reply_address(None, -1e9, A, POSE, (1, 1), 0.0)
    assert remote == A
    for now in (0.1, 1.0, 2.9):  # spoofs while the vehicle speaks: even a heartbeat
        remote, t = _reply_address(remote, t, B, BEAT, (1, 1), now)
        assert remote == A
        remote, t = _reply_address(remote, t, A, POSE, (1, 1), now + 0.01)


def test_a_heartbeat_from_a_new_address_after_silence_moves_it():
    remote, t = _reply_address(None, -1e9, A, BEAT, (1, 1), 0.0)
    remote, t = _reply_address(remote, t, B, POSE, (1, 1), LINK_SILENT_S + 1.0)
    assert remote == A  # not a heartbeat: no
    remote, t = _reply_address(remote, t, B, BEAT, (1, 1), LINK_SILENT_S + 1.0)
    assert remote == B and t == LINK_SILENT_S + 1.0
    codec2 = MavlinkCodec(2, 1)  # packed by another system's codec: its ids on the frame
    other = codec2.parse(codec2.pack(codec2.mav.heartbeat_encode(2, 12, 0, 0, 4)))
    assert _reply_address(B, 0.0, A, other, (1, 1), 100.0)[0] == B  # another system: never
