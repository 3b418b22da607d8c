"""The simulated Vicon Tracker: the vehicle's pose as UDP Object Stream datagrams.

Frames are captured at ``rate_hz`` (frame number = capture index, which keeps counting through
dropouts, as the Tracker's does), in the world's mocap room frame (protocol.world.MocapFrame),
with seeded Gaussian noise on position [m] and attitude (a small random rotation composed on the
true one, never Euler-angle noise), then delayed, jittered and dropped by a ``LinkFaults``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from protocol.vicon import ViconFrame, encode_frame, matrix_to_quat, pose_to_object, quat_to_matrix
from protocol.world import MocapFrame
from sitl.faults import FaultConfig, LinkFaults
from sitl.types import VehicleState


@dataclass(frozen=True)
class MocapConfig:
    rate_hz: float = 100.0
    object_name: str = "tacguide"
    pos_noise_m: float = 0.0005  # standard deviation per axis
    rot_noise_rad: float = 0.002  # standard deviation per axis of the error rotation
    faults: FaultConfig = FaultConfig(latency_s=0.005)

    def __post_init__(self):
        if not self.rate_hz > 0:
            raise ValueError(f"rate_hz: expected > 0, got {self.rate_hz}")


def _small_rotation(rotvec: np.ndarray) -> np.ndarray:
    """exp([rotvec]x) as a matrix (Rodrigues)."""
    angle = float(np.linalg.norm(rotvec))
    if angle < 1e-12:
        return np.eye(3)
    k = rotvec / angle
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * kx + (1 - math.cos(angle)) * kx @ kx


class MocapEmitter:
    def __init__(self, room: MocapFrame, config: MocapConfig = MocapConfig(), seed: int = 0):
        self.room = room
        self.config = config
        self._rng = np.random.default_rng(seed)
        self._faults = LinkFaults(config.faults, seed=seed + 1)
        self._period = 1.0 / config.rate_hz
        self._next_capture = 0.0
        self.frame_number = 0

    @property
    def dropped(self) -> int:
        return self._faults.dropped

    def capture_due(self, now: float) -> bool:
        return now >= self._next_capture

    def capture(self, state: VehicleState, now: float) -> None:
        """Take one frame of ``state`` at time ``now`` (call when ``capture_due``)."""
        c = self.config
        pos = state.pos_ned + self._rng.normal(0.0, c.pos_noise_m, 3) if c.pos_noise_m else \
            state.pos_ned
        q = state.q_wxyz
        if c.rot_noise_rad:
            q = matrix_to_quat(quat_to_matrix(q) @ _small_rotation(self._rng.normal(0, c.rot_noise_rad, 3)))
        frame = ViconFrame(self.frame_number & 0xFFFFFFFF,
                           (pose_to_object(c.object_name, pos, q, self.room),))
        self.frame_number += 1
        nxt = self._next_capture + self._period
        self._next_capture = nxt if nxt > now else now + self._period
        self._faults.push(encode_frame(frame), now)

    def datagrams_due(self, now: float) -> list[bytes]:
        return self._faults.pop_due(now)

    def next_timer(self) -> float:
        return min(self._next_capture, self._faults.next_time())
