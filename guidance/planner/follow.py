"""The guidance stack follows the plan (section 6.4): a moving reference for the FMPC goal
term, and when to plan again.

Symbols
    Phi(t)        the plan (trajectory.py), t in [0, T(Phi)] from the plan's start time t_0
    T, dt         the MPC horizon: T stages of dt seconds (chapter 2, 4)
    r_k           reference position of stage k = 1..T (x_ref[k-1] is the reference of x_k, the
                  FMPC convention): Phi(s + k dt), s the plan time "now"

Plan time. By default s = now - t_0 (the plan is a schedule). With ``track_progress`` s is
instead the time of the plan point nearest the vehicle within [s_prev, s_prev + window]: when
the vehicle lags (the MPC trades tracking against cover and constraints, section 6.4) the
reference waits for it instead of running away, and it never goes backwards.

Replanning policy (typed decision): plan again when the map changed in a region the rest of
the plan passes within ``map_margin`` of, when the vehicle is more than ``stray_threshold``
from where it should be, or when the plan's end is reached away from the goal; never more
often than ``min_interval`` seconds (except for a map change that makes the plan collide).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np

from guidance.errors import InvalidInputError
from guidance.planner.trajectory import Trajectory
from guidance.validate import as_array, positive


@dataclass(frozen=True)
class Reference:
    """Per-stage references over the horizon: stage k = 1..T at time t[k-1] (s, plan time)."""

    t: np.ndarray  # (T,)
    pos_ned: np.ndarray  # (T, 3) m
    vel_ned: np.ndarray  # (T, 3) m/s
    plan_time: float  # s: the plan time "now" (s above)
    finished: bool  # every stage is at the plan's end


def plan_time_of(
    traj: Trajectory, pos_ned, s_prev: float, window: float = 1.0, step: float = 0.02
) -> float:
    """Plan time in [s_prev, s_prev + window] of the plan point nearest ``pos_ned``."""
    pos = as_array("pos_ned", pos_ned, (3,))
    lo = min(max(float(s_prev), 0.0), traj.duration)
    t = np.arange(lo, min(lo + window, traj.duration) + step / 2, step)
    p, _, _ = traj.sample(t)
    return float(t[np.argmin(np.linalg.norm(p - pos, axis=1))])


def reference(
    traj: Trajectory,
    t0: float,
    now: float,
    horizon: int,
    dt: float,
    *,
    pos_ned=None,
    track_progress: bool = False,
    s_prev: float = 0.0,
    window: float = 1.0,
) -> Reference:
    """References for the MPC's T = ``horizon`` stages of ``dt`` s at time ``now`` (s).

    t0: the time (same clock as ``now``) the plan starts. With ``track_progress`` the plan time
    follows the vehicle (``pos_ned`` required) from ``s_prev``, the last returned plan_time.
    """
    dt = positive("dt", dt)
    if int(horizon) != horizon or horizon < 1:
        raise InvalidInputError(f"horizon: expected an integer >= 1, got {horizon!r}")
    s = float(now) - float(t0)
    if track_progress:
        if pos_ned is None:
            raise InvalidInputError("pos_ned: required when track_progress is set")
        s = plan_time_of(traj, pos_ned, s_prev, window)
    s = min(max(s, 0.0), traj.duration)
    t = s + dt * np.arange(1, int(horizon) + 1)
    p, v, _ = traj.sample(t)
    return Reference(
        t=np.minimum(t, traj.duration),
        pos_ned=p,
        vel_ned=v,
        plan_time=s,
        finished=bool(t[0] >= traj.duration),
    )


def voxel_box_ned(omap, box) -> tuple[np.ndarray, np.ndarray] | None:
    """NED metre corners (lo, hi) of a voxel-index box (``.lo``, ``.hi`` exclusive, as the
    obstacle map's incremental updates return), or None when it is empty: the form
    ``ReplanPolicy.decide`` takes for ``changed_boxes``."""
    lo, hi = np.asarray(box.lo, float), np.asarray(box.hi, float)
    if np.any(hi <= lo):
        return None
    g = omap.grid
    return g.origin + lo * g.resolution, g.origin + hi * g.resolution


class ReplanReason(Enum):
    NONE = "none"
    MAP_CHANGED_NEAR_PLAN = "map_changed_near_plan"
    STRAYED = "strayed"
    PLAN_ENDED_AWAY_FROM_GOAL = "plan_ended_away_from_goal"
    TOO_SOON = "too_soon"  # a reason exists but the last plan is younger than min_interval


@dataclass(frozen=True)
class ReplanDecision:
    replan: bool
    reason: ReplanReason
    distance: float = 0.0  # m: how far the vehicle is from the plan, or the plan from the change


@dataclass(frozen=True)
class ReplanPolicy:
    """Thresholds in metres and seconds (see the module docstring)."""

    stray_threshold: float = 0.75
    map_margin: float = 1.0
    goal_tolerance: float = 0.5
    min_interval: float = 1.0

    def decide(
        self,
        traj: Trajectory,
        plan_time: float,
        pos_ned,
        now: float,
        last_plan: float,
        changed_boxes=(),
        goal_ned=None,
    ) -> ReplanDecision:
        """Decide at time ``now`` (s); ``last_plan``: when the current plan was made (s).

        changed_boxes: [(lo (3,), hi (3,)), ...] NED m regions where the map changed since
        the plan (e.g. ObstacleMap updates); goal_ned: the goal, for the end-of-plan check.
        """
        pos = as_array("pos_ned", pos_ned, (3,))
        s = min(max(float(plan_time), 0.0), traj.duration)
        rest_t = np.arange(s, traj.duration + 0.05, 0.05)
        rest, _, _ = traj.sample(rest_t)
        young = (float(now) - float(last_plan)) < self.min_interval
        for lo, hi in changed_boxes:
            lo, hi = np.asarray(lo, float), np.asarray(hi, float)
            gap = np.linalg.norm(np.maximum(np.maximum(lo - rest, rest - hi), 0.0), axis=1)
            d = float(gap.min())
            if d <= self.map_margin:
                # a change that touches the plan itself is urgent; one merely near it can wait
                if young and d > 0.0:
                    return ReplanDecision(False, ReplanReason.TOO_SOON, d)
                return ReplanDecision(True, ReplanReason.MAP_CHANGED_NEAR_PLAN, d)
        here = traj.sample([s])[0][0]
        stray = float(np.linalg.norm(pos - here))
        if stray > self.stray_threshold:
            return (
                ReplanDecision(False, ReplanReason.TOO_SOON, stray)
                if young
                else ReplanDecision(True, ReplanReason.STRAYED, stray)
            )
        if goal_ned is not None and s >= traj.duration:
            miss = float(np.linalg.norm(pos - as_array("goal_ned", goal_ned, (3,))))
            if miss > self.goal_tolerance:
                return (
                    ReplanDecision(False, ReplanReason.TOO_SOON, miss)
                    if young
                    else ReplanDecision(True, ReplanReason.PLAN_ENDED_AWAY_FROM_GOAL, miss)
                )
        return ReplanDecision(False, ReplanReason.NONE, stray)
