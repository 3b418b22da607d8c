"""PX4's flight modes as MAVLink carries them: ``custom_mode``, ``base_mode`` and ``system_status``.

Spec (shared/reference/px4-mavlink.md, "Identity and heartbeat"):
    custom_mode = main_mode << 16 | sub_mode << 24
    main: MANUAL 1, ALTCTL 2, POSCTL 3, AUTO 4, ACRO 5, OFFBOARD 6, STABILIZED 7
    AUTO sub-modes: READY 1, TAKEOFF 2, LOITER (Hold) 3, MISSION 4, RTL 5, LAND 6
    base_mode = CUSTOM_MODE_ENABLED (1) | SAFETY_ARMED (128 when armed)
    system_status: STANDBY 3 disarmed, ACTIVE 4 armed, CRITICAL 5 in failsafe
Clients read the mode from ``custom_mode`` only; the armed bit of a DO_SET_MODE's base_mode is
ignored.
"""

from __future__ import annotations

from enum import Enum, IntEnum

from protocol.errors import ProtocolError

MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_SAFETY_ARMED = 128


class MainMode(IntEnum):
    MANUAL = 1
    ALTCTL = 2
    POSCTL = 3
    AUTO = 4
    ACRO = 5
    OFFBOARD = 6
    STABILIZED = 7


class AutoSubMode(IntEnum):
    READY = 1
    TAKEOFF = 2
    LOITER = 3
    MISSION = 4
    RTL = 5
    LAND = 6


class SystemStatus(IntEnum):
    """MAV_STATE values the vehicle reports in its heartbeat."""

    BOOT = 1  # started, not ready yet (the SITL while its kernels compile)
    STANDBY = 3
    ACTIVE = 4
    CRITICAL = 5


class FlightMode(Enum):
    """The modes the SITL implements, each with its PX4 (main, sub) pair."""

    POSCTL = (MainMode.POSCTL, 0)
    HOLD = (MainMode.AUTO, AutoSubMode.LOITER)
    TAKEOFF = (MainMode.AUTO, AutoSubMode.TAKEOFF)
    LAND = (MainMode.AUTO, AutoSubMode.LAND)
    OFFBOARD = (MainMode.OFFBOARD, 0)

    @property
    def custom_mode(self) -> int:
        main, sub = self.value
        return encode_custom_mode(main, sub)

    @property
    def px4_name(self) -> str:
        """The name PX4's ground stations show (AUTO.LOITER is "Hold")."""
        return _PX4_NAMES[self]


_PX4_NAMES = {
    FlightMode.POSCTL: "POSCTL",
    FlightMode.HOLD: "AUTO.LOITER",
    FlightMode.TAKEOFF: "AUTO.TAKEOFF",
    FlightMode.LAND: "AUTO.LAND",
    FlightMode.OFFBOARD: "OFFBOARD",
}


class ModeError(ProtocolError):
    """A main or sub mode outside 0..255."""


def encode_custom_mode(main: int, sub: int = 0) -> int:
    """``main << 16 | sub << 24`` (both 0..255)."""
    if not (0 <= int(main) <= 255 and 0 <= int(sub) <= 255):
        raise ModeError(f"main and sub mode must be 0..255, got main={main}, sub={sub}")
    return (int(main) << 16) | (int(sub) << 24)


def decode_custom_mode(custom_mode: int) -> tuple[int, int]:
    """(main, sub) from a heartbeat's custom_mode."""
    return (int(custom_mode) >> 16) & 0xFF, (int(custom_mode) >> 24) & 0xFF


def flight_mode_of(main: int, sub: int = 0) -> FlightMode | None:
    """The implemented mode for a (main, sub) pair, or None when the SITL has no such mode.

    OFFBOARD and POSCTL ignore the sub mode, as PX4's DO_SET_MODE handling does.
    """
    for mode in FlightMode:
        m, s = mode.value
        if int(main) == m and (m != MainMode.AUTO or int(sub) == s):
            return mode
    return None


def flight_mode_from_custom(custom_mode: int) -> FlightMode | None:
    return flight_mode_of(*decode_custom_mode(custom_mode))


def base_mode(armed: bool) -> int:
    return MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)


def mode_name(main: int, sub: int = 0) -> str:
    """A readable name for any (main, sub), implemented or not (for refusals)."""
    try:
        name = MainMode(int(main)).name
    except ValueError:
        return f"main mode {int(main)}"
    if int(main) == MainMode.AUTO:
        try:
            return f"AUTO.{AutoSubMode(int(sub)).name}"
        except ValueError:
            return f"AUTO sub mode {int(sub)}"
    return name
