"""Convex regions around the vehicle (thesis chapter 5): ``generate_region`` and its results."""

import importlib

# name -> defining module, imported on first use (PEP 562), so that importing one name loads
# only what it needs (why: a one-shot command should not pay for kernels and scipy modules it
# never calls; measured in benchmarks/bench_startup.py).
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


def __getattr__(name: str):
    if name not in _LAZY:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(_LAZY[name]), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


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
