"""Observers on ``tacguide/<vehicle>/observers`` (JSON, sans-I/O) and their acks on
``observers/ack``: who the vehicle hides from, replaced as a whole by each message (issue 14).

A message is one JSON value, NED metres, the world file's observer schema (common/world.py):

    {"observers": [{"position": [n, e, d], "range": r, "weight": w, "name": "...",
                    "fov": {"direction": [n, e, d], "half_angle_deg": a},
                    "group": "g"}, ...],       (a suspected observer's candidates: weight = p)
     "id": "optional, echoed in the ack"}
    [{"position": ...}, ...]          the same list without an id
    {"observers": []}                 nobody is watching any more

``parse_observers_message(payload)`` returns an ``ObserversMessage`` or raises
``ObserversMessageError`` naming the problem (bad JSON, an unknown key, a malformed observer,
a group's probabilities over 1, more than MAX_OBSERVERS). The ack is goal_command's form with
``"command": "observers"``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

from common.world import Observer, ObserverError, parse_observers
from protocol.errors import ProtocolError
from protocol.goal_command import command_id, load_json

MAX_OBSERVERS = 64  # each costs a visibility field per map (guidance.visibility)


class ObserversMessageError(ProtocolError):
    """An observers message refused; the message is the reason the ack carries."""


@dataclass(frozen=True)
class ObserversMessage:
    observers: tuple[Observer, ...]
    id: str | int | None = None
    kind = "observers"


def parse_observers_message(payload: bytes | str) -> ObserversMessage:
    obj = load_json(payload, ObserversMessageError)
    cid = None
    if isinstance(obj, dict):
        cid = command_id(obj)
        if "id" in obj and cid is None:
            raise ObserversMessageError(f"id: expected a string or an integer, got {obj['id']!r}")
        unknown = sorted(set(obj) - {"id", "observers"})
        if unknown or "observers" not in obj:
            raise ObserversMessageError(
                f"message: expected keys 'observers' (and 'id'), got {sorted(obj)}")
        obj = obj["observers"]
    if not isinstance(obj, list):
        raise ObserversMessageError(
            f"message: expected a list of observers or {{\"observers\": [...]}}, got "
            f"{repr(obj)[:80]}")
    if len(obj) > MAX_OBSERVERS:
        raise ObserversMessageError(f"{len(obj)} observers (at most {MAX_OBSERVERS})")
    try:
        observers = parse_observers(obj, "observers")
    except ObserverError as exc:
        raise ObserversMessageError(str(exc)) from None
    return ObserversMessage(observers, cid)


def encode_observers(observers, cid: str | int | None = None) -> bytes:
    """The message of ``observers`` (what ``parse_observers_message`` reads back)."""
    def one(o: Observer) -> dict:
        d = {"position": [float(v) for v in o.position], "weight": o.weight, "name": o.name}
        if o.range is not None:
            d["range"] = o.range
        if o.group is not None:
            d["group"] = o.group
        if o.fov_direction is not None:
            d["fov"] = {"direction": [float(v) for v in o.fov_direction],
                        "half_angle_deg": math.degrees(o.fov_half_angle)}
        return d

    body: dict = {"observers": [one(o) for o in observers]}
    if cid is not None:
        body["id"] = cid
    return json.dumps(body, allow_nan=False).encode("utf-8")
