"""Figures of a closed-loop flight, shared by the scenarios and the service's SITL flight.

SolveStats     median, 90th percentile and maximum of per-solve (or per-tick) wall times, ms
FlightOutcome  ``reached`` and ``min_clearance`` of a flight record that has ``time_to_goal``
               (s, None: never arrived) and ``clearance`` (K,) m beyond the vehicle radius
               (common.world.box_clearance)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SolveStats:
    """Per-solve wall times of one run, ms."""

    median: float
    p90: float
    max: float

    @staticmethod
    def of(times_s: np.ndarray) -> SolveStats:
        ms = 1e3 * np.asarray(times_s)
        return SolveStats(float(np.median(ms)), float(np.percentile(ms, 90)), float(ms.max()))


class FlightOutcome:
    """``reached`` and ``min_clearance`` of a flight record with ``time_to_goal`` (s, None:
    never arrived) and ``clearance`` (K,) m to the boxes beyond the vehicle radius."""

    time_to_goal: float | None
    clearance: np.ndarray

    @property
    def reached(self) -> bool:
        return self.time_to_goal is not None

    @property
    def min_clearance(self) -> float:
        return float(self.clearance.min())
