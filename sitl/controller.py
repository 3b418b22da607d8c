"""A PX4-like cascaded multicopter controller: position -> velocity -> thrust vector -> attitude
-> body rates -> mixer. The thesis's inner/outer loop split of section 3.4 (figure 3.2).

Loop rates (as PX4 runs them), sub-sampled on state.time inside ``update``:
    position + velocity  50 Hz   (PX4 mc_pos_control runs with the local position, ~50-100 Hz)
    attitude            250 Hz   (mc_att_control)
    rates + mixer       every call (mc_rate_control with the gyro, ~1 kHz)
Between runs an outer loop's output is held, as in PX4.

Setpoints (sitl/types.py; NaN = not controlled, per axis, as PX4's trajectory_setpoint):
    position given       -> velocity = K_pos (pos_sp - pos) + velocity feed-forward (0 if NaN)
    velocity only        -> that velocity is held
    acceleration only    -> that acceleration is used (the axis is open in position and velocity)
    nothing on an axis   -> velocity 0 on it (brake and hold; PX4 would refuse the setpoint)
    acceleration with position/velocity -> feed-forward
    yaw given -> yaw; yaw NaN and yaw_rate given -> yaw integrates the rate; both NaN -> the
    last yaw set-point is held (the current yaw at first).
    AttitudeSetpoint: q_wxyz (or None: rates only, NaN rates = 0) and thrust 0..1 of the
    maximum collective thrust (NaN: the hover thrust); finite body rates replace the attitude
    loop's on their axes.

The loops' mathematics: sitl/controller_position.py (position, velocity, thrust vector,
attitude set-point) and sitl/controller_attitude.py (attitude, rates, mixer).

Units: thrust normalised 0..1 of params.max_thrust; angles rad; rates rad/s.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from common.validate import check_fields
from protocol.setpoints import AttitudeSetpoint, TrajectorySetpoint
from sitl.attitude import quat_normalize, wrap_pi, yaw_from_quat
from sitl.controller_attitude import attitude_rates, rates_to_motors
from sitl.controller_position import (
    position_velocity_control,
    thrust_to_attitude,
)
from sitl.params import QuadParams
from sitl.rotors import mixer_matrix
from sitl.types import VehicleState


@dataclass(frozen=True)
class ControllerLimits:
    """PX4's limits (parameter names in comments), SI units."""

    tilt_max: float = np.radians(45.0)  # MPC_TILTMAX_AIR, rad
    vel_xy_max: float = 12.0  # MPC_XY_VEL_MAX, m/s
    vel_up_max: float = 3.0  # MPC_Z_VEL_MAX_UP, m/s
    vel_down_max: float = 1.5  # MPC_Z_VEL_MAX_DN, m/s
    thrust_min: float = 0.12  # MPC_THR_MIN, normalised
    thrust_max: float = 1.0  # MPC_THR_MAX, normalised
    hover_thrust: float | None = None  # MPC_THR_HOVER; None: the vehicle's true value
    rate_max: tuple[float, float, float] = (
        np.radians(220.0),
        np.radians(220.0),
        np.radians(200.0),
    )  # MC_*RATE_MAX

    def __post_init__(self) -> None:
        check_fields(self, ValueError, positive=("tilt_max", "vel_xy_max", "vel_up_max",
                                                 "vel_down_max", "thrust_max"))
        if not 0.0 <= self.thrust_min < self.thrust_max <= 1.0:
            raise ValueError(
                f"thrust_min, thrust_max: expected 0 <= min < max <= 1, got "
                f"{self.thrust_min}, {self.thrust_max}"
            )
        if self.tilt_max >= np.pi / 2:
            raise ValueError(f"tilt_max: must be below pi/2 rad, got {self.tilt_max}")
        if (
            self.hover_thrust is not None
            and not self.thrust_min < self.hover_thrust < self.thrust_max
        ):
            raise ValueError(
                f"hover_thrust: must lie between thrust_min and thrust_max, got {self.hover_thrust}"
            )


