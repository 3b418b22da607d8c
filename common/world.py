"""World files: small JSON scenes of axis-aligned boxes in NED metres.

Shared by the SITL (collisions, mocap room frame) and the guidance (maps, scenarios).

Format (every length in metres, NED: x north, y east, z down; the floor is z = 0 unless
``bounds`` say otherwise; heights above the floor are negative z)::

    {
      "name": "lwall_cage",
      "description": "free text",
      "bounds": {"min": [x, y, z], "max": [x, y, z]},   # the flight volume (required)
      "walls": false,            # true: the bounds' faces are obstacles (a closed room)
      "obstacles": [{"name": "...", "min": [x, y, z], "max": [x, y, z]}, ...],
      "start": [x, y, z],        # optional: where the vehicle starts
      "goals": {"open": [x, y, z], ...},   # optional: named goals
      "mocap": {"axes": "ENU", "origin_ned": [x, y, z]},  # optional: the mocap room frame
      "observers": [{"position": [x, y, z], "range": r,   # optional: who may see the vehicle
                     "fov": {"direction": [x, y, z], "half_angle_deg": a}, "weight": w,
                     "group": "sentry"}]   # optional: one suspected observer's candidates
    }

An observer (``Observer``) has a position, an optional detection range (m), an optional field of
view (a cone: direction, half angle in degrees, 0 < a <= 180) and a weight (> 0: its importance,
a multiplier of its detection rate). Observers sharing a ``group`` are the candidate positions of
one suspected observer: it stands at exactly one of them, candidate k with probability
``weight`` p_k in [0, 1], and is absent with probability 1 - sum_k p_k (so the sum is <= 1;
``check_groups``). Observers in different groups, and those without one, are independent.

``mocap.axes`` names the motion-capture room's axes: "NED" (identity), "ENU"
((x, y, z)_NED = (y, x, -z)_ENU), or "YUP" (x east... see ``MOCAP_AXES``); ``origin_ned``
is where the room origin lies in this world's NED frame.

Unknown keys are rejected, with the key named, so a typo cannot silently drop an obstacle.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from common.resources import check_object, load_json, shipped


class WorldError(ValueError):
    """A world file is missing, malformed, or describes an impossible scene."""


# Rotation from the mocap room's axes to NED: p_ned = R @ p_room + origin_ned.
MOCAP_AXES: dict[str, np.ndarray] = {
    "NED": np.eye(3),
    # ENU room: x east, y north, z up.
    "ENU": np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]),
    # Y-up room (x east, y up, z south), as many capture suites default to.
    "YUP": np.array([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]),
}

_TOP_KEYS = {"name", "description", "bounds", "walls", "obstacles", "start", "goals", "mocap"}
_TOP_KEYS |= {"observers"}


@dataclass(frozen=True)
class Box:
    """An axis-aligned box, NED metres, ``min`` <= ``max`` componentwise."""

    name: str
    min: np.ndarray
    max: np.ndarray

    def contains(self, p: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Boolean per point (p is (3,) or (K, 3)): inside the box grown by ``margin``."""
        p = np.atleast_2d(p)
        return np.all((p >= self.min - margin) & (p <= self.max + margin), axis=1)

    def distance(self, p: np.ndarray) -> np.ndarray:
        """Euclidean distance from each point to the box (0 inside)."""
        p = np.atleast_2d(p)
        d = np.maximum(np.maximum(self.min - p, p - self.max), 0.0)
        return np.linalg.norm(d, axis=1)


@dataclass(frozen=True)
class MocapFrame:
    """The motion-capture room frame: p_ned = rotation @ p_room + origin_ned."""

    axes: str = "NED"
    origin_ned: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @property
    def rotation(self) -> np.ndarray:
        return MOCAP_AXES[self.axes]

    def room_to_ned(self, p_room: np.ndarray) -> np.ndarray:
        return self.rotation @ np.asarray(p_room, float) + self.origin_ned

    def ned_to_room(self, p_ned: np.ndarray) -> np.ndarray:
        return self.rotation.T @ (np.asarray(p_ned, float) - self.origin_ned)


