"""Map messages -> a composed ObstacleMap, off the tick, on one worker thread.

    updater = MapUpdater(MapLayers(base, [s.layer for s in subscriptions], frames))
    updater.start()
    bridge = ZenohBridge(..., on_map=updater.submit)      # submit: from any thread, never blocks
    ...
    composed = updater.take()     # on the tick: the newest map not taken yet, or None
    if composed: stack <- composed.map (a reference swap), composed.changed for LPA*
    updater.close()               # bounded

Pending messages coalesce while a build runs: a REPLACE layer keeps only its newest cloud, an
ADD layer its newest ``pending_add`` clouds (older scans are dropped and counted), so memory is
bounded however fast maps arrive, and a burst pays for one build. Refused payloads (a
``MapMessage`` with an ``error``) and clouds MapLayers refuses are counted per layer with their
reason; the last good map stays. ``on_ready(ComposedMap)`` (optional) is called on the worker
thread after each build: hand over only (``loop.call_soon_threadsafe``). ``min_interval`` s
between the starts of two builds (messages arriving meanwhile coalesce as above): a mapping
node at 10 Hz then costs at most one build per interval, so the updater cannot take the
interpreter from the tick back to back (a build holds it for most of 0.2-0.3 s at 100k points,
benchmarks/results/map_ticks.json).

A REPLACE cloud equal to the last one its layer took (same frame, same points) changes nothing
and is not built (counted in ``unchanged``): a mapper republishing its map once a second cost a
100-350 ms build each time (the distance transform holds the GIL), and the tick waited for it
(docs/decisions.md, demo tick misses). A build also makes the map's KD-tree here, off the tick.
``site`` (site mode): clouds are turned into NED and handed to it (the site map's worker)
instead of being composed.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from guidance.map_layers import LayerMode, LayerStats, MapLayers, MapRefused, changed_box
from guidance.obstacle_map import ObstacleMap, VoxelBox
from service.worker_thread import WorkerThread
from service.zenoh_bridge import MapMessage


@dataclass(frozen=True)
class ComposedMap:
    """One build: the map, what changed since the previous build, and its figures."""

    map: ObstacleMap
    version: int  # MapLayers.version it was built from
    changed: VoxelBox  # voxels whose occupancy differs from the previous build's
    built_at: float  # time.monotonic() s, when it was ready
    build_s: float  # the compose() time
    newest_received_at: float | None  # the newest message it includes, time.monotonic() s
    messages: int  # messages applied into it
    layers: dict[str, LayerStats]


class MapUpdater(WorkerThread):
    """See the module docstring; ``take`` and ``stats`` from any thread."""

    def __init__(self, layers: MapLayers, *, pending_add: int = 8, min_interval: float = 0.0,
                 on_ready: Callable[[ComposedMap], None] | None = None,
                 site: Callable[[np.ndarray], None] | None = None) -> None:  # fmt: skip
        if not min_interval >= 0.0:
            raise ValueError(f"min_interval: expected >= 0 s, got {min_interval!r}")
        self.layers = layers
        self.min_interval = float(min_interval)
        self._last_build = -float("inf")
        self.builds = 0
        self._modes = {n: layers.mode(n) for n in layers.names}
        self._pending: dict[str, deque] = {
            n: deque(maxlen=1 if m is LayerMode.REPLACE else pending_add)
            for n, m in self._modes.items()
        }
        self._errors: deque = deque(maxlen=64)
        super().__init__("map-updater")
        self._latest: ComposedMap | None = None
        self._taken = True
        self._previous: ObstacleMap = layers.compose()
        self.coalesced = 0  # messages dropped unapplied because newer ones replaced them
        self.unknown_layer = 0
        self.unchanged = 0  # REPLACE clouds equal to their layer's last: not built
        self._last_replace: dict[str, tuple[str, np.ndarray]] = {}
        self.handled = 0  # messages applied, refused or coalesced: all of them, once idle
        self._stats = layers.stats()
        self._on_ready = on_ready
        self.site = site  # site mode: each cloud, in NED, goes to the site map instead

    def submit(self, msg: MapMessage) -> None:
        """Queue one message (any thread; never blocks on a build)."""
        with self._cond:
            queue = self._pending.get(msg.layer)
            if queue is None:
                self.unknown_layer += 1
                return
            if msg.error is not None:
                if len(self._errors) == self._errors.maxlen:
                    self.handled += 1  # its count is lost, never its effect: nothing applied
                self._errors.append(msg)
            else:
                if len(queue) == queue.maxlen:
                    self.coalesced += 1
                    self.handled += 1
                queue.append(msg)
            self._cond.notify()

    def take(self) -> ComposedMap | None:
        """The newest build not yet taken (None: nothing new since the last ``take``)."""
        with self._cond:
            if self._taken:
                return None
            self._taken = True
            return self._latest

    @property
    def latest(self) -> ComposedMap | None:
        return self._latest

    def layer_stats(self) -> dict[str, LayerStats]:
        """Per-layer counters as of the worker's last pass (refusals included)."""
        with self._cond:
            return dict(self._stats)

    def _drain(self) -> tuple[list[MapMessage], list[MapMessage]]:
        clouds = [m for q in self._pending.values() for m in q]
        for q in self._pending.values():
            q.clear()
        errors = list(self._errors)
        self._errors.clear()
        return sorted(clouds, key=lambda m: m.received_at), errors

    def _same_as_last(self, m: MapMessage) -> bool:
        """A REPLACE cloud equal to the last one its layer took."""
        last = self._last_replace.get(m.layer)
        return last is not None and last[0] == m.cloud.frame_id and \
            np.array_equal(last[1], m.cloud.points)

    def _to_site(self, clouds: list[MapMessage], n_errors: int, now: float) -> None:
        """Site mode (service/daemon/site_source.py): every cloud, turned into NED, is handed to
        the site map's worker (merged there, as a scan: the site map only adds); no compose."""
        for m in clouds:
            try:
                pts = np.asarray(m.cloud.points, float).reshape(-1, 3)
                if not np.all(np.isfinite(pts)):
                    raise ValueError("points: NaN or infinite coordinates")
                ned = self.layers.frames.to_ned(m.cloud.frame_id, pts)
            except ValueError as exc:
                self.layers.refuse(m.layer, str(exc), now)
                continue
            self.site(ned)
        with self._cond:
            self._stats = self.layers.stats()
            self.handled += len(clouds) + n_errors

    def _run(self) -> None:
        while True:
            with self._cond:
                while not self._stop and not self._errors and not any(self._pending.values()):
                    self._cond.wait()
                while not self._stop and (wait := self._last_build + self.min_interval -
                                          time.monotonic()) > 0:
                    self._cond.wait(wait)  # newer messages coalesce meanwhile
                if self._stop:
                    return
                clouds, errors = self._drain()
            now = time.monotonic()
            for m in errors:
                self.layers.refuse(m.layer, m.error, now)
            if self.site is not None:
                self._last_build = time.monotonic()  # paced as the builds are
                self._to_site(clouds, len(errors), now)
                continue
            applied = []
            for m in clouds:
                if self._same_as_last(m):
                    self.unchanged += 1
                    continue
                try:
                    self.layers.apply(m.layer, m.cloud.points, m.cloud.frame_id, now)
                    applied.append(m)
                    if self._modes[m.layer] is LayerMode.REPLACE:
                        self._last_replace[m.layer] = (m.cloud.frame_id, m.cloud.points)
                except MapRefused:
                    pass  # counted by MapLayers with its reason
            if not applied:
                with self._cond:
                    self._stats = self.layers.stats()
                    self.handled += len(clouds) + len(errors)
                continue
            t0 = time.perf_counter()
            self._last_build, self.builds = time.monotonic(), self.builds + 1
            new = self.layers.compose()
            new.tree  # noqa: B018  (built here, not on the first tick that asks for it)
            build_s = time.perf_counter() - t0
            composed = ComposedMap(new, self.layers.version, changed_box(self._previous, new),
                                   time.monotonic(), build_s, max(m.received_at for m in applied),
                                   len(applied), self.layers.stats())
            self._previous = new
            with self._cond:
                self._latest, self._taken = composed, False
                self._stats = composed.layers
                self.handled += len(clouds) + len(errors)
            if self._on_ready is not None:
                self._on_ready(composed)
