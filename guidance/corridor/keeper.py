"""Keep the last good region (thesis 5.3: a discarded sampling reuses the last constraints)."""

from __future__ import annotations

from guidance.corridor.result import RegionResult


class RegionKeeper:
    """``update(result)`` returns ``result`` when it is ok, else the last ok region (or, before
    any, the failure itself). ``last_failure`` keeps the latest failure for logging."""

    def __init__(self) -> None:
        self.region: RegionResult | None = None
        self.last_failure: RegionResult | None = None

    def update(self, result: RegionResult) -> RegionResult:
        if result.ok:
            self.region = result
            return result
        self.last_failure = result
        return self.region if self.region is not None else result
