"""The GuidanceStack's observers: cover modes, set_observers, fields made by the plan job.

The plant is the stack's own linear model (as test_stack.py). References: the planner
configuration the stack hands its job against ``cost.cover_cost`` of the mode; the job's
blurred field against ``guidance.visibility.smooth_rate`` computed apart.
"""

import numpy as np
import pytest

from common.world import Observer, load_world
from guidance.errors import InvalidInputError
from guidance.model import N_STATE, POS
from guidance.planner import CoverMode, PlannerConfig, cover_cost
from guidance.planner.cost import W_SEEN
from guidance.stack import GuidanceStack, PlanTrigger, StackSettings
from guidance.visibility import DetectionModel, smooth_rate


@pytest.fixture(scope="module")
def world():
    return load_world("lwall_watched")


def _x(p) -> np.ndarray:
    x = np.zeros(N_STATE)
    x[POS] = p
    return x


def test_bad_observer_input_is_named(world):
    with pytest.raises(InvalidInputError, match="cover"):
        StackSettings(cover="sideways")
    with pytest.raises(InvalidInputError, match="w_exposure"):
        StackSettings(w_exposure=-1.0)
    with pytest.raises(InvalidInputError, match="exposure_blur"):
        StackSettings(exposure_blur=float("nan"))
    with pytest.raises(InvalidInputError, match="planner.observers"):
        GuidanceStack(world, StackSettings(planner=PlannerConfig(observers=world.observers)))
    stack = GuidanceStack(world)
    with pytest.raises(InvalidInputError, match="observers"):
        stack.set_observers([(7.0, 4.9, -1.0)], 0.0)
    with pytest.raises(InvalidInputError, match="observers"):
        stack.set_observers(world.observers[0], 0.0)
    with pytest.raises(InvalidInputError, match="outside the map grid"):
        stack.set_observers((Observer(position=(50.0, 0.0, -1.0)),), 0.0)
    with pytest.raises(InvalidInputError, match="now"):
        stack.set_observers(world.observers, float("nan"))
    with pytest.raises(InvalidInputError, match="outside the map grid"):
        GuidanceStack(world, observers=(Observer(position=(0.0, -3.0, -1.0)),))
    assert stack.observers == ()  # a refused set leaves the last one


@pytest.mark.parametrize("mode", list(CoverMode))
def test_the_plan_job_costs_what_the_cover_mode_says(world, mode):
    s = StackSettings(cover=mode)
    stack = GuidanceStack(world, s, plan_inline=False, observers=world.observers)
    stack.set_goal(world.goal("north_east"), 0.0)
    stack.tick(_x(world.start), 0.0)
    job = stack.take_plan_job()
    assert job.config.cost == cover_cost(mode, W_SEEN, s.planner.cost)
    assert job.config.observers == tuple(world.observers)
    sight = mode in (CoverMode.SIGHT, CoverMode.BOTH)
    assert (job.exposure_blur is not None) == sight
    tw = s.tactical_weights()
    assert tw.w_obs == (s.w_obs if mode in (CoverMode.WALL, CoverMode.BOTH) else 0.0)
    assert tw.w_exposure == pytest.approx(s.w_exposure * s.dt if sight else 0.0)


def test_wall_cover_plans_with_the_settings_planner_unchanged():
    s = StackSettings()
    assert s.cover is CoverMode.WALL
    assert s.planner_config(()) == s.planner


def test_set_observers_replans_and_the_job_brings_the_field(world):
    s = StackSettings(cover=CoverMode.SIGHT)
    stack = GuidanceStack(world, s, plan_inline=False)
    x = _x(world.start)
    stack.set_goal(world.goal("north_east"), 0.0)
    assert stack.tick(x, 0.0).trigger is PlanTrigger.NEW_GOAL
    job = stack.take_plan_job()
    assert job.exposure_blur is None  # no observers yet: no field wanted
    stack.finish_plan(job, job.run())
    assert stack.exposure is None

    stack.set_observers(world.observers, 0.1)
    assert stack.observers == tuple(world.observers)
    assert stack.tick(x, 0.1).trigger is PlanTrigger.OBSERVERS_CHANGED
    assert stack.exposure is None  # the tick made no field: the job does
    job = stack.take_plan_job()
    assert job.config.observers == tuple(world.observers)
    res = job.run()
    assert res.ok and res.cost.j_seen > 0.0
    assert stack.finish_plan(job, res)
    ref = smooth_rate(job.omap, world.observers, DetectionModel(), s.exposure_blur)
    np.testing.assert_array_equal(stack.exposure.values, ref.values)
    assert stack.tick(x, 0.2).trigger is PlanTrigger.NONE

    # a job made for observers since replaced brings no field; () drops the term at once
    moved = (Observer(position=(9.0, 5.5, -1.0)),)
    stack.set_observers(moved, 0.3)
    stack.tick(x, 0.3)
    job = stack.take_plan_job()
    stack.set_observers((), 0.4)
    assert stack.exposure is None
    stack.finish_plan(job, job.run())
    assert stack.exposure is None
    assert stack.tick(x, 0.5).trigger is PlanTrigger.OBSERVERS_CHANGED


def test_without_the_planner_the_field_is_made_at_once(world):
    s = StackSettings(cover=CoverMode.SIGHT, use_planner=False)
    stack = GuidanceStack(world, s, observers=world.observers)
    assert stack.exposure is not None
    stack.set_observers((), 0.0)
    assert stack.exposure is None
