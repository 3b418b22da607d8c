"""The vehicle's parameter table, as MAVLink's parameter protocol serves it.

Names and meanings follow PX4 where PX4 has the parameter; ``SIM_*`` ones are the SITL's own.
INT32 values travel C-cast into PARAM_VALUE's float (AUTOPILOT_VERSION advertises
MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT, not PX4's bytewise encoding).
Failures are values: ``set`` returns a reason string instead of raising, because a ground
station's bad PARAM_SET is ordinary traffic.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum


class ParamType(IntEnum):
    """MAV_PARAM_TYPE values used here."""

    INT32 = 6
    REAL32 = 9


class OffboardLossAction(IntEnum):
    """COM_OBL_RC_ACT values (PX4 numbering) the SITL implements."""

    POSITION = 0
    LAND = 4
    HOLD = 5


@dataclass(frozen=True)
class ParamSpec:
    name: str  # at most 16 characters (PARAM_VALUE.param_id)
    default: float
    type: ParamType
    lo: float
    hi: float
    doc: str
    choices: tuple[int, ...] | None = None


PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec("COM_OF_LOSS_T", 1.0, ParamType.REAL32, 0.0, 60.0,
              "offboard loss timeout [s]: no setpoint for this long in OFFBOARD -> failsafe"),
    ParamSpec("COM_OBL_RC_ACT", OffboardLossAction.HOLD, ParamType.INT32, 0, 7,
              "offboard loss failsafe action: 0 Position, 4 Land, 5 Hold (default)",
              choices=tuple(int(a) for a in OffboardLossAction)),
    ParamSpec("MPC_THR_HOVER", 0.5, ParamType.REAL32, 0.1, 0.9,
              "hover thrust, normalised 0..1 (set from the airframe at start)"),
    ParamSpec("COM_DISARM_PRFLT", 10.0, ParamType.REAL32, -1.0, 600.0,
              "armed on the ground without a takeoff this long -> disarm [s]; <= 0 never"),
    ParamSpec("MIS_TAKEOFF_ALT", 2.5, ParamType.REAL32, 0.5, 100.0,
              "takeoff altitude above home [m]"),
    ParamSpec("MPC_TKO_SPEED", 1.5, ParamType.REAL32, 0.3, 5.0, "takeoff climb speed [m/s]"),
    ParamSpec("MPC_LAND_SPEED", 0.7, ParamType.REAL32, 0.2, 3.0, "landing descent speed [m/s]"),
    ParamSpec("SIM_EKF_WARMUP", 1.0, ParamType.REAL32, 0.0, 30.0,
              "time after boot before the simulated estimator reports a valid pose [s]"),
    ParamSpec("SIM_TEL_RATE", 30.0, ParamType.REAL32, 1.0, 250.0,
              "default rate of ATTITUDE, LOCAL_POSITION_NED, ODOMETRY [Hz]"),
    ParamSpec("MAV_SYS_ID", 1, ParamType.INT32, 1, 1, "MAVLink system id (fixed at 1)"),
)


class ParamStore:
    """The current values, in table order (that order is PARAM_VALUE.param_index)."""

    def __init__(self, overrides: dict[str, float] | None = None):
        self._specs = {p.name: p for p in PARAMS}
        self._order = [p.name for p in PARAMS]
        self._values = {p.name: float(p.default) for p in PARAMS}
        for name, value in (overrides or {}).items():
            reason = self.set(name, value)
            if reason:
                raise ValueError(f"parameter override: {reason}")

    def __len__(self) -> int:
        return len(self._order)

    def names(self) -> list[str]:
        return list(self._order)

    def spec(self, name: str) -> ParamSpec | None:
        return self._specs.get(name)

    def index_of(self, name: str) -> int | None:
        return self._order.index(name) if name in self._specs else None

    def name_at(self, index: int) -> str | None:
        return self._order[index] if 0 <= index < len(self._order) else None

    def get(self, name: str) -> float:
        return self._values[name]

    def set(self, name: str, value: float) -> str | None:
        """Set a value; None on success, else the reason it was refused (value unchanged)."""
        spec = self._specs.get(name)
        if spec is None:
            return f"no parameter {name!r}"
        v = float(value)
        if not math.isfinite(v):
            return f"{name}: value {value} is not finite"
        if spec.type == ParamType.INT32:
            if v != round(v):
                return f"{name}: expected an integer, got {value}"
            v = float(round(v))
        if not spec.lo <= v <= spec.hi:
            return f"{name}: {value:g} outside {spec.lo:g}..{spec.hi:g}"
        if spec.choices is not None and int(v) not in spec.choices:
            return f"{name}: {int(v)} unsupported; choose one of {list(spec.choices)}"
        self._values[name] = v
        return None
