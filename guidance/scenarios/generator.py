"""Seeded scenes for studying the planner's weights on layouts nobody tuned for (issue 14).

    generate(SceneSpec(kind, seed, ...)) -> Scene      one scene; the same spec, the same scene
    scene_set(kinds, seeds, **spec)      -> [Scene]    one scene per (seed, kind)

Kinds (``SceneKind``), NED metres, floor z = 0, heights negative:
    LWALL    an L of two 0.4 m thick legs (lengths 3-6 m and 1.5-3.5 m, 1.5-2.2 m high), turned
             and mirrored at random (one of the 8 axis-aligned symmetries); the open route runs
             parallel to one leg, on its outer side, ``route_offset`` m from the leg's face
             (centre line to face), from 0.5-1.5 m before the leg to 0.5-1.5 m past it. The
             cage (bounds, no walls: a net gives no cover) wraps it all with 1.5 m to spare.
    ROOM     a closed room (4 full-height 0.2 m side walls) split by a
             partition with a 1.5-2.2 m door (a lintel above 2.1 m); start and goal on either
             side; up to two pieces of furniture. Rooms are 8-14 m by 6-10 m.
    CLUTTER  an open floor (10-14 m by 7-10 m) of 3-7 random boxes; start and goal at opposite
             ends.

Every scene's start and goal are ``min_clearance`` m clear of every box beyond the vehicle
radius and connected through free voxels (a 6-connected flood fill of the centres whose
ball of ``vehicle_radius`` misses every box); a draw that fails is redrawn from the same
generator (deterministic), and ``GeneratorError`` is raised after ``MAX_DRAWS``. Optional
observers are placed at random free points at least 2 m from start and goal.

Sans-I/O and deterministic: every random number comes from ``np.random.default_rng`` seeded
with (seed, kind), so the kinds of one seed are independent draws.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np
from scipy import ndimage

from common.world import Box, Observer, World
from guidance.errors import InvalidInputError
from guidance.validate import check_fields

MAX_DRAWS = 20
WALL_T = 0.4  # m, thickness of an L leg (the foam boxes of lwall_cage)
ROOM_T = 0.2  # m, room walls and partition
CEILING = -3.0  # m, top of every scene's flight volume
CAGE_MARGIN = 1.5  # m of cage beyond the L and the route
REACH_RES = 0.1  # m, voxel size of the reachability flood fill


class GeneratorError(InvalidInputError):
    """No valid scene (free, connected start and goal) after MAX_DRAWS draws."""


class SceneKind(Enum):
    LWALL = "lwall"
    ROOM = "room"
    CLUTTER = "clutter"


_KIND_CODE = {SceneKind.LWALL: 1, SceneKind.ROOM: 2, SceneKind.CLUTTER: 3}


@dataclass(frozen=True)
class SceneSpec:
    """What to draw. route_offset (LWALL) m, centre line to the leg's face; observers: how many;
    vehicle_radius m and min_clearance m (beyond the radius) of the start and goal.

    snap m: goal - start is made a multiple of it on each axis (0: not snapped). The planner's
    default lattice (a_max 2 m/s^2, tau 0.5 s) stops only on a 0.5 m grid from the start, up to
    0.43 m from an arbitrary goal, beyond its 0.3 m goal tolerance: unsnapped, some drawn goals
    are out of the planner's reach although free and connected."""

    kind: SceneKind
    seed: int
    route_offset: float = 1.3
    observers: int = 0
    vehicle_radius: float = 0.25
    min_clearance: float = 0.3
    snap: float = 0.5

    def __post_init__(self) -> None:
        check_fields(self, positive=("route_offset", "vehicle_radius", "min_clearance"),
                     non_negative=("snap",), enums={"kind": SceneKind})
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) \
                or self.seed < 0:
            raise InvalidInputError(f"seed: expected an integer >= 0, got {self.seed!r}")
        if isinstance(self.observers, bool) or not isinstance(self.observers, int) \
                or not 0 <= self.observers <= 8:
            raise InvalidInputError(f"observers: expected an integer 0..8, got {self.observers!r}")
        if self.route_offset <= WALL_T / 2 + self.vehicle_radius - 1e-9 and \
                self.kind is SceneKind.LWALL:
            raise InvalidInputError(
                f"route_offset: {self.route_offset:g} m puts the vehicle (radius "
                f"{self.vehicle_radius:g} m) into the wall")


@dataclass(frozen=True)
class Scene:
    """A drawn scene: ``world`` holds start, goals {"goal": goal} and the observers.
    ``leg`` (LWALL): the box the route runs past; ``route_offset`` m from its face."""

    spec: SceneSpec
    world: World
    start: np.ndarray
    goal: np.ndarray
    leg: Box | None = None

    @property
    def name(self) -> str:
        return self.world.name


