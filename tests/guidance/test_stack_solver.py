"""The stack on the exact QP (StackSettings.mpc_solver = DAQP) against the fast MPC."""

from dataclasses import replace

import numpy as np
import pytest

from guidance.errors import InvalidInputError
from guidance.scenarios.lwall import LwallConfig, Variant, fly
from guidance.stack import MpcSolver, StackSettings


def test_an_unknown_solver_is_refused_by_name():
    with pytest.raises(InvalidInputError, match="mpc_solver"):
        StackSettings(mpc_solver="qpoases")


@pytest.mark.slow
def test_the_exact_qp_flies_the_open_goal_as_the_fast_mpc_does():
    cfg = LwallConfig()
    runs = {s: fly("open", Variant.FULL, config=replace(cfg, stack=replace(
        cfg.stack, mpc_solver=s))) for s in (MpcSolver.FAST, MpcSolver.DAQP)}  # fmt: skip
    for run in runs.values():
        assert run.reached and run.min_clearance > 0.0
        assert set(run.statuses) == {"ok"}, run.statuses
    fast, exact = runs[MpcSolver.FAST], runs[MpcSolver.DAQP]
    # the fast MPC is the exact MPC's barrier approximation, on the same plan and corridors:
    # the flights arrive within a tick of each other
    assert abs(fast.time_to_goal - exact.time_to_goal) <= cfg.stack.dt + 1e-9
    n = min(len(fast.pos_ned), len(exact.pos_ned))
    gap = np.linalg.norm(fast.pos_ned[:n] - exact.pos_ned[:n], axis=1).max()
    # within the corridor's own allowance (1 cm) of each other at every tick (0.3 mm here)
    assert gap < cfg.stack.region_allowance, gap