@dataclass(frozen=True)
class World:
    name: str
    bounds: Box
    obstacles: tuple[Box, ...]
    walls: bool = False
    description: str = ""
    start: np.ndarray | None = None
    goals: dict[str, np.ndarray] = field(default_factory=dict)
    mocap: MocapFrame = field(default_factory=MocapFrame)
    observers: tuple[Observer, ...] = ()

    def in_bounds(self, p: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Per point: inside the flight volume shrunk by ``margin``."""
        return self.bounds.contains(p, -margin)

    def collides(self, p: np.ndarray, radius: float = 0.0) -> np.ndarray:
        """Per point: a sphere of ``radius`` at p touches an obstacle or leaves a walled room."""
        p = np.atleast_2d(np.asarray(p, float))
        hit = np.zeros(len(p), dtype=bool)
        for box in self.obstacles:
            hit |= box.distance(p) <= radius
        if self.walls:
            hit |= ~self.in_bounds(p, radius)
        return hit

    def goal(self, name: str) -> np.ndarray:
        try:
            return self.goals[name]
        except KeyError:
            raise WorldError(
                f"world {self.name!r} has no goal {name!r}; it has: {sorted(self.goals) or 'none'}"
            ) from None


def box_clearance(world: World, pos_ned: np.ndarray, radius: float) -> np.ndarray:
    """Distance (K,) m from each centre to the nearest obstacle box, minus the vehicle radius
    (negative: the ball of ``radius`` overlaps a box)."""
    p = np.atleast_2d(pos_ned)
    if not world.obstacles:
        raise WorldError(f"world {world.name!r} has no obstacles to measure a clearance to")
    d = np.min(np.stack([b.distance(p) for b in world.obstacles]), axis=0)
    return d - radius


def _vec3(where: str, value) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise WorldError(f"{where}: expected [x, y, z] in metres, got {value!r}") from None
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise WorldError(f"{where}: expected three finite numbers [x, y, z], got {value!r}")
    return arr


def _box(where: str, obj, default_name: str) -> Box:
    if not isinstance(obj, dict):
        raise WorldError(f"{where}: expected an object with 'min' and 'max', got {obj!r}")
    unknown = set(obj) - {"name", "min", "max"}
    if unknown:
        raise WorldError(f"{where}: unknown key(s) {sorted(unknown)}; allowed: name, min, max")
    for key in ("min", "max"):
        if key not in obj:
            raise WorldError(f"{where}: missing '{key}'")
    lo, hi = _vec3(f"{where}.min", obj["min"]), _vec3(f"{where}.max", obj["max"])
    if np.any(lo > hi):
        raise WorldError(f"{where}: 'min' {lo.tolist()} exceeds 'max' {hi.tolist()} on some axis")
    return Box(name=str(obj.get("name", default_name)), min=lo, max=hi)


def parse_world(data: dict, source: str = "<world>") -> World:
    """Build a ``World`` from decoded JSON, checking every field."""
    check_object(data, _TOP_KEYS, source, WorldError)
    if "bounds" not in data:
        raise WorldError(f"{source}: missing 'bounds' (the flight volume)")
    bounds = _box(f"{source}: bounds", data["bounds"], "bounds")
    obstacles = data.get("obstacles", [])
    if not isinstance(obstacles, list):
        raise WorldError(f"{source}: 'obstacles' must be a list")
    boxes = tuple(
        _box(f"{source}: obstacles[{i}]", o, f"obstacle{i}") for i, o in enumerate(obstacles)
    )
    start = _vec3(f"{source}: start", data["start"]) if "start" in data else None
    goals_raw = data.get("goals", {})
    if not isinstance(goals_raw, dict):
        raise WorldError(f"{source}: 'goals' must be an object of name -> [x, y, z]")
    goals = {str(k): _vec3(f"{source}: goals.{k}", v) for k, v in goals_raw.items()}
    mocap_raw = data.get("mocap", {})
    if not isinstance(mocap_raw, dict) or set(mocap_raw) - {"axes", "origin_ned"}:
        raise WorldError(f"{source}: 'mocap' takes only 'axes' and 'origin_ned'")
    axes = str(mocap_raw.get("axes", "NED")).upper()
    if axes not in MOCAP_AXES:
        raise WorldError(f"{source}: mocap.axes {axes!r} unknown; use one of {sorted(MOCAP_AXES)}")
    origin = _vec3(f"{source}: mocap.origin_ned", mocap_raw.get("origin_ned", [0, 0, 0]))
    world = World(
        name=str(data.get("name", Path(source).stem)),
        bounds=bounds,
        obstacles=boxes,
        walls=bool(data.get("walls", False)),
        description=str(data.get("description", "")),
        start=start,
        goals=goals,
        mocap=MocapFrame(axes=axes, origin_ned=origin),
        observers=parse_observers(data.get("observers", []), source),
    )
    for label, p in ([("start", start)] if start is not None else []) + list(goals.items()):
        if not world.in_bounds(p)[0]:
            raise WorldError(f"{source}: {label} {p.tolist()} lies outside the bounds")
    return world


def load_world(path_or_name: str | Path) -> World:
    """Load a world from a file path, or a shipped world by name ("box_room", "lwall_cage")."""
    data, source = load_json(path_or_name, "worlds", "world", WorldError)
    return parse_world(data, source)


def shipped_worlds() -> list[str]:
    return shipped("worlds")


# ---------------------------------------------------------------- observers


class ObserverError(WorldError):
    """An observer is malformed: a bad position, range, field of view or weight."""


@dataclass(frozen=True)
class Observer:
    """Someone who may see the vehicle, NED metres.

    position        (3,) where the observer's eye is
    range           m, detection range (None: unlimited)
    fov_direction   (3,) unit vector the observer looks along (None: sees all round)
    fov_half_angle  rad, half angle of the view cone, 0 < a <= pi (with fov_direction)
    weight          > 0, the observer's importance; with a group: its probability, [0, 1]
    name            a label for reports
    group           None, or the suspected observer this is a candidate position of
    """

    position: np.ndarray
    range: float | None = None
    fov_direction: np.ndarray | None = None
    fov_half_angle: float | None = None
    weight: float = 1.0
    name: str = ""
    group: str | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", _observer_vec("position", self.position))
        if self.range is not None:
            object.__setattr__(self, "range", _observer_number("range", self.range, 0.0))
        if (self.fov_direction is None) != (self.fov_half_angle is None):
            raise ObserverError("fov: give both a direction and a half angle, or neither")
        if self.fov_direction is not None:
            d = _observer_vec("fov.direction", self.fov_direction)
            n = float(np.linalg.norm(d))
            if n < 1e-9:
                raise ObserverError(f"fov.direction: must be a non-zero vector, got {d.tolist()}")
            object.__setattr__(self, "fov_direction", d / n)
            a = _observer_number("fov half angle", self.fov_half_angle, 0.0)
            if a > np.pi + 1e-12:
                raise ObserverError(f"fov half angle: must be <= 180 deg, got {np.degrees(a):g}")
            object.__setattr__(self, "fov_half_angle", a)
        if self.group is None:
            object.__setattr__(self, "weight", _observer_number("weight", self.weight, 0.0))
            return
        if not isinstance(self.group, str) or not self.group:
            raise ObserverError(f"observer group: expected a non-empty string, got {self.group!r}")
        p = _observer_number("weight", self.weight, -np.inf)
        if not 0.0 <= p <= 1.0:
            raise ObserverError(f"observer weight: a probability (group {self.group!r}) must "
                                f"lie in [0, 1], got {self.weight!r}")
        object.__setattr__(self, "weight", p)


def check_groups(members, source: str = "observers") -> dict[str, float]:
    """Each group's total probability from (group, weight) pairs (group None: not suspected);
    ObserverError if a total exceeds 1 (the suspected observer is somewhere, or absent)."""
    total: dict[str, float] = {}
    for group, weight in members:
        if group is not None:
            total[group] = total.get(group, 0.0) + float(weight)
    for group, p in total.items():
        if p > 1.0 + 1e-9:
            raise ObserverError(f"{source}: group {group!r}: the probabilities sum to {p:g} > 1")
    return total


def _observer_vec(what: str, value) -> np.ndarray:
    try:
        return np.array(_vec3(f"observer {what}", value))  # a copy: observers are frozen
    except WorldError as exc:
        raise ObserverError(str(exc)) from None


def _observer_number(what: str, value, above: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ObserverError(f"observer {what}: expected a number, got {value!r}")
    v = float(value)
    if not np.isfinite(v) or v <= above:
        raise ObserverError(f"observer {what}: must be a finite number > {above:g}, got {value!r}")
    return v


def parse_observers(raw, source: str = "<world>") -> tuple[Observer, ...]:
    """The ``observers`` list of a world file; every error names the observer and the key."""
    if not isinstance(raw, list):
        raise ObserverError(f"{source}: 'observers' must be a list of objects")
    out = []
    for i, obj in enumerate(raw):
        where = f"{source}: observers[{i}]"
        if not isinstance(obj, dict):
            raise ObserverError(f"{where}: expected an object with 'position', got {obj!r}")
        unknown = set(obj) - {"name", "position", "range", "fov", "weight", "group"}
        if unknown:
            raise ObserverError(
                f"{where}: unknown key(s) {sorted(unknown)}; "
                "allowed: name, position, range, fov, weight, group"
            )
        if "position" not in obj:
            raise ObserverError(f"{where}: missing 'position'")
        fov = obj.get("fov")
        direction = half = None
        if fov is not None:
            if not isinstance(fov, dict) or set(fov) != {"direction", "half_angle_deg"}:
                raise ObserverError(
                    f"{where}: 'fov' takes exactly 'direction' and 'half_angle_deg'"
                )
            direction = fov["direction"]
            h = fov["half_angle_deg"]
            half = np.radians(h) if isinstance(h, (int, float)) and not isinstance(h, bool) else h
        try:
            out.append(
                Observer(
                    obj["position"],
                    obj.get("range"),
                    direction,
                    half,
                    obj.get("weight", 1.0),
                    str(obj.get("name", f"observer{i}")),
                    obj.get("group"),
                )
            )
        except ObserverError as exc:
            raise ObserverError(f"{where}: {exc}") from None
    check_groups(((o.group, o.weight) for o in out), source)
    return tuple(out)
