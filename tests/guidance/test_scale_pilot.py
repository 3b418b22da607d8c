"""The stack's goal moved on ahead of the vehicle (``set_goal(..., keep_plan=True)``, what
guidance/scale/pilot.py does at each new local goal): the plan in hand is flown until the new
goal's arrives, where a plain ``set_goal`` holds meanwhile (the reference: the same stack, the
same ticks, without keep_plan)."""

import numpy as np
import pytest

from common.world import load_world
from guidance.model import N_STATE, POS
from guidance.stack import GuidanceStack, StackStatus


@pytest.mark.parametrize("keep", [True, False])
def test_keep_plan_flies_the_old_plan_until_the_new_one_comes(keep):
    world = load_world("lwall_cage")
    stack = GuidanceStack(world, plan_inline=False)
    x = np.zeros(N_STATE)
    x[POS] = world.start
    stack.set_goal(world.goal("open"), 0.0)
    stack.tick(x, 0.0)
    job = stack.take_plan_job()
    assert stack.finish_plan(job, job.run())
    first = stack.plan
    assert first is not None and stack.tick(x, 0.1).status is StackStatus.OK
    stack.set_goal(world.goal("hidden"), 0.2, keep_plan=keep)
    out = stack.tick(x, 0.2)
    job = stack.take_plan_job()
    assert job is not None and np.array_equal(job.goal_ned, world.goal("hidden"))
    if keep:  # still flying the first plan, toward where it goes
        assert out.plan is first and out.status is StackStatus.OK
        assert not np.allclose(out.reference_ned[-1], world.start)
    else:  # holding where it is while the new goal is planned
        assert out.plan is None and out.status is StackStatus.NO_PLAN
        assert np.allclose(out.reference_ned, world.start)
    assert stack.finish_plan(job, job.run())
    assert stack.plan is not first and stack.tick(x, 0.3).plan is stack.plan
