"""The obstacle map as layers: a static world underneath, one layer per map subscription on top.

The decoded cloud -> map path (what the daemon wires; every step but the last is off the tick):

    zenoh sample --(service/zenoh_bridge.py, zenoh's thread)--> payload kind, decode, checks
        (protocol/map_payload.py: malformed, oversized, non-finite refused with a reason)
    --> MapMessage(layer, cloud) --(service/map_updater.py, its worker thread)-->
    MapLayers.apply(layer, cloud.points, cloud.frame_id, now)   frame -> NED, crop, voxel dedup,
                                                                 budget; or MapRefused(reason)
    --> MapLayers.compose() -> a new ObstacleMap (points, KD-tree, voxels, distance field built
        once, never changed afterwards)
    --> the daemon swaps its reference on its next tick (a reference assignment is atomic);
        changed_box(old, new) gives the voxels whose occupancy changed, for LPA*.

Layers
    base     an ObstacleMap (a world file's, or an empty one of the flight volume): its points and
             solid voxels lie under every composition, so no layer can remove the world's boxes
    REPLACE  the layer is the latest cloud (a full map from a mapping node)
    ADD      clouds accumulate (scans)
    Either way a layer keeps at most one point per voxel of ``voxel`` m (default: the map's
    resolution; the newest point of a voxel wins and counts as new again), drops points farther
    than ``crop_margin`` m outside the map's bounds (they could never touch the flight volume's
    grid) and holds at most ``budget`` points, oldest dropped first (a REPLACE cloud over budget
    keeps its last points). So a publisher sending the same map forever holds the point count,
    and the memory, of one copy.

``MapLayers`` is plain sans-I/O state: not thread-safe; one owner (the updater's thread) calls
``apply`` and ``compose``. ``compose`` returns a fresh map each time; the caller may hand it to
another thread once it stops touching it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from guidance.errors import InvalidInputError
from guidance.map_frames import Frames
from guidance.obstacle_map import ObstacleMap, VoxelBox

_KEY_BITS = 21  # voxel index per axis packed in 21 bits: +-2^20 voxels (+-105 km at 0.1 m)
_KEY_OFFSET = 1 << (_KEY_BITS - 1)


class MapRefused(InvalidInputError):
    """A cloud not applied; the message is the reason (the last good map stays)."""


class LayerMode(Enum):
    REPLACE = "replace"
    ADD = "add"


@dataclass(frozen=True)
class LayerConfig:
    """One map subscription's layer: ``budget`` points at most, deduplicated per ``voxel`` m."""

    name: str
    mode: LayerMode = LayerMode.REPLACE
    budget: int = 500_000
    voxel: float | None = None
    crop_margin: float = 1.0

    def __post_init__(self) -> None:
        if not self.name:
            raise InvalidInputError("layer: a name is needed")
        try:
            object.__setattr__(self, "mode", LayerMode(self.mode))
        except ValueError:
            raise InvalidInputError(f"layer {self.name}: mode {self.mode!r}; expected "
                                    f"{[m.value for m in LayerMode]}") from None
        if not isinstance(self.budget, int) or self.budget < 1:
            raise InvalidInputError(f"layer {self.name}: budget {self.budget!r}; expected an "
                                    "integer >= 1 (points)")
        if self.voxel is not None and not (np.isfinite(self.voxel) and self.voxel > 0):
            raise InvalidInputError(f"layer {self.name}: voxel {self.voxel!r}; expected > 0 m")
        if not (np.isfinite(self.crop_margin) and self.crop_margin >= 0):
            raise InvalidInputError(f"layer {self.name}: crop_margin {self.crop_margin!r}; "
                                    "expected >= 0 m")


@dataclass(frozen=True)
class LayerChange:
    """What one ``apply`` did: points received, kept after crop and dedup, the layer's size,
    points the budget dropped."""

    layer: str
    received: int
    cropped: int
    kept: int
    layer_points: int
    dropped: int


@dataclass
class LayerStats:
    """Counters of one layer (what ``state`` reports)."""

    points: int = 0
    accepted: int = 0
    refused: int = 0
    last_reason: str = ""
    updated_at: float | None = None
    refused_at: float | None = None


