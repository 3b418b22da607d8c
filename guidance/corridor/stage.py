"""A region as the FMPC's stage constraints on the 12-state (thesis (2.5)-(2.6), (2.36)).

Position is x[0:3] (guidance.model.POS), so a region A p <= b becomes Fx x + Fu u <= f with
Fx = [A, 0] and Fu = 0; the soft rows (5.45)-(5.47) likewise. The same rows serve as the
terminal constraint Ff x <= ff. A region without rows (a failure other than an empty
cloud) is refused: no rows would mean no obstacles; keep the last good region instead.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from guidance.corridor.result import RegionResult
from guidance.errors import InvalidInputError
from guidance.model import N_INPUT, N_STATE, POS


@dataclass(frozen=True)
class StageConstraints:
    Fx: np.ndarray  # (l, n)
    Fu: np.ndarray  # (l, m)
    f: np.ndarray  # (l,)
    Ff: np.ndarray  # (l, n) terminal
    ff: np.ndarray  # (l,)
    Fx_soft: np.ndarray  # (ls, n)
    Fu_soft: np.ndarray  # (ls, m)
    f_soft: np.ndarray  # (ls,)
    Ff_soft: np.ndarray  # (ls, n) terminal
    ff_soft: np.ndarray  # (ls,)

    def problem_fields(self) -> dict[str, np.ndarray]:
        """These rows as ``MpcProblem`` keyword arguments (stack them with other limits first
        when there are any)."""
        return {
            k: getattr(self, k)
            for k in (
                "Fx",
                "Fu",
                "f",
                "Ff",
                "ff",
                "Fx_soft",
                "Fu_soft",
                "f_soft",
                "Ff_soft",
                "ff_soft",
            )
        }


def stage_constraints(
    region: RegionResult, n_state: int = N_STATE, n_input: int = N_INPUT
) -> StageConstraints:
    if len(region.b) == 0:
        raise InvalidInputError(
            f"region: has no rows ({region.reason}); keep the last good one (RegionKeeper)"
        )

    def lift(A: np.ndarray) -> np.ndarray:
        F = np.zeros((len(A), n_state))
        F[:, POS] = A
        return F

    Fx = lift(region.A)
    Fx_soft = lift(region.A_soft)
    return StageConstraints(
        Fx=Fx,
        Fu=np.zeros((len(Fx), n_input)),
        f=region.b.copy(),
        Ff=Fx.copy(),
        ff=region.b.copy(),
        Fx_soft=Fx_soft,
        Fu_soft=np.zeros((len(Fx_soft), n_input)),
        f_soft=region.b_soft.copy(),
        Ff_soft=Fx_soft.copy(),
        ff_soft=region.b_soft.copy(),
    )
