"""Convex regions around the vehicle (thesis chapter 5): ``generate_region`` and its results."""

from guidance.corridor.generate import DEFAULT_METHOD, generate_region
from guidance.corridor.keeper import RegionKeeper
from guidance.corridor.result import Ellipsoid, Failure, FailureReason, Method, RegionResult
from guidance.corridor.stage import StageConstraints, stage_constraints

__all__ = [
    "DEFAULT_METHOD",
    "Ellipsoid",
    "Failure",
    "FailureReason",
    "Method",
    "RegionKeeper",
    "RegionResult",
    "StageConstraints",
    "generate_region",
    "stage_constraints",
]
