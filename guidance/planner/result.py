"""Typed outcomes of a search: failures are values, never exceptions."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

from guidance.planner.trajectory import CostTerms, Trajectory


class PlanStatus(Enum):
    OK = "ok"
    NO_PATH = "no_path"  # the reachable graph was exhausted (or the relaxed field says so)
    EXPANSION_CAP = "expansion_cap"
    TIME_CAP = "time_cap"
    START_IN_COLLISION = "start_in_collision"
    GOAL_IN_COLLISION = "goal_in_collision"
    GOAL_OUT_OF_BOUNDS = "goal_out_of_bounds"
    START_OUT_OF_BOUNDS = "start_out_of_bounds"


@dataclass
class SearchResult:
    """A graph search's outcome. ``path`` is [(node, input index of the edge out of it), ...]
    ending with (goal node, -1); empty unless status is OK."""

    status: PlanStatus
    cost: float = float("inf")
    path: list = field(default_factory=list)
    expansions: int = 0
    generated: int = 0
    elapsed: float | None = None  # s, measured with the caller's clock (None without one)


@dataclass(frozen=True)
class PlanResult:
    """A plan: trajectory and cost terms when OK, else the reason and a message."""

    status: PlanStatus
    message: str
    trajectory: Trajectory | None = None
    cost: CostTerms | None = None
    expansions: int = 0
    generated: int = 0
    plan_time: float | None = None  # s, search only (caller's clock)
    heuristic_time: float | None = None  # s, building the goal's distance field
    search: SearchResult | None = None

    @property
    def ok(self) -> bool:
        return self.status is PlanStatus.OK