def generate(spec: SceneSpec) -> Scene:
    """The scene of ``spec`` (see the module doc)."""
    if not isinstance(spec, SceneSpec):
        raise InvalidInputError(f"spec: expected a SceneSpec, got {type(spec).__name__}")
    rng = np.random.default_rng([int(spec.seed), _KIND_CODE[spec.kind]])
    draw = {SceneKind.LWALL: _lwall, SceneKind.ROOM: _room, SceneKind.CLUTTER: _clutter}
    for _ in range(MAX_DRAWS):
        boxes, bounds, start, goal, leg = draw[spec.kind](rng, spec)
        if spec.snap > 0:  # goal - start on the planner's rest lattice (see SceneSpec)
            goal = start + np.round((goal - start) / spec.snap) * spec.snap
        if _valid(boxes, bounds, start, goal, spec):
            name = f"{spec.kind.value}_{spec.seed}"
            observers = _observers(rng, boxes, bounds, start, goal, spec)
            world = World(name=name, bounds=bounds, obstacles=tuple(boxes), walls=False,
                          description=f"generated: {spec}", start=start,
                          goals={"goal": goal}, observers=observers)
            return Scene(spec, world, start, goal, leg)
    raise GeneratorError(f"{spec.kind.value} seed {spec.seed}: no scene with a free, connected "
                         f"start and goal in {MAX_DRAWS} draws")


def scene_set(kinds, seeds, **spec) -> list[Scene]:
    """One scene per seed and kind (seed-major), with the same other spec fields."""
    return [generate(SceneSpec(SceneKind(k), int(s), **spec)) for s in seeds for k in kinds]


# ------------------------------------------------------------------------------ kinds
def _lwall(rng, spec: SceneSpec):
    la, lb = rng.uniform(3.0, 6.0), rng.uniform(1.5, 3.5)
    h = rng.uniform(1.5, 2.2)
    z = -rng.uniform(0.8, 1.2)
    # local frame (u, w): leg A along u at w in [0, t]; leg B along w at A's far end
    legs = [((0.0, 0.0), (la, WALL_T)), ((la - WALL_T, WALL_T), (la, WALL_T + lb))]
    e0, e1 = rng.uniform(0.5, 1.5, size=2)
    off = spec.route_offset
    if rng.random() < 0.5:  # past leg A, on its outer side (w < 0)
        route = ((-e0, -off), (la + e1, -off))
        along = 0
    else:  # past leg B, outer side (u > la); A's end face is flush with B's outer face
        route = ((la + off, -e0), (la + off, WALL_T + lb + e1))
        along = 1
    if rng.random() < 0.5:
        route = route[::-1]
    # one of the 8 axis-aligned symmetries: a signed permutation of (u, w) -> (n, e)
    perm = rng.permutation(2)
    sign = rng.choice([-1.0, 1.0], size=2)
    M = np.zeros((2, 2))
    M[perm, [0, 1]] = sign

    def to_ne(p):
        return M @ np.asarray(p, float)

    boxes = []
    for i, (lo, hi) in enumerate(legs):
        a, b = to_ne(lo), to_ne(hi)
        boxes.append(Box(f"leg{'AB'[i]}", np.r_[np.minimum(a, b), -h], np.r_[np.maximum(a, b),
                                                                            0.0]))
    start, goal = np.r_[to_ne(route[0]), z], np.r_[to_ne(route[1]), z]
    pts = np.array([b.min[:2] for b in boxes] + [b.max[:2] for b in boxes]
                   + [start[:2], goal[:2]])
    shift = CAGE_MARGIN - pts.min(axis=0)
    size = pts.max(axis=0) - pts.min(axis=0) + 2 * CAGE_MARGIN
    boxes = [Box(b.name, b.min + np.r_[shift, 0.0], b.max + np.r_[shift, 0.0]) for b in boxes]
    start, goal = start + np.r_[shift, 0.0], goal + np.r_[shift, 0.0]
    bounds = Box("bounds", np.array([0.0, 0.0, CEILING]), np.r_[size, 0.0])
    return boxes, bounds, start, goal, boxes[along]


