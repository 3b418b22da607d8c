"""The GuidanceStack's contract: typed statuses, named bad input, the kept region, replanning.

The plant is the discrete linear model the stack predicts with (as in the box scenario), so
the MPC's first predicted state is exactly the next state: the checks on x_pred are residuals.
"""

import numpy as np
import pytest

from common.world import load_world
from guidance.corridor import FailureReason
from guidance.errors import InvalidInputError
from guidance.model import N_STATE, POS, VEL
from guidance.planner import PlanStatus
from guidance.stack import GuidanceStack, HoldReason, PlanTrigger, StackSettings, StackStatus

DT = 0.1


@pytest.fixture(scope="module")
def world():
    return load_world("lwall_cage")


def _start(world) -> np.ndarray:
    x = np.zeros(N_STATE)
    x[POS] = world.start
    return x


def _fly(stack, x, t0, ticks):
    """Close the loop on the linear model for ``ticks`` ticks; returns (x, t, outputs)."""
    m, outs = stack.model, []
    for k in range(ticks):
        out = stack.tick(x, t0 + k * DT)
        outs.append(out)
        x = m.Ad @ x + m.Bd @ out.u + m.w_bar
    return x, t0 + ticks * DT, outs


def test_bad_input_is_named(world):
    with pytest.raises(InvalidInputError, match="T"):
        StackSettings(T=1)
    with pytest.raises(InvalidInputError, match="dt"):
        StackSettings(dt=-0.1)
    with pytest.raises(InvalidInputError, match="w_obs"):
        StackSettings(w_obs=float("nan"))
    with pytest.raises(InvalidInputError, match="obstacles"):
        GuidanceStack("lwall_cage")
    stack = GuidanceStack(world)
    x = _start(world)
    with pytest.raises(InvalidInputError, match="x_est"):
        stack.tick(x[:11], 0.0)
    bad = x.copy()
    bad[VEL.start] = np.nan
    with pytest.raises(InvalidInputError, match="x_est"):
        stack.tick(bad, 0.0)
    with pytest.raises(InvalidInputError, match="now"):
        stack.tick(x, float("inf"))
    with pytest.raises(InvalidInputError, match="goal_ned"):
        stack.set_goal([1.0, 2.0], 0.0)


def test_without_a_goal_it_holds_in_a_region(world):
    stack = GuidanceStack(world)
    x0 = _start(world)
    x0[VEL] = [0.5, -0.3, 0.0]  # moving when the stack takes over
    x, _, outs = _fly(stack, x0, 0.0, 30)
    assert all(o.status is StackStatus.HOLDING and o.hold_reason is HoldReason.NO_GOAL
               for o in outs)
    assert all(o.trigger is PlanTrigger.NONE and o.plan is None for o in outs)
    # It brakes and comes back to where it was taken over (the hold point).
    assert np.linalg.norm(x[POS] - world.start) < 0.1
    assert np.linalg.norm(x[VEL]) < 0.1


def test_tick_outputs_are_consistent(world):
    stack = GuidanceStack(world)
    stack.set_goal(world.goal("hidden"), 0.0)
    x = _start(world)
    m = stack.model
    for k in range(25):
        out = stack.tick(x, k * DT)
        assert out.status is StackStatus.OK
        assert out.trigger is (PlanTrigger.NEW_GOAL if k == 0 else PlanTrigger.NONE)
        assert out.solution.status.usable
        x_next = m.Ad @ x + m.Bd @ out.u + m.w_bar
        # The setpoint is the plan's next stage, and the plan obeys the model from x_est.
        np.testing.assert_allclose(out.x_pred[0], x_next, atol=1e-6)
        np.testing.assert_allclose(out.setpoint.pos_ned, x_next[POS], atol=1e-6)
        np.testing.assert_allclose(out.setpoint.vel_ned, x_next[VEL], atol=1e-6)
        np.testing.assert_allclose(out.setpoint.acc_ned, (x_next[VEL] - x[VEL]) / DT, atol=1e-4)
        # The corridor holds every predicted stage, and the reference lies on the plan.
        assert out.region.ok and np.all(out.region.contains(out.x_pred[:, POS], margin=-1e-6))
        tr = out.plan.trajectory
        on_plan = tr.sample(tr.times(0.01))[0]
        gap = np.linalg.norm(out.reference_ned[:, None, :] - on_plan[None], axis=2).min(axis=1)
        assert gap.max() < 0.02
        assert out.timing.total >= out.timing.mpc >= 0.0
        x = x_next


