"""Fixed-rate deadlines on a monotonic clock, with lateness and misses counted (sans-I/O).

    p = Periodic(rate_hz, start)
    if p.due(now): late = p.fire(now)     lateness of this firing, s
    p.next_at                             when it is next due

Deadlines are start + k / rate: a late firing does not shift the ones after it. A firing later
than one period has missed the deadlines it skipped; they are counted in ``missed`` and not run
(a backlog of guidance ticks would only fly stale plans).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np


@dataclass
class Periodic:
    rate_hz: float
    start: float = 0.0
    fired: int = 0
    missed: int = 0
    _k: int = 0

    @property
    def period(self) -> float:
        return 1.0 / self.rate_hz

    @property
    def next_at(self) -> float:
        return self.start + self._k * self.period

    def due(self, now: float) -> bool:
        return now >= self.next_at - 1e-9

    def fire(self, now: float) -> float:
        late = max(now - self.next_at, 0.0)
        skipped = int(math.floor(late / self.period + 1e-9))
        self.missed += skipped
        self._k += 1 + skipped
        self.fired += 1
        return late

    def restart(self, now: float) -> None:
        self.start, self._k = now, 0


@dataclass
class Figures:
    """A bounded record of one measured quantity (s), with the figures a log line reports."""

    keep: int = 100_000
    values: deque = field(default_factory=deque)

    def add(self, v: float) -> None:
        self.values.append(float(v))
        if len(self.values) > self.keep:
            self.values.popleft()

    def summary(self, last: int | None = None) -> dict:
        v = np.asarray(list(self.values)[-last:] if last else list(self.values), float)
        if not len(v):
            return {"n": 0}
        return {"n": int(len(v)), "median_ms": round(float(np.median(v)) * 1e3, 3),
                "p99_ms": round(float(np.percentile(v, 99)) * 1e3, 3),
                "max_ms": round(float(v.max()) * 1e3, 3)}
