"""Where the companion's pose comes from: one class per source, one registry (sans-I/O).

A pose source takes the vehicle's MAVLink messages (``on_mavlink``) and motion-capture
datagrams (``on_mocap``) with our clock's ``now`` and answers ``latest(now)``: the newest
``Pose``, stamped on our clock, or None. Adding a source is one class here and one entry in
``POSE_SOURCES``.

    odometry   ODOMETRY (331) from the vehicle (frames checked by protocol/odometry.py); a
               vehicle without it gives LOCAL_POSITION_NED + ATTITUDE_QUATERNION, used when no
               ODOMETRY came for ``fallback_after`` s. Stamped with the vehicle's clock, turned
               into ours through TIMESYNC (protocol/timesync.py); before the first sync, the
               arrival time (an age of zero, said in ``Pose.synced``).
    vicon      the Vicon Tracker UDP Object Stream (protocol/vicon.py) through the Kalman filter
               of guidance/estimation.py. Stamped with the capture time: frame number / rate on
               the Tracker's clock, put on ours by the smallest arrival delay seen (the least
               delayed frame sets the offset) plus the configured ``latency``. The fused pose is
               forwarded to the autopilot as external-vision ODOMETRY (frame LOCAL_FRD, child
               BODY_FRD, estimator VISION: PX4 routes MOCAP-typed ODOMETRY to
               vehicle_mocap_odometry, which EKF2 does not fuse).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np
from pymavlink.dialects.v20 import common as M

from common.rotations import quat_to_matrix
from common.world import MocapFrame
from guidance.estimation import EstimatorSettings, PoseEstimator
from protocol.odometry import OdometryError, decode_odometry
from protocol.timesync import TimeSync
from protocol.vicon import ViconError, decode_frame, object_to_pose


@dataclass(frozen=True)
class Pose:
    """time s on our clock (when the pose was true); pos_ned m; q_wxyz body FRD -> NED;
    vel_ned m/s; omega_frd rad/s (zeros where the source does not measure rates)."""

    time: float
    pos_ned: np.ndarray
    q_wxyz: np.ndarray
    vel_ned: np.ndarray
    omega_frd: np.ndarray
    source: str
    synced: bool = True  # False: stamped at arrival (no clock offset known yet)


_VALUES = re.compile(r"\[[^\]]*\]|[-+]?(\d+\.?\d*|\.\d+)(e[-+]?\d+)?|\b(nan|inf)\b")


def refusal_kind(text: str) -> str:
    """A refusal's message without its values ("q has norm #, expected # (within # %)"): the
    ``refused`` counters are keyed by kind, so junk with a new value every frame cannot grow
    them without bound."""
    return _VALUES.sub("#", text)


def _vehicle_time(clock: TimeSync, t_vehicle: float, now: float) -> tuple[float, bool]:
    local = clock.to_local(t_vehicle)
    if local is None:
        return now, False
    return min(local, now), True  # a pose from the future is a clock error: age 0


@dataclass
class OdometryPose:
    name = "odometry"
    target: tuple[int, int] = (1, 1)
    fallback_after: float = 0.5  # s without ODOMETRY before LOCAL_POSITION_NED is used
    refused: dict[str, int] = field(default_factory=dict)
    _pose: Pose | None = None
    _odometry_at: float = float("-inf")
    _attitude: object = None  # the latest ATTITUDE_QUATERNION

    def on_mavlink(self, msg, now: float, clock: TimeSync) -> None:
        if (msg.get_srcSystem(), msg.get_srcComponent()) != self.target:
            return
        kind = msg.get_type()
        if kind == "ODOMETRY":
            try:
                odo = decode_odometry(msg)
            except OdometryError as exc:
                kind = refusal_kind(str(exc))
                self.refused[kind] = self.refused.get(kind, 0) + 1
                return
            t, synced = _vehicle_time(clock, odo.time_s, now)
            omega = np.nan_to_num(odo.omega_frd)  # unmeasured rates: the stack takes its own
            self._pose = Pose(t, odo.pos_ned, odo.q_wxyz, odo.vel_ned, omega, self.name, synced)
            self._odometry_at = now
        elif kind == "ATTITUDE_QUATERNION":
            self._attitude = msg
        elif kind == "LOCAL_POSITION_NED" and now - self._odometry_at > self.fallback_after:
            a = self._attitude
            if a is None:
                return
            pos = np.array([msg.x, msg.y, msg.z], float)
            vel = np.array([msg.vx, msg.vy, msg.vz], float)
            q = np.array([a.q1, a.q2, a.q3, a.q4], float)
            w = np.array([a.rollspeed, a.pitchspeed, a.yawspeed], float)
            n = float(np.linalg.norm(q)) if np.all(np.isfinite(q)) else 0.0
            if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(vel)) and
                    np.all(np.isfinite(w)) and abs(n - 1.0) < 0.01):  # fmt: skip
                self.refused["local_position"] = self.refused.get("local_position", 0) + 1
                return
            t, synced = _vehicle_time(clock, msg.time_boot_ms * 1e-3, now)
            self._pose = Pose(t, pos, q / n, vel, w, self.name, synced)

    def on_mocap(self, data: bytes, now: float) -> None:
        return None

    def latest(self, now: float) -> Pose | None:
        return self._pose

    def forward(self, mav, now: float) -> list:
        return []


@dataclass
class ViconPose:
    name = "vicon"
    object_name: str = "tacguide"
    room: MocapFrame = field(default_factory=MocapFrame)
    rate_hz: float = 100.0
    latency: float = 0.005  # s: the least delayed frame's capture-to-arrival time
    estimator: PoseEstimator = field(default_factory=lambda: PoseEstimator(EstimatorSettings()))
    forward_ev: bool = True
    refused: dict[str, int] = field(default_factory=dict)
    _offset: float = float("inf")  # arrival - frame time, smallest seen
    _fused: list = field(default_factory=list)  # capture times (our clock) not yet forwarded

    def on_mavlink(self, msg, now: float, clock: TimeSync) -> None:
        return None

    def _refuse(self, why: str) -> None:
        self.refused[why] = self.refused.get(why, 0) + 1

    def on_mocap(self, data: bytes, now: float) -> None:
        try:
            frame = decode_frame(data)
        except ViconError:
            self._refuse("malformed")
            return
        obj = next((o for o in frame.objects if o.name == self.object_name), None)
        if obj is None:
            self._refuse("object_not_in_frame")
            return
        t_frame = frame.frame_number / self.rate_hz
        self._offset = min(self._offset, now - t_frame)
        if now - t_frame - self._offset > 1.0:  # the Tracker restarted its frame count
            self._offset = now - t_frame
        t = t_frame + self._offset - self.latency
        try:
            pos, q = object_to_pose(obj, self.room)
        except (ValueError, FloatingPointError):
            self._refuse("invalid_pose")
            return
        outcome = self.estimator.update(t, pos, q)
        if outcome.value in ("accepted", "first"):
            self._fused.append(t)
        else:
            self._refuse(outcome.value)

    def latest(self, now: float) -> Pose | None:
        est = self.estimator.estimate(now)
        if est is None:
            return None
        return Pose(est.time, est.pos_ned, est.q_wxyz, est.vel_ned, np.zeros(3), self.name)

    def forward(self, mav, now: float) -> list:
        """External-vision ODOMETRY for the autopilot, one per fused frame since the last call
        (the mocap rate), stamped with the capture time on our clock in microseconds."""
        fused, self._fused = self._fused, []
        est = self.estimator.estimate(now) if fused and self.forward_ev else None
        if est is None:
            return []
        vel_frd = quat_to_matrix(est.q_wxyz).T @ est.vel_ned
        nan_cov = [float("nan")] + [0.0] * 20
        return [mav.odometry_encode(  # the newest: called after each frame, so at the mocap rate
            int(max(fused[-1], 0.0) * 1e6), M.MAV_FRAME_LOCAL_FRD, M.MAV_FRAME_BODY_FRD,
            *(float(v) for v in est.pos_ned), [float(v) for v in est.q_wxyz],
            *(float(v) for v in vel_frd), float("nan"), float("nan"), float("nan"),
            nan_cov, nan_cov, 0, M.MAV_ESTIMATOR_TYPE_VISION, 100)]


POSE_SOURCES = {cls.name: cls for cls in (OdometryPose, ViconPose)}
PoseSource = OdometryPose | ViconPose
