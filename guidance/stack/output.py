"""What one tick of the guidance stack returns: a typed status and the data a daemon streams."""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np

from guidance.corridor import RegionResult
from guidance.fmpc import MpcSolution
from guidance.planner import PlanResult


class StackStatus(Enum):
    OK = "ok"  # following the plan (or, without the planner, the goal) inside a region
    HOLDING = "holding"  # braking to / keeping the hold point; ``hold_reason`` says why
    NO_PLAN = "no_plan"  # the planner failed; ``plan_failure`` holds its result; holding


class PlanTrigger(Enum):
    """Why the planner ran this tick (NONE: it did not); the middle three are ReplanReason's."""

    NONE = "none"
    NEW_GOAL = "new_goal"
    MAP_CHANGED_NEAR_PLAN = "map_changed_near_plan"
    STRAYED = "strayed"
    PLAN_ENDED_AWAY_FROM_GOAL = "plan_ended_away_from_goal"
    RETRY = "retry"  # the last attempt failed and min_interval has passed (or the map changed)
    OBSERVERS_CHANGED = "observers_changed"  # set_observers: the exposure cost moved


class HoldReason(Enum):
    NONE = "none"
    NO_GOAL = "no_goal"  # no goal set yet
    NO_REGION = "no_region"  # no good region yet: only the input and state limits apply
    MPC_UNUSABLE = "mpc_unusable"  # the solve's plan misses the model or the hard rows


@dataclass(frozen=True)
class PlanSample:
    """The MPC's plan at one instant, in what a position setpoint carries: pos_ned m,
    vel_ned m/s, acc_ned m/s^2 (the plan's acceleration on that stage), yaw rad (NED heading).
    ``GuidanceOutput.setpoint`` is the sample at the next stage, x_1."""

    pos_ned: np.ndarray
    vel_ned: np.ndarray
    acc_ned: np.ndarray
    yaw: float


@dataclass(frozen=True)
class TickTiming:
    """Seconds spent per part of one tick (the stack's timer; profiling only)."""

    plan: float = 0.0
    region: float = 0.0
    cost: float = 0.0
    mpc: float = 0.0

    @property
    def total(self) -> float:
        return self.plan + self.region + self.cost + self.mpc


@dataclass(frozen=True)
class GuidanceOutput:
    """One tick. ``u`` (4,) is the MPC's first input; ``x_pred`` (T, 12) its x_1..x_T;
    ``reference_ned`` (T, 3) the goal term's per-stage positions; ``region`` the corridor in
    force (None before the first good one); ``plan`` the plan being followed (None without);
    ``trigger`` why the planner ran this tick (NONE: it did not)."""

    now: float
    status: StackStatus
    hold_reason: HoldReason
    u: np.ndarray
    x_pred: np.ndarray
    setpoint: PlanSample
    reference_ned: np.ndarray
    region: RegionResult | None
    region_fresh: bool  # generated this tick (and good)
    plan: PlanResult | None
    plan_failure: PlanResult | None
    trigger: PlanTrigger
    arrived: bool
    solution: MpcSolution
    timing: TickTiming
    # s: how old the estimate was (``measured_at``; None: not given). It was predicted forward
    # over at most max_state_age; beyond that the caller should stop trusting its source.
    state_age: float | None = None
    x0: np.ndarray | None = None  # (12,) the state the solve started from (heading-relative psi)
    yaw_ned: float = 0.0  # rad: the heading psi is relative to
    dt: float = 0.1  # s between the plan's stages

    def _stage(self, t: float) -> tuple[np.ndarray, int, float]:
        xs = np.vstack([self.x0, self.x_pred]) if self.x0 is not None else self.x_pred
        s = min(max((float(t) - self.now) / self.dt, 0.0), float(len(xs) - 1))
        k = min(int(np.floor(s)), len(xs) - 2)
        return xs, k, s - k

    def state_at(self, t: float) -> np.ndarray:
        """(12,) the plan's state at time ``t`` (the stack's clock): linear between the stages
        x_0 (at ``now``) .. x_T (at now + T dt), held at the ends."""
        xs, k, a = self._stage(t)
        return (1.0 - a) * xs[k] + a * xs[k + 1]

    def input_at(self, t: float) -> np.ndarray:
        """(4,) the input the plan holds at time ``t`` (zero-order hold, u_0 .. u_{T-1})."""
        u = self.solution.u
        return u[int(np.clip(np.floor((float(t) - self.now) / self.dt), 0, len(u) - 1))]

    def sample(self, t: float) -> PlanSample:
        """The plan at time ``t`` as a setpoint carries it; the acceleration is that of the
        stage t falls in. A 50 Hz setpoint stream samples the latest plan between ticks."""
        xs, k, _ = self._stage(t)
        x = self.state_at(t)
        acc = (xs[k + 1][6:9] - xs[k][6:9]) / self.dt
        yaw = self.yaw_ned + float(x[5])
        return PlanSample(pos_ned=x[0:3].copy(), vel_ned=x[6:9].copy(), acc_ned=acc,
                          yaw=float((yaw + np.pi) % (2.0 * np.pi) - np.pi))
