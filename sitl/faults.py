"""Seeded link impairments: packet loss, fixed latency and jitter.

A ``LinkFaults`` is a delay line: ``push(item, now)`` either drops the item (probability
``loss``) or schedules it for ``now + latency + U(0, jitter)``; ``pop_due(now)`` returns the
items whose delivery time has come, in delivery order (jitter may reorder, as UDP does).
Deterministic: one ``numpy`` generator seeded at construction.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from common.validate import check_fields


@dataclass(frozen=True)
class FaultConfig:
    loss: float = 0.0  # probability that an item is dropped, 0..1
    latency_s: float = 0.0  # fixed delay [s]
    jitter_s: float = 0.0  # extra delay uniform in [0, jitter_s] [s]

    def __post_init__(self):
        if not 0.0 <= self.loss <= 1.0:
            raise ValueError(f"loss: expected a probability 0..1, got {self.loss}")
        check_fields(self, ValueError, non_negative=("latency_s", "jitter_s"))

    @property
    def perfect(self) -> bool:
        return self.loss == 0.0 and self.latency_s == 0.0 and self.jitter_s == 0.0


class LinkFaults:
    def __init__(self, config: FaultConfig = FaultConfig(), seed: int = 0):
        self.config = config
        self._rng = np.random.default_rng(seed)
        self._heap: list[tuple[float, int, Any]] = []
        self._count = 0
        self.dropped = 0
        self.delivered = 0

    def push(self, item: Any, now: float) -> None:
        c = self.config
        if c.loss > 0.0 and self._rng.random() < c.loss:
            self.dropped += 1
            return
        delay = c.latency_s + (self._rng.random() * c.jitter_s if c.jitter_s > 0 else 0.0)
        heapq.heappush(self._heap, (now + delay, self._count, item))
        self._count += 1

    def pop_due(self, now: float) -> list[Any]:
        if not self._heap or self._heap[0][0] > now + 1e-9:
            return []
        out = []
        while self._heap and self._heap[0][0] <= now + 1e-9:  # exact instants are due
            out.append(heapq.heappop(self._heap)[2])
        self.delivered += len(out)
        return out

    def next_time(self) -> float:
        return self._heap[0][0] if self._heap else math.inf

    def __len__(self) -> int:
        return len(self._heap)