@dataclass
class _Layer:
    config: LayerConfig
    voxel: float
    points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    keys: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    stats: LayerStats = field(default_factory=LayerStats)

    def voxel_keys(self, points: np.ndarray) -> np.ndarray:
        idx = np.floor(points / self.voxel).astype(np.int64) + _KEY_OFFSET
        idx = np.clip(idx, 0, (1 << _KEY_BITS) - 1)
        return (idx[:, 0] << (2 * _KEY_BITS)) | (idx[:, 1] << _KEY_BITS) | idx[:, 2]

    def take(self, points: np.ndarray) -> tuple[int, int]:
        """Merge ``points`` (NED, cropped); return (kept after dedup, dropped by the budget)."""
        keys = self.voxel_keys(points)
        # the last point of each voxel, in arrival order
        _, first_of_reversed = np.unique(keys[::-1], return_index=True)
        last = np.sort(len(keys) - 1 - first_of_reversed)
        points, keys = points[last], keys[last]
        if self.config.mode is LayerMode.ADD and len(self.keys):
            older = ~np.isin(self.keys, keys, assume_unique=True)
            points = np.concatenate([self.points[older], points])
            keys = np.concatenate([self.keys[older], keys])
        over = max(len(keys) - self.config.budget, 0)
        self.points, self.keys = points[over:], keys[over:]
        return len(last), over


class MapLayers:
    """A base map plus one layer per configured subscription (see the module docstring)."""

    def __init__(self, base: ObstacleMap, layers: list[LayerConfig], frames: Frames | None = None):
        if not isinstance(base, ObstacleMap):
            raise InvalidInputError(f"base: expected an ObstacleMap, got {type(base).__name__}")
        names = [c.name for c in layers]
        if len(set(names)) != len(names):
            raise InvalidInputError(f"layers: names must differ, got {names}")
        self.base, self.frames = base, frames or Frames()
        self._base_points, self._base_solid = base.points.copy(), base.solid
        self._layers = {c.name: _Layer(c, c.voxel or base.resolution) for c in layers}
        self.version = 0  # counts applied clouds: compose() when it moved

    @property
    def names(self) -> list[str]:
        return list(self._layers)

    def mode(self, layer: str) -> LayerMode:
        return self._layer(layer).config.mode

    def stats(self) -> dict[str, LayerStats]:
        return {n: LayerStats(**vars(layer.stats)) for n, layer in self._layers.items()}

    def points(self, layer: str) -> np.ndarray:
        """The layer's points (NED m, oldest first), a read-only view."""
        view = self._layer(layer).points.view()
        view.flags.writeable = False
        return view

    def _layer(self, name: str) -> _Layer:
        if name not in self._layers:
            raise MapRefused(f"layer {name!r} is not configured (layers: {self.names})")
        return self._layers[name]

    def refuse(self, layer: str, reason: str, now: float) -> None:
        """Count a cloud refused before it got here (a payload the codec refused)."""
        stats = self._layer(layer).stats
        stats.refused += 1
        stats.last_reason, stats.refused_at = reason, now

    def apply(self, layer: str, points, frame_id: str, now: float) -> LayerChange:
        """One cloud (N, 3) in ``frame_id`` into ``layer``; MapRefused leaves everything as it was
        (the refusal is counted)."""
        target = self._layer(layer)
        try:
            pts = np.asarray(points, dtype=np.float64)
            if pts.size == 0:
                pts = pts.reshape(0, 3)
            if pts.ndim != 2 or pts.shape[1] != 3:
                raise MapRefused(f"points: expected shape (N, 3), got {pts.shape}")
            if not np.all(np.isfinite(pts)):
                raise MapRefused("points: NaN or infinite coordinates")
            try:
                ned = self.frames.to_ned(frame_id, pts)
            except InvalidInputError as exc:
                raise MapRefused(str(exc)) from None
        except MapRefused as exc:
            self.refuse(layer, str(exc), now)
            raise
        m = target.config.crop_margin
        inside = np.all((ned >= self.base.bounds_min - m) & (ned <= self.base.bounds_max + m), 1)
        kept, dropped = target.take(ned[inside])
        stats = target.stats
        stats.points, stats.accepted, stats.updated_at = len(target.points), stats.accepted + 1, now
        self.version += 1
        return LayerChange(layer, len(pts), int((~inside).sum()), kept, len(target.points),
                           dropped)

    def compose(self) -> ObstacleMap:
        """A new ObstacleMap: the base's points and solid voxels, then every layer's points."""
        parts = [self._base_points] + [layer.points for layer in self._layers.values()]
        b = self.base
        return ObstacleMap(np.concatenate(parts), b.bounds_min, b.bounds_max,
                           resolution=b.resolution, vehicle_radius=b.vehicle_radius,
                           solid=self._base_solid)


def changed_box(old: ObstacleMap, new: ObstacleMap) -> VoxelBox:
    """The voxels whose occupancy differs between two maps of one grid (for LPA*'s repair)."""
    a, b = old.grid, new.grid
    if a.shape != b.shape or a.resolution != b.resolution or not np.array_equal(a.origin, b.origin):
        raise InvalidInputError("changed_box: the maps have different grids")
    return VoxelBox.bounding(np.argwhere(old.occupied != new.occupied))
