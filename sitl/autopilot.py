"""A PX4-like commander: arming, flight modes, offboard entry and loss, failsafe.

Spec: shared/reference/px4-mavlink.md ("Commands", "Offboard, as PX4 decides it").
    Proof of life: every *valid* setpoint, in any mode (``offboard_setpoint``); it is applied
    only in OFFBOARD. OFFBOARD may be entered while the last one is at most COM_OF_LOSS_T old
    (recency only: SDKs send one or two setpoints and switch a millisecond later).
    Loss: in OFFBOARD, no setpoint for COM_OF_LOSS_T -> failsafe action COM_OBL_RC_ACT
    (Hold default, Land, or Position), seen as a mode change, system_status CRITICAL and a
    STATUSTEXT (PX4 #20519: a stream that stopped with no failsafe).
    Every refusal returns TEMPORARILY_REJECTED or DENIED *and* queues a STATUSTEXT naming the
    reason (PX4 #20371, px4_ros_com #197: PX4 gives none).
Start-up: while ``starting`` holds a reason (the SITL's kernels still compile), the heartbeat
says MAV_STATE_BOOT and arming and every mode but LAND are refused with TEMPORARILY_REJECTED
and that reason, as PX4 refuses before its preflight checks have run.
Modes: POSCTL (no sticks: holds position), AUTO.LOITER "Hold" (holds the position and yaw it
was entered at), AUTO.TAKEOFF (climbs MIS_TAKEOFF_ALT above home at MPC_TKO_SPEED, then Hold),
AUTO.LAND (descends at MPC_LAND_SPEED, disarms on touchdown), OFFBOARD. Armed on the ground
without taking off for COM_DISARM_PRFLT seconds -> disarmed (PX4's pre-flight auto-disarm).

Sans-I/O: ``now`` [s] is always a parameter. The simulator calls ``update`` at the commander
rate and gives the returned setpoint to the controller; None means motors off (disarmed) or idle
on the ground.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from protocol.px4_modes import FlightMode, SystemStatus
from protocol.setpoints import AttitudeSetpoint, Setpoint, TrajectorySetpoint
from sitl.params_store import OffboardLossAction, ParamStore
from sitl.types import VehicleState

FORCE_MAGIC = 21196  # COMPONENT_ARM_DISARM p2: skip the checks
TOUCHDOWN_CONFIRM_S = 0.3  # landed for this long in LAND -> disarm
TAKEOFF_TOLERANCE_M = 0.15
TAKEOFF_ACCEL = 1.0  # m/s^2 of the takeoff's rest-to-rest climb profile


class MavResult(IntEnum):
    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4


class Severity(IntEnum):
    """MAV_SEVERITY for STATUSTEXT."""

    CRITICAL = 2
    ERROR = 3
    WARNING = 4
    NOTICE = 5
    INFO = 6


@dataclass(frozen=True)
class Outcome:
    result: MavResult
    text: str | None = None


def trapezoid(distance: float, speed: float, accel: float, t: float) -> tuple[float, float, bool]:
    """Travel (s [m], v [m/s], finished) after t [s] of a rest-to-rest trapezoidal profile."""
    if distance <= 0.0:
        return 0.0, 0.0, True
    t_acc = speed / accel
    if accel * t_acc * t_acc > distance:  # triangular: never reaches full speed
        t_acc = math.sqrt(distance / accel)
        speed = accel * t_acc
    t_flat = (distance - accel * t_acc * t_acc) / speed
    t_end = 2 * t_acc + t_flat
    if t >= t_end:
        return distance, 0.0, True
    if t < t_acc:
        return 0.5 * accel * t * t, accel * t, False
    if t < t_acc + t_flat:
        return 0.5 * accel * t_acc * t_acc + speed * (t - t_acc), speed, False
    r = t_end - t
    return distance - 0.5 * accel * r * r, accel * r, False


def yaw_of(q_wxyz: np.ndarray) -> float:
    w, x, y, z = q_wxyz
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


class Autopilot:
    def __init__(self, params: ParamStore, pose_fault: str | None = None):
        """``pose_fault``: a reason the estimator never becomes valid (e.g. start in collision)."""
        self.params = params
        self.pose_fault = pose_fault
        self.starting: str | None = None  # why the vehicle is not ready yet (None: ready)
        self.armed = False
        self.mode = FlightMode.HOLD
        self.failsafe = False
        self.landed = True
        self.last_setpoint_time = -math.inf
        self.offboard_setpoint: Setpoint | None = None
        self.home_ned: np.ndarray | None = None
        self._state = VehicleState()
        self._hold_pos = np.zeros(3)
        self._hold_yaw = 0.0
        self._mode_since = 0.0
        self._landed_since: float | None = None
        self._armed_at = 0.0
        self._flew_since_arming = False
        self._flew_in_mode = False
        self._output: Setpoint | None = None
        self._texts: list[tuple[Severity, str]] = []

    # -- what the endpoint reports ---------------------------------------------------------
    @property
    def system_status(self) -> SystemStatus:
        if self.starting:
            return SystemStatus.BOOT
        if self.failsafe:
            return SystemStatus.CRITICAL
        return SystemStatus.ACTIVE if self.armed else SystemStatus.STANDBY

    def pose_reason(self, now: float) -> str | None:
        """None when the simulated estimator has a valid pose, else why not."""
        if self.pose_fault:
            return self.pose_fault
        warmup = self.params.get("SIM_EKF_WARMUP")
        if now < warmup:
            return f"estimator not ready (warming up, {warmup - now:.1f} s left)"
        return None

    def ready_reason(self, now: float) -> str | None:
        """None when the vehicle may arm and fly, else why not (starting up, or the pose)."""
        return self.starting or self.pose_reason(now)

    def armable(self, now: float) -> bool:
        return not self.armed and self.ready_reason(now) is None

    @property
    def has_texts(self) -> bool:
        return bool(self._texts)

    def pop_texts(self) -> list[tuple[Severity, str]]:
        out, self._texts = self._texts, []
        return out

    def say(self, severity: Severity, text: str) -> None:
        self._texts.append((severity, text))

    def _refuse(self, result: MavResult, text: str) -> Outcome:
        self.say(Severity.WARNING if result != MavResult.DENIED else Severity.ERROR, text)
        return Outcome(result, text)

    # -- commands --------------------------------------------------------------------------
    def command_arm(self, arm: bool, force: bool, now: float) -> Outcome:
        if arm:
            if self.armed:
                return Outcome(MavResult.ACCEPTED)
            if self.starting:  # not even forced: the vehicle cannot fly yet
                return self._refuse(MavResult.TEMPORARILY_REJECTED,
                                    f"Arming denied: {self.starting}")
            reason = self.pose_reason(now)
            if reason and not force:
                return self._refuse(MavResult.TEMPORARILY_REJECTED, f"Arming denied: {reason}")
            if self.mode == FlightMode.OFFBOARD and not self._offboard_fresh(now) and not force:
                return self._refuse(MavResult.TEMPORARILY_REJECTED,
                                    "Arming denied: in OFFBOARD without a recent setpoint")
            if not self.landed and not force:
                return self._refuse(MavResult.DENIED, "Arming denied: vehicle not on the ground")
            self.armed = True
            self._armed_at, self._flew_since_arming = now, False
            self.home_ned = self._state.pos_ned.copy()
            self._capture_hold()
            self.say(Severity.INFO, "Armed")
            return Outcome(MavResult.ACCEPTED)
        if not self.armed:
            return Outcome(MavResult.ACCEPTED)
        if not self.landed and not force:
            return self._refuse(MavResult.DENIED,
                                "Disarming denied: vehicle in air (force with p2=21196)")
        self._disarm("Disarmed")
        return Outcome(MavResult.ACCEPTED)

    def command_mode(self, mode: FlightMode, now: float) -> Outcome:
        if mode == self.mode and not self.failsafe:
            return Outcome(MavResult.ACCEPTED)  # repeats are idempotent
        if mode == FlightMode.OFFBOARD and not self._offboard_fresh(now):
            age = now - self.last_setpoint_time
            when = "never received" if math.isinf(age) else f"last one {age:.2f} s ago"
            return self._refuse(MavResult.TEMPORARILY_REJECTED,
                                f"Offboard refused: no setpoint within COM_OF_LOSS_T="
                                f"{self.params.get('COM_OF_LOSS_T'):g} s ({when})")
        if mode == FlightMode.TAKEOFF and not self.armed:
            return self._refuse(MavResult.TEMPORARILY_REJECTED, "Takeoff refused: not armed")
        if mode != FlightMode.LAND:
            reason = self.ready_reason(now)
            if reason:
                return self._refuse(MavResult.TEMPORARILY_REJECTED,
                                    f"{mode.px4_name} refused: {reason}")
        self._enter(mode, now)
        return Outcome(MavResult.ACCEPTED)

    def command_takeoff(self, now: float) -> Outcome:
        if self.mode == FlightMode.TAKEOFF:
            return Outcome(MavResult.ACCEPTED)
        if not self.landed:
            return self._refuse(MavResult.TEMPORARILY_REJECTED, "Takeoff refused: already flying")
        return self.command_mode(FlightMode.TAKEOFF, now)

    def command_land(self, now: float) -> Outcome:
        return self.command_mode(FlightMode.LAND, now)

    # -- offboard --------------------------------------------------------------------------
    def offboard_setpoint_received(self, setpoint: Setpoint, now: float) -> None:
        """A valid setpoint: proof of life in any mode; used only in OFFBOARD."""
        self.last_setpoint_time = now
        self.offboard_setpoint = setpoint

    def _offboard_fresh(self, now: float) -> bool:
        return now - self.last_setpoint_time <= self.params.get("COM_OF_LOSS_T")

    # -- the commander step ----------------------------------------------------------------
    def update(self, state: VehicleState, landed: bool, now: float) -> Setpoint | None:
        """Advance the mode logic; returns the controller's setpoint (None: motors off/idle)."""
        self._state = state
        self.landed = landed
        self._landed_since = (self._landed_since if self._landed_since is not None else now) \
            if landed else None
        if self.armed and self.mode == FlightMode.OFFBOARD and not self._offboard_fresh(now):
            self._offboard_lost(now)
        if not landed:
            self._flew_since_arming = self._flew_in_mode = True
        if self.armed and self.mode == FlightMode.LAND and landed and self._flew_in_mode and \
                now - self._landed_since >= TOUCHDOWN_CONFIRM_S:
            self._disarm("Landing complete: disarmed")
        prflt = self.params.get("COM_DISARM_PRFLT")
        if self.armed and landed and not self._flew_since_arming and prflt > 0 and \
                now - self._armed_at > prflt:
            self._disarm(f"Disarmed: no takeoff within COM_DISARM_PRFLT={prflt:g} s")
        self._output = self._setpoint(state, landed, now) if self.armed else None
        return self._output

    def _setpoint(self, state: VehicleState, landed: bool, now: float) -> Setpoint | None:
        mode = self.mode
        if mode == FlightMode.OFFBOARD:
            return self.offboard_setpoint
        if mode == FlightMode.TAKEOFF:
            return self._takeoff_setpoint(state, now)
        if landed and (mode in (FlightMode.HOLD, FlightMode.POSCTL) or
                       mode == FlightMode.LAND and not self._flew_in_mode):
            self._capture_hold()  # should it lift off, it holds where it left the ground
            return None  # armed on the ground: idle, as PX4 waits for a takeoff
        if mode == FlightMode.LAND:
            speed = self.params.get("MPC_LAND_SPEED")
            return TrajectorySetpoint(pos_ned=np.array([*self._hold_pos[:2], np.nan]),
                                      vel_ned=np.array([0.0, 0.0, speed]), yaw=self._hold_yaw)
        return TrajectorySetpoint(pos_ned=self._hold_pos.copy(), vel_ned=np.zeros(3),
                                  yaw=self._hold_yaw)

    def _takeoff_setpoint(self, state: VehicleState, now: float) -> TrajectorySetpoint:
        home_z = self.home_ned[2] if self.home_ned is not None else self._hold_pos[2]
        target_z = home_z - self.params.get("MIS_TAKEOFF_ALT")
        climb = self._hold_pos[2] - target_z  # metres to climb from where the mode began
        s, v, done = trapezoid(climb, self.params.get("MPC_TKO_SPEED"), TAKEOFF_ACCEL,
                               now - self._mode_since)
        if done and abs(state.pos_ned[2] - target_z) < TAKEOFF_TOLERANCE_M:
            self._hold_pos = np.array([*self._hold_pos[:2], target_z])
            self.mode, self._mode_since, self._flew_in_mode = FlightMode.HOLD, now, True
            self.say(Severity.INFO, f"Takeoff complete at {-target_z:.2f} m: holding")
            return TrajectorySetpoint(pos_ned=self._hold_pos.copy(), vel_ned=np.zeros(3),
                                      yaw=self._hold_yaw)
        return TrajectorySetpoint(pos_ned=np.array([*self._hold_pos[:2], self._hold_pos[2] - s]),
                                  vel_ned=np.array([0.0, 0.0, -v]), yaw=self._hold_yaw)

    # -- transitions -----------------------------------------------------------------------
    def _capture_hold(self) -> None:
        self._hold_pos = self._state.pos_ned.copy()
        self._hold_yaw = yaw_of(self._state.q_wxyz)

    def _enter(self, mode: FlightMode, now: float, failsafe: bool = False) -> None:
        self._capture_hold()
        self.mode, self._mode_since = mode, now
        self._flew_in_mode = not self.landed
        self.failsafe = failsafe
        if not failsafe:
            self.say(Severity.INFO, f"Mode: {mode.px4_name}")

    def _offboard_lost(self, now: float) -> None:
        action = OffboardLossAction(int(self.params.get("COM_OBL_RC_ACT")))
        mode = {OffboardLossAction.LAND: FlightMode.LAND,
                OffboardLossAction.POSITION: FlightMode.POSCTL}.get(action, FlightMode.HOLD)
        self._enter(mode, now, failsafe=True)
        self.say(Severity.CRITICAL,
                 f"Failsafe: offboard setpoints lost for {self.params.get('COM_OF_LOSS_T'):g} s,"
                 f" switching to {mode.px4_name}")

    def _disarm(self, text: str) -> None:
        self.armed = False
        self.failsafe = False
        self._output = None
        self.say(Severity.INFO, text)

    @property
    def output(self) -> Setpoint | None:
        """The last setpoint ``update`` returned."""
        return self._output


__all__ = ["Autopilot", "AttitudeSetpoint", "MavResult", "Outcome", "Severity", "yaw_of"]
