"""Convex regions around the vehicle (thesis chapter 5): ``generate_region`` and its results."""

from guidance import lazy_attributes

# name -> defining module, imported on first use (guidance.lazy_attributes)
_LAZY = {
    "DEFAULT_METHOD": "guidance.corridor.generate",
    "generate_region": "guidance.corridor.generate",
    "RegionKeeper": "guidance.corridor.keeper",
    "Ellipsoid": "guidance.corridor.result",
    "Failure": "guidance.corridor.result",
    "FailureReason": "guidance.corridor.result",
    "Method": "guidance.corridor.result",
    "RegionResult": "guidance.corridor.result",
    "StageConstraints": "guidance.corridor.stage",
    "stage_constraints": "guidance.corridor.stage",
}


__getattr__, __dir__ = lazy_attributes(__name__, _LAZY)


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
