"""The simulated Vicon Tracker: the vehicle's pose as UDP Object Stream datagrams.

Frames are captured at ``rate_hz`` (frame number = capture index, which keeps counting through
dropouts, as the Tracker's does), in the world's mocap room frame (common.world.MocapFrame),
with seeded Gaussian noise on position [m] and attitude (a small random rotation composed on the
true one, never Euler-angle noise), then delayed, jittered and dropped by a ``LinkFaults``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from common.validate import check_fields
from common.world import MocapFrame
from protocol.vicon import ViconFrame, encode_frame, pose_to_object
from sitl.faults import FaultConfig, LinkFaults
from sitl.types import VehicleState

NOISE_BLOCK = 1024  # frames of noise drawn at once


@dataclass(frozen=True)
class MocapConfig:
    rate_hz: float = 100.0
    object_name: str = "tacguide"
    pos_noise_m: float = 0.0005  # standard deviation per axis
    rot_noise_rad: float = 0.002  # standard deviation per axis of the error rotation
    faults: FaultConfig = FaultConfig(latency_s=0.005)

    def __post_init__(self):
        check_fields(self, ValueError, positive=("rate_hz",))


def _perturb(q_wxyz: np.ndarray, rotvec: np.ndarray) -> np.ndarray:
    """q composed with the rotation exp(rotvec) in the body frame: q (x) [cos(a/2), sin(a/2) k]."""
    angle = math.sqrt(rotvec[0] ** 2 + rotvec[1] ** 2 + rotvec[2] ** 2)
    if angle < 1e-12:
        return q_wxyz
    c, s = math.cos(0.5 * angle), math.sin(0.5 * angle) / angle
    bw, bx, by, bz = c, s * rotvec[0], s * rotvec[1], s * rotvec[2]
    aw, ax, ay, az = q_wxyz
    return np.array([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw])


class MocapEmitter:
    def __init__(self, room: MocapFrame, config: MocapConfig = MocapConfig(), seed: int = 0):
        self.room = room
        self.config = config
        self._rng = np.random.default_rng(seed)
        self._faults = LinkFaults(config.faults, seed=seed + 1)
        self._period = 1.0 / config.rate_hz
        self._next_capture = 0.0
        self._t0, self._captures = 0.0, 0
        self._noise = np.empty((0, 6))
        self._noise_used = 0
        self.frame_number = 0

    @property
    def dropped(self) -> int:
        return self._faults.dropped

    def capture_due(self, now: float) -> bool:
        return now >= self._next_capture - 1e-9  # a physics step that lands on the instant

    def capture(self, state: VehicleState, now: float) -> None:
        """Take one frame of ``state`` at time ``now`` (call when ``capture_due``)."""
        c = self.config
        if self._noise_used == len(self._noise):  # draw noise in blocks: cheaper per frame
            self._noise = self._rng.standard_normal((NOISE_BLOCK, 6))
            self._noise_used = 0
        n = self._noise[self._noise_used]
        self._noise_used += 1
        pos = state.pos_ned + c.pos_noise_m * n[:3] if c.pos_noise_m else state.pos_ned
        q = _perturb(state.q_wxyz, c.rot_noise_rad * n[3:]) if c.rot_noise_rad else state.q_wxyz
        frame = ViconFrame(self.frame_number & 0xFFFFFFFF,
                           (pose_to_object(c.object_name, pos, q, self.room),))
        self.frame_number += 1
        self._captures += 1
        nxt = self._t0 + self._captures * self._period  # no accumulated rounding
        if nxt <= now:  # fell behind (a coarse caller): restart the grid from here
            self._t0, self._captures, nxt = now, 1, now + self._period
        self._next_capture = nxt
        self._faults.push(encode_frame(frame), now)

    def datagrams_due(self, now: float) -> list[bytes]:
        return self._faults.pop_due(now)

    def next_timer(self) -> float:
        return min(self._next_capture, self._faults.next_time())