def test_same_inputs_same_outputs(world):
    runs = []
    for _ in range(2):
        stack = GuidanceStack(world)
        stack.set_goal(world.goal("open"), 0.0)
        runs.append(_fly(stack, _start(world), 0.0, 15)[2])
    for a, b in zip(*runs, strict=True):
        np.testing.assert_array_equal(a.u, b.u)
        assert a.status is b.status


def test_unplannable_goal_is_no_plan_and_the_vehicle_holds(world):
    stack = GuidanceStack(world)
    inside_wall = np.array([6.2, 3.0, -1.0])  # inside the long leg
    stack.set_goal(inside_wall, 0.0)
    x, _, outs = _fly(stack, _start(world), 0.0, 20)
    assert all(o.status is StackStatus.NO_PLAN for o in outs)
    assert outs[0].plan_failure.status is PlanStatus.GOAL_IN_COLLISION
    assert outs[0].trigger is PlanTrigger.NEW_GOAL
    # retried once min_interval (1 s) has passed, not every tick
    retries = [k for k, o in enumerate(outs) if o.trigger is PlanTrigger.RETRY]
    assert retries == [10]
    assert np.linalg.norm(x[POS] - world.start) < 0.05


def test_region_is_kept_when_generation_fails(world):
    stack = GuidanceStack(world)
    stack.set_goal(world.goal("hidden"), 0.0)
    x, t, outs = _fly(stack, _start(world), 0.0, 5)
    good = outs[-1].region
    assert good.ok
    # A (false) obstacle point inside the vehicle: the next region fails (thesis 5.3) ...
    stack.update_map(points=(x[POS] + [0.1, 0.0, 0.0])[None])
    out = stack.tick(x, t)
    assert not out.region_fresh
    assert stack.region_failure.reason.code is FailureReason.OBSTACLE_IN_VEHICLE
    # ... and the last good region stays in force: the plan keeps to it.
    assert out.region is good
    assert np.all(good.contains(out.x_pred[:, POS], margin=-1e-6))


def test_map_change_that_blocks_the_plan_replans_around_it(world):
    stack = GuidanceStack(world, StackSettings(vehicle_radius=0.25))  # the thesis's route south
    stack.set_goal(world.goal("hidden"), 0.0)
    x, t, _ = _fly(stack, _start(world), 0.0, 5)
    old = stack.plan.trajectory
    # Close the gap south of the long leg, where the plan to "hidden" goes.
    yy, zz = np.meshgrid(np.arange(0.0, 1.55, 0.05), np.arange(-3.0, 0.01, 0.05))
    wall = np.column_stack([np.full(yy.size, 6.2), yy.ravel(), zz.ravel()])
    boxes = stack.update_map(points=wall)
    assert boxes
    old_p = old.sample(old.times(0.05))[0]
    assert stack.omap.clearance(old_p).min() <= 0.0  # the old plan now collides
    out = stack.tick(x, t)
    assert out.trigger is PlanTrigger.MAP_CHANGED_NEAR_PLAN
    assert out.status is StackStatus.OK
    new = out.plan.trajectory
    new_p = new.sample(new.times(0.05))[0]
    assert stack.omap.clearance(new_p).min() > 0.0
    assert np.linalg.norm(new.end - world.goal("hidden")) <= stack.settings.planner.goal_tol_p


def test_an_estimate_from_the_future_is_refused(world):
    stack = GuidanceStack(world)
    x = np.zeros(12)
    x[:3] = world.start
    with pytest.raises(InvalidInputError, match="measured_at: .* is after now"):
        stack.tick(x, 1.0, measured_at=1.5)
    out = stack.tick(x, 1.0, measured_at=0.95)  # 50 ms old: predicted forward, a hold
    assert out.status is StackStatus.HOLDING


def test_the_clock_must_not_go_back_and_the_estimates_age_is_reported(world):
    stack = GuidanceStack(world)
    x = np.zeros(12)
    x[:3] = world.start
    out = stack.tick(x, 1.0, measured_at=0.96)
    assert out.state_age == pytest.approx(0.04)
    assert stack.tick(x, 1.1).state_age is None  # not given: the state now
    with pytest.raises(InvalidInputError, match="before the previous tick"):
        stack.tick(x, 1.05)
