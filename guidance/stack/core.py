"""GuidanceStack: one tick of the section 6.4 guidance system, sans-I/O (time is a parameter).

Per tick (``tick(x_est, now)``), in this order:
    plan      on demand (a new goal, ReplanPolicy: map change near the plan, strayed, plan
              ended away from the goal; a retry after a failure): ``planner.plan`` from the
              current position and velocity
    reference the plan's moving reference r_k = Phi(s + k dt), k = 1..T (follow.py) for the
              FMPC goal term z_goal (4.1)-(4.2); without a plan (or a goal) the hold point
    region    the corridor around the vehicle (chapter 5), regenerated every
              ``region_every`` ticks, near the kept region's boundary and after a map change;
              a failed generation keeps the last good region (5.3, RegionKeeper)
    cost      TacticalCost: goal tracking of the reference, the cover attraction z_obs
              (4.3)-(4.4) and the capped pull (4.9) "refine the global trajectory" (6.4)
    mpc       FastMPC on the region's rows (hard and soft (5.45)-(5.47)) and the limits

Failures are values: a planner failure is status NO_PLAN (the vehicle holds where the plan
was lost); no region yet, or an unusable solve, is HOLDING with the reason. A tick raises
InvalidInputError only for malformed input (x_est not (12,) finite, ``now`` not finite).

Departures from the thesis
    - The thesis's FMPC chases waypoints; here its goal term follows the planner's moving
      reference (positions only: the goal state has zero velocity, so the q_vel weight damps),
      with ``track_progress`` so the reference waits for a vehicle held back (the corridor, the
      limits). The cover attraction acts across the plan's direction of travel only
      (``attraction_across``, tactical.py): the plan already seeks cover, and a pull along it
      held the vehicle up to 0.85 s behind its plan's timing.
    - One region for all T stages (the thesis regenerates it periodically too); the MPC's
      horizon (up to 4 m at 2 m/s) may see past the 2 m local box, which only makes the plan
      stop at the box face; regenerating every 0.2 s keeps the box ahead of the vehicle.
    - Arrival: within ``arrive_radius`` of the goal, or once the reference sits at the plan's
      end, the cover attraction is off (with it the vehicle settled w_obs / (q_pos + w_obs)
      of the way from the goal to the nearest wall, 0.3 m short of "open") and the reference
      is the goal itself.
    - Replanning from a position the planner's conservative voxel clearance calls "in
      collision" (the corridor lets the centre within the radius + 1 cm of a surface sample,
      the planner wants half a voxel diagonal more) starts from the current plan point instead.

Observers (issue 14): ``settings.cover``, ``observers=`` and ``set_observers``; their fields
are made by the plan job (sight.py).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np

from common.world import Observer, World
from guidance.corridor import (
    FailureReason,
    RegionKeeper,
    RegionResult,
    generate_region,
)
from guidance.errors import InvalidInputError
from guidance.fmpc import FastMPC, MpcSolution
from guidance.fmpc.tactical import TacticalCost
from guidance.model import (
    EULER,
    F450,
    N_STATE,
    OMEGA,
    POS,
    VEL,
    VehicleParams,
    predict_state,
    quadrotor_model,
)
from guidance.obstacle_map import ObstacleMap
from guidance.planner import PlanResult, ReplanReason, reference
from guidance.planner.follow import voxel_box_ned
from guidance.stack.output import (
    GuidanceOutput,
    HoldReason,
    PlanSample,
    PlanTrigger,
    StackStatus,
    TickTiming,
)
from guidance.stack.planning import PlanJob
from guidance.stack.rows import MpcRows
from guidance.stack.settings import Feedback, StackSettings, tracking_weights
from guidance.stack.sight import Sight
from guidance.validate import as_array
from guidance.visibility import SmoothRate

_TRIGGER = {
    ReplanReason.MAP_CHANGED_NEAR_PLAN: PlanTrigger.MAP_CHANGED_NEAR_PLAN,
    ReplanReason.STRAYED: PlanTrigger.STRAYED,
    ReplanReason.PLAN_ENDED_AWAY_FROM_GOAL: PlanTrigger.PLAN_ENDED_AWAY_FROM_GOAL,
}


class GuidanceStack:
    """Planner, corridor and fast MPC around one obstacle map.

    obstacles  a World (mapped at 0.1 m, surfaces sampled every 5 cm) or an ObstacleMap
               (shared: change it through ``update_map`` so the stack hears of it)
    settings   StackSettings; params: the vehicle (guidance.model.VehicleParams)
    timer      seconds clock for the per-part timings only (None: no timings); it never
               changes what the stack does
    plan_inline  True: the tick runs the planner itself; False: it hands out PlanJobs
               (planning.py) for the caller to run off the tick and bring back
    observers  whom to hide from (common.world.Observer, each inside the map's grid), used as
               ``settings.cover`` says; change them with ``set_observers``

    Heading: the MPC's psi is kept relative to ``yaw_ned``, the heading the vehicle holds (its
    yaw at the first tick, or the one ``set_goal`` names), so the plan's yaw reference of 0 is
    that heading and the setpoint's yaw is yaw_ned + psi (guidance/model.py: frames).
    """

    def __init__(self, obstacles: World | ObstacleMap, settings: StackSettings | None = None,
                 params: VehicleParams = F450, *,
                 timer: Callable[[], float] | None = time.perf_counter,
                 plan_inline: bool = True, observers: Sequence[Observer] = ()) -> None:
        s = settings or StackSettings()
        if not isinstance(s, StackSettings):
            raise InvalidInputError(f"settings: expected StackSettings, got {type(s).__name__}")
        if isinstance(obstacles, World):
            omap = ObstacleMap.from_world(obstacles, resolution=0.1,
                                          vehicle_radius=s.vehicle_radius, surface_spacing=0.05)
        elif isinstance(obstacles, ObstacleMap):
            omap = obstacles
        else:
            raise InvalidInputError(
                f"obstacles: expected a World or an ObstacleMap, got {type(obstacles).__name__}")
        self._sight = Sight(omap, s, observers)
        self.settings, self.omap = s, omap
        self.model = quadrotor_model(params, s.dt)
        self._bounds = (np.asarray(omap.bounds_min, float), np.asarray(omap.bounds_max, float))
        self._clock = timer or (lambda: 0.0)
        Q, Qf, R = tracking_weights(s)
        self._Q, self._Qf = Q, Qf
        self._rows = MpcRows(self.model, s, Q, R, Qf)  # limits and the corridor (rows.py)
        self._tactical = self._tactical_cost()
        self._arrival = TacticalCost(Q, Qf, replace(s.tactical_weights(), w_obs=0.0))
        self._finished = False  # the reference is at the plan's end
        self._mpc: FastMPC | None = None
        self._keeper = RegionKeeper()
        self._ticks = 0
        self._last_now: float | None = None  # the previous tick's time: time must not go back
        self._map_dirty = False
        self._changes: list[tuple[np.ndarray, np.ndarray]] = []
        self._previous: MpcSolution | None = None
        self.goal_ned: np.ndarray | None = None
        self.hold_ned: np.ndarray | None = None
        self.plan: PlanResult | None = None
        self.plan_failure: PlanResult | None = None
        self._plan_t0 = 0.0
        self._plan_made = -np.inf
        self._s_prev = 0.0
        self._need_plan = False
        self.yaw_ned: float | None = None
        self._plan_inline = bool(plan_inline)
        self._job: PlanJob | None = None  # made by a tick, not yet taken
        self._job_out: PlanJob | None = None  # taken, not yet finished
        self._goal_serial = 0
        if self._sight.make_inline(omap):
            self._tactical = self._tactical_cost()

    @property
    def observers(self) -> tuple[Observer, ...]:
        """Whom the stack hides from (with ``settings.cover`` SIGHT or BOTH)."""
        return self._sight.observers

    @property
    def exposure(self) -> SmoothRate | None:
        """The blurred rate field the MPC's exposure term follows (None: no term yet)."""
        return self._sight.exposure

    @property
    def region_failure(self) -> RegionResult | None:
        """The latest failed region generation (for logging; the kept region is in force)."""
        return self._keeper.last_failure

    # ------------------------------------------------------------------ inputs
    def set_goal(self, goal_ned, now: float, yaw_ned: float | None = None, *,
                 keep_plan: bool = False) -> None:
        """Fly to ``goal_ned`` (3,) NED m, holding heading ``yaw_ned`` rad (None: the one held
        now); the next tick plans (with the planner on). ``keep_plan``: the plan in hand is
        flown until the new goal's arrives (a goal moved on ahead of the vehicle, scale/pilot.py)
        instead of holding meanwhile."""
        self.goal_ned = as_array("goal_ned", goal_ned, (3,)).copy()
        _finite_time(now)
        if yaw_ned is not None:
            self.yaw_ned = _wrap(float(yaw_ned))
        if not (keep_plan and self.plan is not None):
            self.plan = None
        self.plan_failure, self._need_plan = None, True
        self._plan_made = -np.inf
        self._goal_serial += 1
        self._job = None

    def hold(self, pos_ned, now: float) -> None:
        """Drop the goal and hold ``pos_ned`` (3,) NED m."""
        _finite_time(now)
        self.goal_ned, self.plan, self.plan_failure, self._need_plan = None, None, None, False
        self.hold_ned = as_array("pos_ned", pos_ned, (3,)).copy()
        self._goal_serial += 1
        self._job = None

    def set_observers(self, observers: Sequence[Observer], now: float) -> None:
        """Hide from ``observers`` (replacing the last set; () for none) from ``now`` (s) on:
        the next tick replans (PlanTrigger.OBSERVERS_CHANGED) with a goal and the planner on;
        the plan job makes the new fields. Each must be an Observer inside the map's grid."""
        _finite_time(now)
        if self._sight.replace(self.omap, observers, self.goal_ned is not None):
            self._tactical = self._tactical_cost()

    def set_speed_limit(self, max_speed: float | None) -> None:
        """Speed-limit hook: cap each velocity component of the MPC's plan at ``max_speed``
        m/s from the next solve (None: ``settings.max_speed``; never above it). For a caller
        that knows its link is poor (service/daemon/core.py slows down on a lossy, slow
        MAVLink link); lower it gradually, as a cap below the speed flown makes the first
        stages infeasible."""
        s = self.settings
        v = s.max_speed if max_speed is None else min(float(max_speed), s.max_speed)
        if not v > 0.0:
            raise InvalidInputError(f"max_speed: expected a positive speed in m/s, got "
                                    f"{max_speed!r}")
        self._rows.set_speed(v)

    @property
    def speed_limit(self) -> float:
        """m/s per velocity component: the MPC's speed cap in force (set_speed_limit)."""
        return self._rows.speed_limit

    def restart_solver(self) -> None:
        """Forget the MPC's warm start: the next solve starts cold (after a failed solve)."""
        self._mpc, self._previous = None, None

    def replace_map(self, omap: ObstacleMap, changed=None) -> None:
        """Swap in a new ObstacleMap (built off the tick). ``changed``: the NED boxes (lo, hi)
        that differ from the old map, for ReplanPolicy (None: the whole map)."""
        if not isinstance(omap, ObstacleMap):
            raise InvalidInputError(f"omap: expected an ObstacleMap, got {type(omap).__name__}")
        self.omap = omap
        # the corridor is cut to the map's bounds: they move with a scrolling window (scale/)
        self._bounds = (np.asarray(omap.bounds_min, float), np.asarray(omap.bounds_max, float))
        if changed is None:
            changed = [(np.asarray(omap.bounds_min, float), np.asarray(omap.bounds_max, float))]
        self._changes += list(changed)
        self._map_dirty = True

    def take_plan_job(self) -> PlanJob | None:
        """The plan the last tick asked for (``plan_inline=False``); run it, then
        ``finish_plan``. None when nothing is wanted or a job is still out."""
        job, self._job = self._job, None
        if job is not None:
            self._job_out = job
        return job

    def finish_plan(self, job: PlanJob, result: PlanResult) -> bool:
        """Take a finished job's result; False (dropped) if the goal changed meanwhile."""
        if self._job_out is job:
            self._job_out = None
        if self._sight.take(job):
            self._tactical = self._tactical_cost()
        if job.serial != self._goal_serial:
            return False
        self._apply_plan(result, job.made_at, job.starts[0][0])
        return True

    def update_map(self, points=None, remove_box=None) -> list[tuple[np.ndarray, np.ndarray]]:
        """Add obstacle points (K, 3) and/or clear a box (lo (3,), hi (3,)) NED m, in the map.

        Returns the changed regions (lo, hi) NED m; the next tick regenerates the region,
        rebuilds the attraction's tree and lets ReplanPolicy judge the plan against them.
        """
        changed = []
        if points is not None:
            changed.append(self.omap.add_points(as_array("points", points, (None, 3))))
        if remove_box is not None:
            lo = as_array("remove_box[0]", remove_box[0], (3,))
            hi = as_array("remove_box[1]", remove_box[1], (3,))
            changed.append(self.omap.remove_points_in_box(lo, hi))
        boxes = [b for b in (voxel_box_ned(self.omap, c) for c in changed) if b is not None]
        self._changes += boxes
        self._map_dirty = self._map_dirty or bool(boxes)
        return boxes

    # ------------------------------------------------------------------ the tick
    def tick(self, x_est, now: float, measured_at: float | None = None) -> GuidanceOutput:
        """One guidance step from the estimated state x_est (12,) at time ``now`` (s).

        ``measured_at``: the time (the same clock) x_est describes. An estimate older than
        ``now`` (a link's delay: ODOMETRY is tens of ms old when it is read) is predicted
        forward to ``now`` under the input the last plan was flying (guidance.model.
        predict_state), at most ``max_state_age`` s; None: x_est is the state now."""
        x = as_array("x_est", x_est, (N_STATE,))
        now = _finite_time(now)
        if self._last_now is not None and now < self._last_now:
            raise InvalidInputError(
                f"now: {now} s is before the previous tick's {self._last_now} s; the stack's "
                "clock must not go back (use a monotonic clock)")
        self._last_now = now
        s, clock = self.settings, self._clock
        state_age = None
        if self.yaw_ned is None:
            self.yaw_ned = _wrap(float(x[5]))
        x = x.copy()
        x[5] = _wrap(float(x[5]) - self.yaw_ned)  # the MPC's psi: relative to the held heading
        keep_attitude = s.feedback is Feedback.POSITION_VELOCITY and self._previous is not None
        if keep_attitude:
            # the autopilot owns the attitude: keep the plan's own (Feedback)
            x[EULER] = self._previous.x[0][EULER]
            x[OMEGA] = self._previous.x[0][OMEGA]
        if measured_at is not None:
            age = now - _finite_time(measured_at)
            if age < -1e-6:
                raise InvalidInputError(
                    f"measured_at: {measured_at} s is after now ({now} s): clocks disagree")
            state_age = max(age, 0.0)
            u = self._previous.u[0] if self._previous is not None else self.model.params.hover_input
            x = predict_state(self.model.params, x, u, min(state_age, s.max_state_age))
            if keep_attitude:
                # the plan's attitude is already the one for now: predicted again over the
                # pose's age under the plan's torques it ran away (0.3 s of 1 N m is radians of
                # tilt) and the solve from it was unusable (docs/decisions.md, demo)
                x[EULER] = self._previous.x[0][EULER]
                x[OMEGA] = self._previous.x[0][OMEGA]
        pos = x[POS]
        if self.hold_ned is None:
            self.hold_ned = pos.copy()
        if self._map_dirty:  # the cost holds the map's KD-tree of the time it was made
            self._tactical = self._tactical_cost()
        changes, self._changes = self._changes, []

        t0 = clock()
        trigger = self._maybe_plan(x, now, changes)
        t1 = clock()
        ref_ned = self._reference(pos, now)
        t2 = clock()
        region, fresh = self._region(pos)
        t3 = clock()
        problem = self._rows.problem(region)
        prev = self._previous.x if self._previous is not None else None
        cost = self._arrival if self._arriving(pos) else self._tactical
        problem, _ = cost.apply(problem, x, ref_ned, prev)
        t4 = clock()
        if self._mpc is None:
            self._mpc = FastMPC(problem, iterations=s.mpc_iterations,
                                restart_iterations=s.mpc_restart_iterations)
        sol = self._mpc.solve(x, problem)
        t5 = clock()
        self._previous = sol if sol.status.usable else None
        self._map_dirty = False
        self._ticks += 1

        status, reason = StackStatus.OK, HoldReason.NONE
        if self.goal_ned is None:
            status, reason = StackStatus.HOLDING, HoldReason.NO_GOAL
        elif s.use_planner and self.plan is None:
            status = StackStatus.NO_PLAN
        elif region is None:
            status, reason = StackStatus.HOLDING, HoldReason.NO_REGION
        elif not sol.status.usable:
            status, reason = StackStatus.HOLDING, HoldReason.MPC_UNUSABLE
        x1 = sol.x[0]
        setpoint = PlanSample(pos_ned=x1[POS].copy(), vel_ned=x1[VEL].copy(),
                              acc_ned=(x1[VEL] - x[VEL]) / s.dt,
                              yaw=_wrap(self.yaw_ned + float(x1[5])))
        arrived = self.goal_ned is not None and \
            float(np.linalg.norm(pos - self.goal_ned)) <= s.goal_tolerance
        return GuidanceOutput(
            now=now, status=status, hold_reason=reason, u=sol.u[0].copy(), x_pred=sol.x,
            setpoint=setpoint, reference_ned=ref_ned, region=region, region_fresh=fresh,
            plan=self.plan, plan_failure=self.plan_failure, trigger=trigger, arrived=arrived,
            solution=sol, state_age=state_age, x0=x, yaw_ned=self.yaw_ned, dt=s.dt,
            timing=TickTiming(plan=t1 - t0, region=t3 - t2, cost=(t2 - t1) + (t4 - t3),
                              mpc=t5 - t4))

    # ------------------------------------------------------------------ parts
    def _tactical_cost(self) -> TacticalCost:
        return TacticalCost(self._Q, self._Qf, self.settings.tactical_weights(), self.omap,
                            exposure=self._sight.exposure)

    def _maybe_plan(self, x: np.ndarray, now: float, changes) -> PlanTrigger:
        s = self.settings
        if self.goal_ned is None or not s.use_planner:
            return PlanTrigger.NONE
        if self._need_plan:
            trigger = PlanTrigger.NEW_GOAL
        elif self._sight.changed:
            trigger = PlanTrigger.OBSERVERS_CHANGED
        elif self.plan is None:  # the last attempt failed
            if not changes and now - self._plan_made < s.replan.min_interval:
                return PlanTrigger.NONE
            trigger = PlanTrigger.RETRY
        else:
            d = s.replan.decide(self.plan.trajectory, self._s_prev, x[POS], now, self._plan_made,
                                changes, self.goal_ned)
            if not d.replan:
                return PlanTrigger.NONE
            trigger = _TRIGGER[d.reason]
        if self._job is not None or self._job_out is not None:
            return PlanTrigger.NONE  # one plan at a time: the running one finishes first
        self._need_plan = self._sight.changed = False
        self._plan_from(x, now, trigger)
        return trigger

    def _plan_from(self, x: np.ndarray, now: float, trigger: PlanTrigger) -> None:
        s = self.settings
        cfg = s.planner_config(self._sight.observers)
        v = x[VEL].copy()
        speed = float(np.linalg.norm(v))
        if speed > 0.95 * cfg.limits.v_max:
            v *= 0.95 * cfg.limits.v_max / speed
        starts = [(x[POS].copy(), v)]
        if self.plan is not None:  # fallback start: where the current plan has the vehicle
            p, pv, _ = self.plan.trajectory.sample([self._s_prev])
            starts.append((p[0], pv[0]))
        self._plan_made = now
        job = PlanJob(self.omap, tuple(starts), self.goal_ned.copy(), cfg, now, trigger,
                      self._goal_serial, self._clock, exposure_blur=self._sight.job_blur())
        if self._plan_inline:
            self._apply_plan(job.run(), now, x[POS])
            if self._sight.take(job):
                self._tactical = self._tactical_cost()
        else:
            self._job = job
            if self.plan is None:
                self.hold_ned = x[POS].copy()  # hold where the vehicle is while it plans

    def _apply_plan(self, res: PlanResult, made_at: float, pos: np.ndarray) -> None:
        if res.ok:
            self.plan, self.plan_failure = res, None
            self._plan_t0, self._s_prev = made_at, 0.0
        else:
            self.plan, self.plan_failure = None, res
            self.hold_ned = np.asarray(pos, float).copy()

    def _reference(self, pos: np.ndarray, now: float) -> np.ndarray:
        s = self.settings
        if self.goal_ned is None or (s.use_planner and self.plan is None):
            return np.tile(self.hold_ned, (s.T, 1))
        if not s.use_planner:
            return np.tile(self.goal_ned, (s.T, 1))
        ref = reference(self.plan.trajectory, self._plan_t0, now, s.T, s.dt, pos_ned=pos,
                        track_progress=s.track_progress, s_prev=self._s_prev)
        self._s_prev, self._finished = ref.plan_time, ref.finished
        if ref.finished or self._near_goal(pos):
            # the plan ends anywhere in the planner's goal region (goal_tol_p, 0.3 m), which
            # is wider than "arrived" (goal_tolerance): the last stretch aims at the goal;
            # so it does within arrive_radius, where a plan point that waits for a lagging
            # vehicle (track_progress) only slowed the approach (docs/decisions.md, demo)
            return np.tile(self.goal_ned, (s.T, 1))
        return ref.pos_ned

    def _near_goal(self, pos: np.ndarray) -> bool:
        return self.goal_ned is not None and \
            float(np.linalg.norm(pos - self.goal_ned)) <= self.settings.arrive_radius

    def _arriving(self, pos: np.ndarray) -> bool:
        """Near the goal (or at the plan's end) the cover pull is off, so the vehicle settles
        on the goal rather than between it and the nearest wall."""
        if self.goal_ned is None:
            return False
        return self._near_goal(pos) or (self.settings.use_planner and self.plan is not None
                                        and self._finished)

    def _region(self, pos: np.ndarray) -> tuple[RegionResult | None, bool]:
        s = self.settings
        kept = self._keeper.region
        due = (kept is None or self._map_dirty or self._ticks % s.region_every == 0
               or not kept.contains(pos, margin=s.region_margin)[0])
        fresh = False
        if due:
            res = generate_region(self.omap, pos, method=s.region_method,
                                  vehicle_radius=s.region_radius, box_half=s.region_box_half,
                                  bounds=self._bounds, delta=s.soft_delta, timer=None)
            if not res.ok and res.reason.code is FailureReason.EMPTY_CLOUD:
                # no obstacle point can reach the local box: the box itself is the region
                res = replace(res, ok=True)
            self._keeper.update(res)
            fresh = res.ok
        return self._keeper.region, fresh


def _wrap(angle: float) -> float:
    """An angle in [-pi, pi)."""
    return float((angle + np.pi) % (2.0 * np.pi) - np.pi)


def _finite_time(now) -> float:
    try:
        t = float(now)
    except (TypeError, ValueError):
        raise InvalidInputError(f"now: expected a time in seconds, got {now!r}") from None
    if not np.isfinite(t):
        raise InvalidInputError(f"now: expected a finite time in seconds, got {now!r}")
    return t
