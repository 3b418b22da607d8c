"""Goal commands on ``tacguide/<vehicle>/goal`` (JSON, sans-I/O) and their acks on ``goal/ack``.

A command is one JSON value, NED metres and seconds:

    {"goal": [n, e, d]}               fly to a point                           GoalCommand
    {"waypoints": [[n, e, d], {"ned": [n, e, d], "hold": 2.0}, ...]}
                                      visit in order, ``hold`` s at each       WaypointsCommand
    "hold"  or  {"hold": true}        stop where you are                       HoldCommand
    "land"  or  {"land": true}        land where you are                       LandCommand

An object may carry ``"id"`` (a string or an integer), echoed in the ack so a sender can match
its reply. ``parse_goal_command(payload, bounds)`` returns the typed command or raises
``GoalCommandError`` whose message names the problem (bad JSON, unknown key, a point that is
not 3 finite numbers, outside ``bounds``, a negative hold); ``command_id(payload)`` recovers the
id of a refused command where its JSON allows. The ack:

    {"id": <id or null>, "accepted": true|false, "command": "goal"|..., "reason": "..."}
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import numpy as np

from protocol.errors import ProtocolError

MAX_WAYPOINTS = 1000
MAX_BYTES = 65536


class GoalCommandError(ProtocolError):
    """A goal command refused; the message is the reason the ack carries."""


@dataclass(frozen=True)
class GoalCommand:
    goal_ned: np.ndarray
    id: str | int | None = None
    kind = "goal"


@dataclass(frozen=True)
class Waypoint:
    ned: np.ndarray
    hold_s: float = 0.0


@dataclass(frozen=True)
class WaypointsCommand:
    waypoints: tuple[Waypoint, ...]
    id: str | int | None = None
    kind = "waypoints"


@dataclass(frozen=True)
class HoldCommand:
    id: str | int | None = None
    kind = "hold"


@dataclass(frozen=True)
class LandCommand:
    id: str | int | None = None
    kind = "land"


Command = GoalCommand | WaypointsCommand | HoldCommand | LandCommand
_KINDS = ("goal", "waypoints", "hold", "land")


def load_json(payload: bytes | str, error: type[ProtocolError] = GoalCommandError):
    """One JSON value of at most MAX_BYTES (NaN and inf stay strings, so they are refused as
    not numbers); ``error`` is the codec's own class, raised with the reason."""
    if len(payload) > MAX_BYTES:
        raise error(f"command of {len(payload)} bytes (at most {MAX_BYTES})")
    try:
        text = payload.decode("utf-8") if isinstance(payload, bytes | bytearray) else payload
        return json.loads(text, parse_constant=lambda c: c)  # NaN stays a string: refused
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise error(f"command is not JSON ({exc})") from None


def _point(where: str, value, bounds) -> np.ndarray:
    ok = (isinstance(value, list) and len(value) == 3
          and all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
          and all(math.isfinite(v) for v in value))  # fmt: skip
    if not ok:
        raise GoalCommandError(f"{where}: expected [n, e, d], 3 finite numbers (m), got {value!r}")
    p = np.array(value, dtype=np.float64)
    if bounds is not None:
        lo, hi = (np.asarray(b, float) for b in bounds)
        if np.any(p < lo) or np.any(p > hi):
            raise GoalCommandError(
                f"{where}: {p.tolist()} is outside the world's bounds {lo.tolist()}..{hi.tolist()}"
            )
    return p


def _waypoint(i: int, value, bounds) -> Waypoint:
    where = f"waypoints[{i}]"
    if not isinstance(value, dict):
        return Waypoint(_point(where, value, bounds))
    extra = set(value) - {"ned", "hold"}
    if extra or "ned" not in value:
        raise GoalCommandError(f"{where}: expected {{\"ned\": [n, e, d], \"hold\": s}}, got keys "
                               f"{sorted(value)}")
    hold = value.get("hold", 0.0)
    if not (isinstance(hold, int | float) and not isinstance(hold, bool)
            and math.isfinite(hold) and hold >= 0):  # fmt: skip
        raise GoalCommandError(f"{where}.hold: expected a finite time >= 0 s, got {hold!r}")
    return Waypoint(_point(f"{where}.ned", value["ned"], bounds), float(hold))


def command_id(obj) -> str | int | None:
    """The ``id`` of a decoded command object (None when absent or not a string/integer)."""
    if isinstance(obj, dict):
        v = obj.get("id")
        if isinstance(v, str) or (isinstance(v, int) and not isinstance(v, bool)):
            return v
    return None


def parse_goal_command(payload: bytes | str, bounds=None) -> Command:
    """The typed command of one payload; ``bounds`` (lo (3,), hi (3,)) NED m, or None."""
    obj = load_json(payload)
    if obj in ("hold", "land"):
        return HoldCommand() if obj == "hold" else LandCommand()
    if not isinstance(obj, dict):
        got = repr(obj)[:80]
        raise GoalCommandError(f'command: expected an object, "hold" or "land", got {got}')
    cid = command_id(obj)
    if "id" in obj and cid is None:
        raise GoalCommandError(f"id: expected a string or an integer, got {obj['id']!r}")
    unknown = sorted(set(obj) - {"id", *_KINDS})
    if unknown:
        raise GoalCommandError(f"command: unknown keys {unknown}; expected one of {list(_KINDS)}")
    kinds = [k for k in _KINDS if k in obj]
    if len(kinds) != 1:
        raise GoalCommandError(f"command: expected exactly one of {list(_KINDS)}, got {kinds}")
    kind, value = kinds[0], obj[kinds[0]]
    if kind == "goal":
        return GoalCommand(_point("goal", value, bounds), cid)
    if kind == "waypoints":
        if not isinstance(value, list) or not 1 <= len(value) <= MAX_WAYPOINTS:
            raise GoalCommandError(f"waypoints: expected a list of 1..{MAX_WAYPOINTS} points")
        return WaypointsCommand(tuple(_waypoint(i, v, bounds) for i, v in enumerate(value)), cid)
    if value is not True:
        raise GoalCommandError(f"{kind}: expected true, got {value!r}")
    return HoldCommand(cid) if kind == "hold" else LandCommand(cid)


def encode_ack(accepted: bool, reason: str = "", command: Command | None = None,
               cid: str | int | None = None) -> bytes:
    """The JSON ack; ``cid`` is used when ``command`` is None (a refused payload's id)."""
    return json.dumps({
        "id": command.id if command is not None else cid,
        "accepted": bool(accepted),
        "command": command.kind if command is not None else None,
        "reason": reason,
    }).encode("utf-8")


def refused_id(payload: bytes | str) -> str | int | None:
    """The id of a refused payload, if it is a JSON object that has one."""
    try:
        return command_id(load_json(payload))
    except GoalCommandError:
        return None
