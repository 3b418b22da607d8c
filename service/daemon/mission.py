"""What is flown: the waypoints in order, their holds, and what happens after the last (sans-I/O).

    m = Mission(waypoints, at_end, start_ned)
    m.goal                        the goal now (None: the mission is over)
    m.arrived(now) -> bool        at the goal: True once its hold is over and the next is set
    m.finished                    every waypoint done (``at_end`` says what then)

``at_end``: hold (stay at the last goal), land (land there), return (fly back to the start,
then land).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

import numpy as np


class AtEnd(Enum):
    HOLD = "hold"
    LAND = "land"
    RETURN = "return"


@dataclass
class Mission:
    waypoints: list[tuple[np.ndarray, float]]  # (goal NED m, hold s)
    at_end: AtEnd = AtEnd.HOLD
    start_ned: np.ndarray | None = None  # where ``return`` flies back to
    index: int = 0
    _arrived_at: float | None = None
    _returning: bool = False
    log: list[str] = field(default_factory=list)

    @property
    def goal(self) -> np.ndarray | None:
        if self._returning:
            return self.start_ned
        if self.index < len(self.waypoints):
            return self.waypoints[self.index][0]
        return None

    @property
    def finished(self) -> bool:
        return self.goal is None or (self._returning and self._arrived_at is not None)

    def arrived(self, now: float) -> bool:
        """Called every tick the vehicle is at the goal; True when the goal moved on."""
        if self.finished:
            return False
        if self._arrived_at is None:
            self._arrived_at = now
        hold = 0.0 if self._returning else self.waypoints[self.index][1]
        if now - self._arrived_at < hold:
            return False
        if self._returning:
            return False  # back at the start: finished (the caller lands)
        self.index += 1
        self._arrived_at = None
        if self.index >= len(self.waypoints) and self.at_end is AtEnd.RETURN and \
                self.start_ned is not None:  # fmt: skip
            self._returning = True
        return True

    def left_goal(self) -> None:
        """The vehicle is no longer at the goal: a hold in progress starts again."""
        if not (self._returning and self._arrived_at is not None):
            self._arrived_at = None
