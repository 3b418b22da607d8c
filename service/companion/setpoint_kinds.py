"""What the companion streams: one class per setpoint kind, one registry (sans-I/O).

A kind turns the latest guidance output, sampled at an instant, into the wire's setpoint
(protocol/setpoints.py types), and makes the brake setpoint a failsafe sends. Adding a kind is
one class here and one entry in ``SETPOINT_KINDS``.

    position   SET_POSITION_TARGET_LOCAL_NED: position, velocity, acceleration feed-forward and
               yaw of the MPC's plan ``lead`` s ahead of now (one stage: the autopilot's position
               loop lags its setpoint, and the stack was tuned streaming x_1 at each tick).
               Brake: hold a point, zero velocity and acceleration.
    attitude   SET_ATTITUDE_TARGET: attitude and normalised thrust from the MPC's own inputs.
               The tilt is the model's heading-free (phi, theta) (guidance/model.py "Frames"),
               so the thrust axis is z_b = Ry(theta) Rx(phi) e3 in NED, turned about it to the
               plan's heading (PX4's bodyz-to-attitude construction); thrust = -u1 over the
               vehicle's maximum collective thrust (hover thrust / hover fraction). Brake: level
               at the heading with hover thrust (no acceleration; the position is not held).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from common.rotations import matrix_to_quat
from guidance.stack import GuidanceOutput
from protocol.setpoints import (
    AttitudeSetpoint,
    TrajectorySetpoint,
    encode_attitude_target,
    encode_position_target,
)


def attitude_from_thrust_axis(z_b: np.ndarray, yaw: float) -> np.ndarray:
    """The body FRD -> NED rotation whose z axis is ``z_b`` (unit, NED) and whose forward
    axis lies in the vertical plane of heading ``yaw`` (as PX4's bodyzToAttitude)."""
    z = np.asarray(z_b, float) / np.linalg.norm(z_b)
    y_c = np.array([-np.sin(yaw), np.cos(yaw), 0.0])
    x = np.cross(y_c, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.column_stack([x, y, z])


@dataclass(frozen=True)
class PositionTarget:
    name = "position"
    lead: float = 0.1  # s

    def setpoint(self, out: GuidanceOutput, t: float) -> TrajectorySetpoint:
        p = out.sample(t + self.lead)
        return TrajectorySetpoint(pos_ned=p.pos_ned, vel_ned=p.vel_ned, acc_ned=p.acc_ned,
                                  yaw=p.yaw)

    def brake(self, pos_ned, yaw: float) -> TrajectorySetpoint:
        return TrajectorySetpoint(pos_ned=np.asarray(pos_ned, float).copy(),
                                  vel_ned=np.zeros(3), acc_ned=np.zeros(3), yaw=float(yaw))

    def message(self, mav, setpoint, time_boot_ms: int, target: tuple[int, int]):
        return encode_position_target(mav, setpoint, time_boot_ms, *target)


@dataclass(frozen=True)
class AttitudeTarget:
    name = "attitude"
    mass: float = 1.2  # kg
    g: float = 9.80665  # m/s^2
    hover_thrust: float = 0.5  # the fraction of maximum collective thrust that hovers

    @property
    def max_thrust(self) -> float:
        """N: the collective thrust at full throttle."""
        return self.mass * self.g / self.hover_thrust

    def setpoint(self, out: GuidanceOutput, t: float) -> AttitudeSetpoint:
        u1 = float(out.input_at(t)[0])
        x = out.state_at(t)
        phi, theta, yaw = x[3], x[4], out.yaw_ned + x[5]
        z_b = np.array([np.cos(phi) * np.sin(theta), -np.sin(phi), np.cos(phi) * np.cos(theta)])
        q = matrix_to_quat(attitude_from_thrust_axis(z_b, yaw))
        thrust = float(np.clip(-u1 / self.max_thrust, 0.0, 1.0))
        return AttitudeSetpoint(q_wxyz=q, body_rates_frd=np.full(3, np.nan), thrust=thrust)

    def brake(self, pos_ned, yaw: float) -> AttitudeSetpoint:
        q = matrix_to_quat(attitude_from_thrust_axis(np.array([0.0, 0.0, 1.0]), yaw))
        return AttitudeSetpoint(q_wxyz=q, body_rates_frd=np.full(3, np.nan),
                                thrust=self.hover_thrust)

    def message(self, mav, setpoint, time_boot_ms: int, target: tuple[int, int]):
        return encode_attitude_target(mav, setpoint, time_boot_ms, *target)


SETPOINT_KINDS = {cls.name: cls for cls in (PositionTarget, AttitudeTarget)}
SetpointKind = PositionTarget | AttitudeTarget
