"""Which messages the vehicle streams, at which rates, and how each is built.

Spec: shared/reference/px4-mavlink.md "Telemetry the vehicle sends".
    HEARTBEAT, SYS_STATUS, EXTENDED_SYS_STATE 1 Hz; ATTITUDE, ATTITUDE_QUATERNION,
    LOCAL_POSITION_NED, ODOMETRY (frame LOCAL_NED, child BODY_FRD) at SIM_TEL_RATE (20-50 Hz);
    BATTERY_STATUS 0.5 Hz; HOME_POSITION and AUTOPILOT_VERSION on request.
    MAV_CMD_SET_MESSAGE_INTERVAL (511): p1 message id, p2 interval [us], -1 off, 0 default.
Each link has its own schedule (sitl.endpoint), as PX4 keeps one per MAVLink instance: the
command sets the intervals of the link it arrived on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from common.rotations import euler_zyx, quat_to_matrix
from protocol.px4_modes import FlightMode, SystemStatus, base_mode
from sitl.types import VehicleState

M = mavlink2
FAST = (M.MAVLINK_MSG_ID_ATTITUDE, M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
        M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, M.MAVLINK_MSG_ID_ODOMETRY)
SLOW_HZ = {M.MAVLINK_MSG_ID_HEARTBEAT: 1.0, M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
           M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0, M.MAVLINK_MSG_ID_BATTERY_STATUS: 0.5}
ON_REQUEST = (M.MAVLINK_MSG_ID_HOME_POSITION, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
STREAMABLE = (*SLOW_HZ, *FAST, *ON_REQUEST)

CAPABILITIES = (M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
                | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT)
SENSORS = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
           | M.MAV_SYS_STATUS_SENSOR_VISION_POSITION
           | M.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
           | M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
           | M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
           | M.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS)
FLIGHT_SW_VERSION = (0 << 24) | (1 << 16) | (0 << 8) | 0  # 0.1.0, FIRMWARE_VERSION_TYPE_DEV
_UNKNOWN_COVARIANCE = [math.nan] + [0.0] * 20  # NaN in [0]: covariance unknown
BATTERY_ENDURANCE_S = 900.0  # a guessed 15-minute flight battery, drained while armed


class TelemetrySchedule:
    """Per message id: the interval [s] (None: off) and the next time it is due."""

    def __init__(self, fast_rate_hz: float, start: float = 0.0):
        self._default = self._defaults(fast_rate_hz)
        self.interval: dict[int, float | None] = dict(self._default)
        self._next: dict[int, float] = {mid: float(start) for mid in self.interval}
        self._earliest = float(start)

    @staticmethod
    def _defaults(fast_rate_hz: float) -> dict[int, float | None]:
        return {**{m: 1.0 / v for m, v in SLOW_HZ.items()},
                **{m: 1.0 / fast_rate_hz for m in FAST}, **{m: None for m in ON_REQUEST}}

    def set_fast_rate(self, hz: float) -> None:
        """The default rate of the fast messages (SIM_TEL_RATE); explicit intervals stay."""
        old, self._default = self._default, self._defaults(hz)
        for mid in FAST:
            if self.interval[mid] == old[mid]:
                self.interval[mid] = self._default[mid]
        self._earliest = self._recompute()

    def set_message_interval(self, msg_id: int, interval_us: float, now: float) -> str | None:
        """MAV_CMD_SET_MESSAGE_INTERVAL; None on success, else why it was refused."""
        if msg_id not in self.interval:
            return f"message id {msg_id} is not streamed by this vehicle"
        if interval_us == -1:
            self.interval[msg_id] = None
        elif interval_us == 0:
            self.interval[msg_id] = self._default[msg_id]
        elif interval_us > 0 and math.isfinite(interval_us):
            self.interval[msg_id] = max(float(interval_us) * 1e-6, 1e-3)  # at most 1 kHz
        else:
            return f"interval {interval_us} us invalid (-1 off, 0 default, > 0 us)"
        self._next[msg_id] = now
        self._earliest = self._recompute()
        return None

    def interval_us(self, msg_id: int) -> int:
        """For MESSAGE_INTERVAL: -1 off, else microseconds (0 if unknown)."""
        if msg_id not in self.interval:
            return 0
        iv = self.interval[msg_id]
        return -1 if iv is None else int(round(iv * 1e6))

    def due(self, now: float) -> list[int]:
        if now < self._earliest:
            return []
        out = []
        for mid, iv in self.interval.items():
            if iv is not None and now >= self._next[mid]:
                out.append(mid)
                nxt = self._next[mid] + iv
                self._next[mid] = nxt if nxt > now else now + iv  # never burst to catch up
        self._earliest = self._recompute()
        return out

    def _recompute(self) -> float:
        times = [self._next[m] for m, iv in self.interval.items() if iv is not None]
        return min(times) if times else math.inf

    def next_time(self) -> float:
        return self._earliest


@dataclass
class VehicleView:
    """What the telemetry reports, gathered once per send."""

    now: float  # s since boot
    state: VehicleState
    armed: bool
    mode: FlightMode
    status: SystemStatus
    landed: bool
    armable: bool
    home_ned: np.ndarray | None
    armed_time: float  # s spent armed (battery model)


def build(mav, msg_id: int, v: VehicleView):
    """The message ``msg_id`` describing ``v`` (None if the id is not one we build)."""
    ms = int(v.now * 1000) & 0xFFFFFFFF
    s = v.state
    if msg_id == M.MAVLINK_MSG_ID_HEARTBEAT:
        return mav.heartbeat_encode(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, base_mode(v.armed),
                                    v.mode.custom_mode, int(v.status), 3)
    if msg_id == M.MAVLINK_MSG_ID_SYS_STATUS:
        present = SENSORS | M.MAV_SYS_STATUS_PREARM_CHECK
        health = SENSORS | (M.MAV_SYS_STATUS_PREARM_CHECK if v.armable else 0)
        return mav.sys_status_encode(present, present, health, 0, _battery_mv(v), -1,
                                     _battery_pct(v), 0, 0, 0, 0, 0, 0)
    if msg_id == M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
        return mav.extended_sys_state_encode(M.MAV_VTOL_STATE_UNDEFINED, _landed_state(v))
    if msg_id == M.MAVLINK_MSG_ID_BATTERY_STATUS:
        cells = [_battery_mv(v) // 4] * 4 + [65535] * 6
        return mav.battery_status_encode(0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO,
                                         32767, cells, -1, -1, -1, _battery_pct(v))
    if msg_id == M.MAVLINK_MSG_ID_ATTITUDE:
        r, p, y = euler_zyx(s.q_wxyz)
        return mav.attitude_encode(ms, r, p, y, *(float(w) for w in s.omega_frd))
    if msg_id == M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION:
        return mav.attitude_quaternion_encode(ms, *(float(q) for q in s.q_wxyz),
                                              *(float(w) for w in s.omega_frd))
    if msg_id == M.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
        return mav.local_position_ned_encode(ms, *(float(c) for c in s.pos_ned),
                                             *(float(c) for c in s.vel_ned))
    if msg_id == M.MAVLINK_MSG_ID_ODOMETRY:
        vel_frd = quat_to_matrix(s.q_wxyz).T @ s.vel_ned
        cov = _UNKNOWN_COVARIANCE
        return mav.odometry_encode(int(v.now * 1e6), M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_BODY_FRD,
                                   *(float(c) for c in s.pos_ned), [float(q) for q in s.q_wxyz],
                                   *(float(c) for c in vel_frd), *(float(w) for w in s.omega_frd),
                                   cov, cov, 0, M.MAV_ESTIMATOR_TYPE_AUTOPILOT, 100)
    if msg_id == M.MAVLINK_MSG_ID_HOME_POSITION:
        home = v.home_ned if v.home_ned is not None else s.pos_ned
        return mav.home_position_encode(0, 0, 0, *(float(c) for c in home), [1.0, 0.0, 0.0, 0.0],
                                        0.0, 0.0, 0.0, int(v.now * 1e6))
    if msg_id == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
        return mav.autopilot_version_encode(CAPABILITIES, FLIGHT_SW_VERSION, 0, 0, 0, [0] * 8,
                                            [0] * 8, [0] * 8, 0, 0, 1)
    return None


def _landed_state(v: VehicleView) -> int:
    if v.landed:
        return M.MAV_LANDED_STATE_ON_GROUND
    if v.mode == FlightMode.TAKEOFF:
        return M.MAV_LANDED_STATE_TAKEOFF
    if v.mode == FlightMode.LAND:
        return M.MAV_LANDED_STATE_LANDING
    return M.MAV_LANDED_STATE_IN_AIR


def _battery_pct(v: VehicleView) -> int:
    return int(max(0.0, 100.0 * (1.0 - v.armed_time / BATTERY_ENDURANCE_S)))


def _battery_mv(v: VehicleView) -> int:
    return int(4 * (3500 + 700 * _battery_pct(v) / 100.0))  # 4S LiPo, 3.5-4.2 V per cell