def _room(rng, spec: SceneSpec):
    L, W = rng.uniform(8.0, 14.0), rng.uniform(6.0, 10.0)
    if rng.random() < 0.5:
        L, W = W, L
    size = np.array([L, W])
    t = ROOM_T
    boxes = [
        Box("wall_s", np.array([0, 0, CEILING]), np.array([t, W, 0])),
        Box("wall_n", np.array([L - t, 0, CEILING]), np.array([L, W, 0])),
        Box("wall_w", np.array([0, 0, CEILING]), np.array([L, t, 0])),
        Box("wall_e", np.array([0, W - t, CEILING]), np.array([L, W, 0])),
    ]
    ax = int(size.argmax())  # the partition cuts the long side
    o = 1 - ax
    cut = rng.uniform(0.4, 0.6) * size[ax]
    door_w = rng.uniform(1.5, 2.2)  # narrower doors defeat the 0.25 m lattice (tested)
    door0 = rng.uniform(t + 0.3, size[o] - t - 0.3 - door_w)

    def box(name, a_lo, a_hi, o_lo, o_hi, z_lo, z_hi):
        lo, hi = np.zeros(3), np.zeros(3)
        lo[ax], hi[ax], lo[o], hi[o] = a_lo, a_hi, o_lo, o_hi
        lo[2], hi[2] = z_lo, z_hi
        return Box(name, lo, hi)

    half = t / 2
    boxes += [
        box("partition_a", cut - half, cut + half, 0, door0, CEILING, 0.0),
        box("partition_b", cut - half, cut + half, door0 + door_w, size[o], CEILING, 0.0),
        box("lintel", cut - half, cut + half, door0, door0 + door_w, CEILING, -2.1),
    ]
    z = -rng.uniform(1.2, 1.6)
    pts = []
    for lo_a, hi_a in ((t + 0.6, cut - half - 0.6), (cut + half + 0.6, size[ax] - t - 0.6)):
        p = np.zeros(3)
        p[ax] = rng.uniform(lo_a, hi_a)
        p[o] = rng.uniform(t + 0.6, size[o] - t - 0.6)
        p[2] = z
        pts.append(p)
    for i in range(int(rng.integers(0, 3))):  # furniture
        c = rng.uniform([t, t], size - t)
        half_fp = rng.uniform(0.2, 0.6, size=2)
        hgt = rng.uniform(0.5, 1.2)
        boxes.append(Box(f"furniture{i}", np.r_[c - half_fp, -hgt], np.r_[c + half_fp, 0.0]))
    if rng.random() < 0.5:
        pts = pts[::-1]
    bounds = Box("bounds", np.array([0.0, 0.0, CEILING]), np.r_[size, 0.0])
    return boxes, bounds, pts[0], pts[1], None


def _clutter(rng, spec: SceneSpec):
    size = np.array([rng.uniform(10.0, 14.0), rng.uniform(7.0, 10.0)])
    z = -rng.uniform(0.8, 1.2)
    start = np.r_[1.0, rng.uniform(1.0, size[1] - 1.0), z]
    goal = np.r_[size[0] - 1.0, rng.uniform(1.0, size[1] - 1.0), z]
    boxes = []
    for i in range(int(rng.integers(3, 8))):
        c = rng.uniform([1.5, 0.5], size - [1.5, 0.5])
        half_fp = rng.uniform(0.2, 0.75, size=2)
        hgt = rng.uniform(0.8, 2.5)
        boxes.append(Box(f"box{i}", np.r_[c - half_fp, -hgt], np.r_[c + half_fp, 0.0]))
    if rng.random() < 0.5:
        start, goal = goal, start
    bounds = Box("bounds", np.array([0.0, 0.0, CEILING]), np.r_[size, 0.0])
    return boxes, bounds, start, goal, None


# ------------------------------------------------------------------------------ checks
def clearance(boxes, p) -> np.ndarray:
    """Distance (K,) m from each point to the nearest box (inf without boxes)."""
    p = np.atleast_2d(p)
    if not boxes:
        return np.full(len(p), np.inf)
    return np.min(np.stack([b.distance(p) for b in boxes]), axis=0)


def free_voxels(boxes, bounds: Box, radius: float, res: float = REACH_RES):
    """Centres (nx, ny, nz, 3) of a ``res`` grid over the bounds, and which are free: the ball
    of ``radius`` misses every box and stays inside the bounds."""
    axes = [np.arange(lo + res / 2, hi, res) for lo, hi in zip(bounds.min, bounds.max,
                                                                 strict=True)]
    c = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
    flat = c.reshape(-1, 3)
    ok = (clearance(boxes, flat) > radius) & bounds.contains(flat, -radius)
    return c, ok.reshape(c.shape[:3])


def connected(boxes, bounds: Box, radius: float, a, b) -> bool:
    """Whether free voxels (``free_voxels``) join the voxels of a and b (6-connected)."""
    c, free = free_voxels(boxes, bounds, radius)
    labels, _ = ndimage.label(free)
    res = REACH_RES

    def label_at(p):
        idx = np.clip(np.floor((np.asarray(p) - bounds.min) / res).astype(int), 0,
                      np.array(free.shape) - 1)
        return labels[tuple(idx)]

    la, lb = label_at(a), label_at(b)
    return bool(la != 0 and la == lb)


def _valid(boxes, bounds, start, goal, spec: SceneSpec) -> bool:
    need = spec.vehicle_radius + spec.min_clearance
    ends = np.array([start, goal])
    if np.any(clearance(boxes, ends) < need) or not np.all(bounds.contains(ends, -need)):
        return False
    return connected(boxes, bounds, spec.vehicle_radius, start, goal)


def _observers(rng, boxes, bounds, start, goal, spec: SceneSpec) -> tuple[Observer, ...]:
    out = []
    for _ in range(200 * spec.observers):
        if len(out) == spec.observers:
            break
        p = rng.uniform(bounds.min + 0.5, bounds.max - 0.5)
        p[2] = -rng.uniform(1.0, 2.0)
        far = min(np.linalg.norm(p - start), np.linalg.norm(p - goal)) >= 2.0
        if far and clearance(boxes, p)[0] > 0.3:
            out.append(Observer(p, name=f"observer{len(out)}"))
    return tuple(out)