@dataclass(frozen=True)
class ControllerGains:
    """PX4 default gains (MPC_*, MC_*); rate gains in angular acceleration per rate error."""

    pos_p: tuple[float, float, float] = (0.95, 0.95, 1.0)  # MPC_XY_P, MPC_Z_P, 1/s
    vel_p: tuple[float, float, float] = (1.8, 1.8, 4.0)  # MPC_XY_VEL_P_ACC, MPC_Z_VEL_P_ACC, 1/s
    vel_i: tuple[float, float, float] = (0.4, 0.4, 2.0)  # MPC_*_VEL_I_ACC, 1/s^2
    att_p: tuple[float, float, float] = (6.5, 6.5, 2.8)  # MC_ROLL_P, MC_PITCH_P, MC_YAW_P, 1/s
    yaw_weight: float = 0.4  # MC_YAW_WEIGHT
    rate_p: tuple[float, float, float] = (18.0, 18.0, 10.0)  # (rad/s^2) / (rad/s)
    rate_i: tuple[float, float, float] = (10.0, 10.0, 5.0)  # (rad/s^2) / rad
    rate_integral_max: tuple[float, float, float] = (10.0, 10.0, 5.0)  # rad/s^2
    position_hz: float = 50.0
    attitude_hz: float = 250.0


class SetpointKind(Enum):
    NONE = 0
    TRAJECTORY = 1
    ATTITUDE = 2


@dataclass
class ControllerOutput:
    """What the loops last computed (for telemetry and tests)."""

    acc_sp_ned: np.ndarray = field(default_factory=lambda: np.zeros(3))  # m/s^2
    vel_sp_ned: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))  # m/s
    thrust: float = 0.0  # normalised collective thrust set-point
    q_sp: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))
    yaw_sp: float = 0.0  # rad
    rate_sp_frd: np.ndarray = field(default_factory=lambda: np.zeros(3))  # rad/s
    torque_frd: np.ndarray = field(default_factory=lambda: np.zeros(3))  # N m
    motor_cmd: np.ndarray = field(default_factory=lambda: np.zeros(4))
    saturated: bool = False


