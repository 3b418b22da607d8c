"""Seeded junk MAVLink datagrams by kind, for the SITL's port and the daemon's.

    gen = Junk(seed, to="vehicle" | "companion", kinds=KINDS)
    kind, data = gen.next()          one datagram and the kind it was made as

Kinds (each a receiver must survive and count; none is a well-formed order it should obey):
    random        random bytes, 1..300 long
    truncated     a valid frame cut short
    bad_crc       a valid frame with one payload or CRC byte changed
    bad_length    a valid frame whose length byte is wrong
    unknown_id    a well-formed v2 frame with a message id the dialect does not know
    nan_fields    a valid frame (the receiver's own peer's identity) with NaN / inf in fields:
                  setpoints to the vehicle, ODOMETRY to the companion
    absurd_mask   a setpoint with a type_mask / frame no autopilot takes (to the vehicle), an
                  ODOMETRY with an unsupported frame_id (to the companion)
    foreign       another system's (42) heartbeats, setpoints, ODOMETRY, COMMAND_ACKs
SPOOFS are the kinds that are well-formed frames carrying the receiver's peer's identity (refused
by their handlers, but from the right system and component). Valid frames of the receiver's own
peer with believable values are spoofing, which only signing
stops (tests/reliability/test_signing.py), so they are not here.
"""

from __future__ import annotations

import math
import random

from pymavlink.dialects.v20 import common as M

from protocol.mavlink import MavlinkCodec

KINDS = ("random", "truncated", "bad_crc", "bad_length", "unknown_id", "nan_fields",
         "absurd_mask", "foreign")
SPOOFS = ("nan_fields", "absurd_mask")
BAD = (math.nan, math.inf, -math.inf, 1e38, -1e38)


class Junk:
    def __init__(self, seed: int, to: str = "vehicle", kinds: tuple[str, ...] = KINDS):
        if to not in ("vehicle", "companion"):
            raise ValueError(f"to: expected 'vehicle' or 'companion', got {to!r}")
        self.kinds = kinds
        self.rng = random.Random(seed)
        self.to = to
        # the identity the receiver believes: the companion (1, 191) or the vehicle (1, 1)
        self.peer = MavlinkCodec(1, 191) if to == "vehicle" else MavlinkCodec(1, 1)
        self.other = MavlinkCodec(42, 1)
        self.sent = {k: 0 for k in KINDS}

    def _f(self) -> float:
        r = self.rng
        return r.choice(BAD) if r.random() < 0.5 else r.uniform(-100, 100)

    def _valid(self, codec: MavlinkCodec) -> bytes:
        """A well-formed frame of a message the receiver handles. The peer's are harmless even
        if a mutation of one passed the CRC by chance (2**-16): a setpoint for system 7, an
        ODOMETRY with a NaN position, an ack of no command; another system's are believable."""
        mav, r = codec.mav, self.rng
        ours = codec is self.peer
        pick = r.randrange(1, 4) if ours else r.randrange(4)
        if pick == 0:
            m = mav.heartbeat_encode(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, 0, 0, 0)
        elif pick == 1:
            m = mav.set_position_target_local_ned_encode(0, 7, 1, 1, 0x09F8, 1.0, 2.0, -1.0,
                                                         *[0.0] * 6, 0.0, 0.0)
        elif pick == 2:
            m = mav.odometry_encode(0, 1, 12, math.nan if ours else 0.0, 0.0, -1.0,
                                    [1.0, 0, 0, 0], *[0.0] * 6, [math.nan] + [0.0] * 20,
                                    [math.nan] + [0.0] * 20, 0, 0, 0)
        else:
            m = mav.command_ack_encode(0 if ours else M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0,
                                       1, 191)
        return codec.pack(m)

    def _nan(self) -> bytes:
        mav, f = self.peer.mav, self._f
        if self.to == "vehicle":
            if self.rng.random() < 0.5:
                m = mav.set_position_target_local_ned_encode(
                    0, 1, 1, 1, 0x0DF8 if self.rng.random() < 0.5 else 0x0000,
                    *[f() for _ in range(9)], f(), f())
                m.x = math.nan  # at least one controlled field is not finite
            else:
                m = mav.set_attitude_target_encode(0, 1, 1, 0, [f(), f(), f(), f()], f(), f(),
                                                   f(), math.nan)
        else:
            m = mav.odometry_encode(0, 1, 12, math.nan, f(), f(), [f(), f(), f(), f()],
                                    *[f() for _ in range(6)], [0.0] * 21, [0.0] * 21, 0, 0, 0)
        return self.peer.pack(m)

    def _absurd(self) -> bytes:
        mav, r = self.peer.mav, self.rng
        if self.to == "vehicle":
            frame = r.choice([0, 2, 3, 5, 6, 7, 9, 11, 12, 20, 200, 255])
            mask = r.choice([0x0FFF, 0xFFFF, 0x0200, 0x0200 | 0x09F8])
            if r.random() < 0.5:  # a frame PX4 does not take, any mask
                mask = r.randrange(65536)
            else:  # LOCAL_NED with every field ignored or a force setpoint
                frame = 1
            m = mav.set_position_target_local_ned_encode(0, 1, 1, frame, mask, 1.0, 2.0, -1.0,
                                                         *[0.0] * 6, 0.0, 0.0)
        else:
            m = mav.odometry_encode(0, r.choice([0, 2, 7, 8, 255]), 12, 0.0, 0.0, -1.0,
                                    [1.0, 0, 0, 0], *[0.0] * 6, [0.0] * 21, [0.0] * 21, 0, 0, 0)
        return self.peer.pack(m)

    def _unknown(self) -> bytes:
        r = self.rng
        n = r.randrange(0, 40)
        msg_id = r.choice([12345, 40000, 65535, 0xFFFFFF, 299])  # none in common.xml
        hdr = bytes([0xFD, n, 0, 0, r.randrange(256), self.peer.mav.srcSystem,
                     self.peer.mav.srcComponent]) + msg_id.to_bytes(3, "little")
        return hdr + r.randbytes(n) + r.randbytes(2)

    def next(self) -> tuple[str, bytes]:
        r = self.rng
        kind = r.choice(self.kinds)
        if kind == "random":
            data = r.randbytes(r.randrange(1, 300))
        elif kind == "truncated":
            frame = self._valid(self.peer)
            data = frame[:r.randrange(1, len(frame))]
        elif kind == "bad_crc":
            frame = bytearray(self._valid(self.peer))
            i = r.randrange(10, len(frame))
            frame[i] ^= 1 << r.randrange(8)
            data = bytes(frame)
        elif kind == "bad_length":
            frame = bytearray(self._valid(self.peer))
            frame[1] = (frame[1] + r.randrange(1, 255)) % 256
            data = bytes(frame)
        elif kind == "unknown_id":
            data = self._unknown()
        elif kind == "nan_fields":
            data = self._nan()
        elif kind == "absurd_mask":
            data = self._absurd()
        else:
            data = self._valid(self.other)
        self.sent[kind] += 1
        return kind, data
