"""The L-wall flights of thesis section 6.4 and chapter 7 (figures 6.3, 7.1-7.3), linear model.

In the net cage of ``common/worlds/lwall_cage.json`` the vehicle starts in the air at the
world's start and flies to the goals "open" (in plain view, fig. 6.3/7.1), "hidden" (behind the
long leg, 7.2) and "behind" (deeper inside the L, 7.3) with the whole ``GuidanceStack``. The
plant is the discrete linear model the MPC predicts with (section 3.4), as in the box scenario,
so what differs between variants is the guidance alone:

    FULL      planner -> moving reference -> corridor -> FMPC with cover attraction (6.4)
    GREEDY    the plain FMPC: the same corridor and cost, its goal term pulled at the goal
    STRAIGHT  GREEDY without the cover attraction: the straight-line baseline

Figures per run: time to goal, the minimum clearance to the world's boxes (box distance minus
the vehicle radius, from the true boxes, not the sampled map), the time in cover (within
``cover_within`` m of a box) up to the goal, solve-time statistics and status counts.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from enum import Enum

import numpy as np

from common.world import World, box_clearance, load_world
from guidance.errors import InvalidInputError
from guidance.flight_metrics import FlightOutcome, SolveStats
from guidance.model import N_STATE, POS
from guidance.stack import GuidanceStack, StackSettings
from guidance.validate import as_array, check_fields


class Variant(Enum):
    FULL = "full"
    GREEDY = "greedy"
    STRAIGHT = "straight"


@dataclass(frozen=True)
class LwallConfig:
    # The thesis's flights: a 0.25 m vehicle, which reaches the hidden goal around the long
    # leg's south end as figure 7.2 does (at the F450's 0.35 m, the stack's default, the
    # planner finds going over the wall cheaper for that goal).
    stack: StackSettings = field(default_factory=lambda: StackSettings(vehicle_radius=0.25))
    max_time: float = 12.0  # s, a run stops here if it has not arrived
    hold_time: float = 0.5  # s flown on after arriving
    cover_within: float = 1.0  # m, "in cover"

    def __post_init__(self) -> None:
        check_fields(self, positive=("max_time", "hold_time", "cover_within"),
                     types={"stack": StackSettings})

    def settings(self, variant: Variant) -> StackSettings:
        if variant is Variant.FULL:
            return self.stack
        if variant is Variant.GREEDY:
            return replace(self.stack, use_planner=False)
        return replace(self.stack, use_planner=False, w_obs=0.0)


@dataclass(frozen=True)
class LwallRun(FlightOutcome):
    """One flight: time_s (K+1,), pos_ned (K+1, 3) m, plan_ned (P, 3) the first plan sampled
    every 0.05 s (empty without the planner); clearance (K+1,) m to the boxes beyond the radius;
    time_to_goal s (None: never arrived); cover_time s within cover_within of a box up to the
    goal (or the end); statuses: ticks per StackStatus value; n_plans planner calls."""

    goal_name: str
    variant: Variant
    goal_ned: np.ndarray
    time_s: np.ndarray
    pos_ned: np.ndarray
    plan_ned: np.ndarray
    clearance: np.ndarray
    time_to_goal: float | None
    cover_time: float
    solve_stats: SolveStats
    tick_stats: SolveStats
    statuses: dict[str, int]
    n_plans: int

    def to_json(self) -> dict:
        return {
            "goal_name": self.goal_name, "variant": self.variant.value,
            "goal_ned": self.goal_ned.tolist(), "reached": self.reached,
            "time_to_goal_s": self.time_to_goal, "min_clearance_m": self.min_clearance,
            "cover_time_s": self.cover_time, "n_plans": self.n_plans, "statuses": self.statuses,
            "solve_ms": vars(self.solve_stats), "tick_ms": vars(self.tick_stats),
            "time_s": self.time_s.tolist(), "pos_ned": np.round(self.pos_ned, 4).tolist(),
            "plan_ned": np.round(self.plan_ned, 4).tolist(),
        }


def fly(goal, variant: Variant = Variant.FULL, config: LwallConfig | None = None,
        world: World | None = None, progress=None, start_ned=None) -> LwallRun:
    """Fly from the world's start (or ``start_ned``) to ``goal``, a goal name of the world or
    a (3,) NED m point; ``progress(str)`` is told every 2 s of flight."""
    config = config or LwallConfig()
    if not isinstance(config, LwallConfig):
        raise InvalidInputError(f"config: expected LwallConfig, got {type(config).__name__}")
    variant = Variant(variant)
    world = world or load_world("lwall_cage")
    start = world.start if start_ned is None else as_array("start_ned", start_ned, (3,))
    if start is None:
        raise InvalidInputError(f"start_ned: world {world.name!r} has no start; give one")
    if isinstance(goal, str):
        goal_name, goal = goal, world.goal(goal)
    else:
        goal_name, goal = "custom", as_array("goal", goal, (3,))
    s = config.settings(variant)
    stack = GuidanceStack(world, s, observers=world.observers)  # used as s.cover says
    model = stack.model
    x = np.zeros(N_STATE)
    x[POS] = start
    stack.set_goal(goal, 0.0)
    steps = int(round(config.max_time / s.dt))
    pos, solve, tick, statuses = [x[POS].copy()], [], [], {}
    plan_ned, n_plans, arrived_at = np.zeros((0, 3)), 0, None
    for k in range(steps):
        t_start = time.perf_counter()
        out = stack.tick(x, k * s.dt)
        tick.append(time.perf_counter() - t_start)
        solve.append(out.solution.solve_time)
        statuses[out.status.value] = statuses.get(out.status.value, 0) + 1
        n_plans += int(out.trigger.value != "none")
        if len(plan_ned) == 0 and out.plan is not None:
            tr = out.plan.trajectory
            plan_ned = tr.sample(tr.times(0.05))[0]
        x = model.Ad @ x + model.Bd @ out.u + model.w_bar
        pos.append(x[POS].copy())
        err = float(np.linalg.norm(x[POS] - goal))
        if arrived_at is None and err <= s.goal_tolerance:
            arrived_at = k + 1
        if progress is not None and (k + 1) % int(round(2.0 / s.dt)) == 0:
            progress(f"  {goal_name}/{variant.value}: t = {(k + 1) * s.dt:4.1f} s, "
                     f"{err:.2f} m to goal, {out.status.value}")
        if arrived_at is not None and (k + 1 - arrived_at) * s.dt >= config.hold_time:
            break
    pos_ned = np.array(pos)
    time_s = s.dt * np.arange(len(pos_ned))
    clearance = box_clearance(world, pos_ned, s.vehicle_radius)
    upto = len(pos_ned) if arrived_at is None else arrived_at + 1
    near = (clearance[:upto] + s.vehicle_radius) <= config.cover_within
    return LwallRun(
        goal_name=goal_name, variant=variant, goal_ned=goal.copy(), time_s=time_s,
        pos_ned=pos_ned, plan_ned=plan_ned, clearance=clearance,
        time_to_goal=None if arrived_at is None else arrived_at * s.dt,
        cover_time=float(np.sum(near[1:]) * s.dt),
        solve_stats=SolveStats.of(np.array(solve)), tick_stats=SolveStats.of(np.array(tick)),
        statuses=statuses, n_plans=n_plans)