class CascadedController:
    """``update(state, setpoint, dt) -> motor_cmd (4,)``; ``reset()`` clears integrators, holds.

    ``hover_thrust`` (normalised, PX4's MPC_THR_HOVER) may be assigned at run time, e.g. from
    a parameter store; ``last`` holds the loops' latest outputs (ControllerOutput).
    """

    def __init__(
        self,
        params: QuadParams,
        limits: ControllerLimits = ControllerLimits(),
        gains: ControllerGains = ControllerGains(),
    ):
        self.params, self.limits, self.gains = params, limits, gains
        self.hover_thrust = (
            params.hover_thrust_fraction if limits.hover_thrust is None else limits.hover_thrust
        )
        self._mix_inv = np.linalg.inv(mixer_matrix(params))
        self._rotor_max = params.max_rotor_thrust
        self._inertia = np.ascontiguousarray(params.inertia)
        self._pos_p, self._vel_p, self._vel_i = (
            np.array(v, float) for v in (gains.pos_p, gains.vel_p, gains.vel_i)
        )
        self._att_p = np.array(gains.att_p, float)
        self._rate_p = np.array(gains.rate_p, float)
        self._rate_i = np.array(gains.rate_i, float)
        self._rate_int_max = np.array(gains.rate_integral_max, float)
        self._rate_max = np.array(limits.rate_max, float)
        self.reset()

    def reset(self) -> None:
        self._vel_int = np.zeros(3)  # m/s^2
        self._rate_int = np.zeros(3)  # rad/s^2
        self._yaw_sp: float | None = None
        self._yaw_rate_ff = 0.0
        self._kind = SetpointKind.NONE
        self._next_pos = -np.inf
        self._next_att = -np.inf
        self._last_pos_t: float | None = None
        self._last_t: float | None = None
        self._saturated = False
        self.last = ControllerOutput()

    # --- the loops ---
    def update(
        self, state: VehicleState, setpoint: TrajectorySetpoint | AttitudeSetpoint, dt: float
    ) -> np.ndarray:
        """Motor commands 0..1 for this state and setpoint; dt (s) is the rate loop's step."""
        if not dt > 0.0:
            raise ValueError(f"dt: must be a time step > 0 s, got {dt!r}")
        t = float(state.time)
        if self._last_t is not None and t < self._last_t:  # time went back (a new run): re-arm
            self._next_pos = self._next_att = -np.inf
            self._last_pos_t = None
        self._last_t = t
        out = self.last
        if isinstance(setpoint, TrajectorySetpoint):
            kind = SetpointKind.TRAJECTORY
        elif isinstance(setpoint, AttitudeSetpoint):
            kind = SetpointKind.ATTITUDE
        else:
            raise TypeError(
                "setpoint: expected TrajectorySetpoint or AttitudeSetpoint, "
                f"got {type(setpoint).__name__}"
            )
        if kind is not self._kind:  # a new kind of control: start the outer loops afresh
            self._vel_int[:] = 0.0
            self._next_pos = self._next_att = -np.inf
            self._kind = kind
        rate_override = None
        if kind is SetpointKind.TRAJECTORY:
            if t >= self._next_pos - 1e-9:
                self._position_loop(state, setpoint, t, dt)
                self._next_pos = t + 1.0 / self.gains.position_hz
        else:
            self._attitude_setpoint(state, setpoint)
            rates = np.asarray(setpoint.body_rates_frd, float)
            if setpoint.q_wxyz is None:
                rate_override = np.nan_to_num(rates, nan=0.0)
            elif np.any(np.isfinite(rates)):
                rate_override = rates
        if t >= self._next_att - 1e-9:
            out.rate_sp_frd = attitude_rates(
                np.asarray(state.q_wxyz, float),
                out.q_sp,
                self._yaw_rate_ff,
                self._att_p,
                self.gains.yaw_weight,
                self._rate_max,
            )
            self._next_att = t + 1.0 / self.gains.attitude_hz
        rate_sp = out.rate_sp_frd
        if rate_override is not None:
            rate_sp = np.where(
                np.isfinite(rate_override),
                np.clip(rate_override, -self._rate_max, self._rate_max),
                rate_sp,
            )
        cmd, torque, self._saturated = rates_to_motors(
            np.asarray(state.omega_frd, float),
            rate_sp,
            out.thrust * self.params.max_thrust,
            self._rate_int,
            self._rate_p,
            self._rate_i,
            self._rate_int_max,
            self._inertia,
            self._mix_inv,
            self._rotor_max,
            float(dt),
            self._saturated,
        )
        out.torque_frd, out.motor_cmd, out.saturated = torque, cmd, self._saturated
        return cmd

    def _attitude_setpoint(self, state: VehicleState, sp: AttitudeSetpoint) -> None:
        out = self.last
        thrust = self.hover_thrust if not np.isfinite(sp.thrust) else float(sp.thrust)
        out.thrust = float(np.clip(thrust, 0.0, self.limits.thrust_max))
        if sp.q_wxyz is not None:
            q = np.asarray(sp.q_wxyz, float)
            if q.shape != (4,) or not np.all(np.isfinite(q)) or np.linalg.norm(q) < 1e-6:
                raise ValueError(
                    f"setpoint.q_wxyz: expected a finite non-zero quaternion [w, x, y, z], got {q}"
                )
            out.q_sp = quat_normalize(q)
        else:
            out.q_sp = np.asarray(state.q_wxyz, float).copy()
        self._yaw_sp = yaw_from_quat(out.q_sp)
        self._yaw_rate_ff = 0.0

    def _yaw_setpoint(self, state: VehicleState, sp: TrajectorySetpoint, dt: float) -> float:
        if self._yaw_sp is None:
            self._yaw_sp = yaw_from_quat(np.asarray(state.q_wxyz, float))
        if np.isfinite(sp.yaw):
            self._yaw_sp = wrap_pi(float(sp.yaw))
            self._yaw_rate_ff = float(sp.yaw_rate) if np.isfinite(sp.yaw_rate) else 0.0
        elif np.isfinite(sp.yaw_rate):
            self._yaw_sp = wrap_pi(self._yaw_sp + float(sp.yaw_rate) * dt)
            self._yaw_rate_ff = float(sp.yaw_rate)
        else:
            self._yaw_rate_ff = 0.0
        return self._yaw_sp

    def _position_loop(
        self, state: VehicleState, sp: TrajectorySetpoint, t: float, dt_rate: float
    ) -> None:
        g, lim, out = self.params.g, self.limits, self.last
        dt = dt_rate if self._last_pos_t is None else min(max(t - self._last_pos_t, dt_rate), 0.1)
        self._last_pos_t = t
        vel_sp, acc_sp, thr = position_velocity_control(
            np.asarray(state.pos_ned, float),
            np.asarray(state.vel_ned, float),
            np.asarray(sp.pos_ned, float),
            np.asarray(sp.vel_ned, float),
            np.asarray(sp.acc_ned, float),
            self._pos_p,
            self._vel_p,
            self._vel_i,
            self._vel_int,
            lim.tilt_max,
            lim.vel_xy_max,
            lim.vel_up_max,
            lim.vel_down_max,
            lim.thrust_min,
            lim.thrust_max,
            self.hover_thrust,
            g,
            dt,
        )
        yaw_sp = self._yaw_setpoint(state, sp, dt)
        out.vel_sp_ned, out.acc_sp_ned, out.yaw_sp = vel_sp, acc_sp, yaw_sp
        out.thrust = float(np.linalg.norm(thr))
        out.q_sp = thrust_to_attitude(thr, yaw_sp)
