"""The data exchanged between the SITL's physics, its controller and its autopilot.

Conventions, stated once for the whole ``sitl`` package:
    world frame NED (x north, y east, z down), metres; body frame FRD.
    Quaternions are [w, x, y, z], unit norm, rotating body FRD vectors into NED:
    v_ned = R(q) v_frd. Yaw is about NED z (clockwise seen from above), radians.
    In a setpoint, NaN in a component means "not controlled" (as PX4's
    trajectory_setpoint does), so a MAVLink type_mask maps onto it one bit to one field.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


def _nan3() -> np.ndarray:
    return np.full(3, np.nan)


@dataclass
class VehicleState:
    """The physical state the physics integrates (quaternion attitude: no (3.4) singularity)."""

    pos_ned: np.ndarray = field(default_factory=lambda: np.zeros(3))  # m
    vel_ned: np.ndarray = field(default_factory=lambda: np.zeros(3))  # m/s
    q_wxyz: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))
    omega_frd: np.ndarray = field(default_factory=lambda: np.zeros(3))  # rad/s
    rotor_speed: np.ndarray = field(default_factory=lambda: np.zeros(4))  # rad/s
    time: float = 0.0  # s since the simulation started

    def copy(self) -> VehicleState:
        return VehicleState(self.pos_ned.copy(), self.vel_ned.copy(), self.q_wxyz.copy(),
                            self.omega_frd.copy(), self.rotor_speed.copy(), self.time)


@dataclass
class TrajectorySetpoint:
    """Position / velocity / acceleration / yaw targets in NED; NaN = not controlled."""

    pos_ned: np.ndarray = field(default_factory=_nan3)  # m
    vel_ned: np.ndarray = field(default_factory=_nan3)  # m/s (feed-forward when pos is set)
    acc_ned: np.ndarray = field(default_factory=_nan3)  # m/s^2 (feed-forward)
    yaw: float = float("nan")  # rad
    yaw_rate: float = float("nan")  # rad/s


@dataclass
class AttitudeSetpoint:
    """Attitude (or body rates) and collective thrust, as SET_ATTITUDE_TARGET carries them."""

    q_wxyz: np.ndarray | None = None  # None: rates only
    body_rates_frd: np.ndarray = field(default_factory=_nan3)  # rad/s; NaN = from attitude loop
    thrust: float = float("nan")  # normalised 0..1 of maximum collective thrust


Setpoint = TrajectorySetpoint | AttitudeSetpoint
