"""The guidance daemon's logic, sans-I/O: the companion link, the stack, the mission, the clocks.

    core = DaemonCore(config, obstacle_map)
    core.receive_mavlink(data, now) -> (msgs, theirs)   a datagram's messages; theirs: any came
                                              from the configured vehicle
    core.receive_mocap(data, now)
    core.on_timer(now)                        run what is due: link upkeep, a tick, a setpoint
    core.next_timer() -> float                when on_timer next has work
    core.datagrams_to_send() -> [bytes]       to the vehicle, in order
    core.take_plan_job() / finish_plan(j, r)  global planning, run by the caller off the tick
    core.drain_events() -> [dict]             what happened (state changes with reasons, figures)
    core.stop(now)                            SIGTERM: hold a moment, then ``finished``

``now`` is our monotonic clock in seconds; nothing here reads a clock, opens a socket or starts
a thread: the asyncio adapter (runner.py) and the in-process SITL flight drive the same object,
in wall time and in simulated time.

States (each change is an event with its reason):
    waiting_for_link  no heartbeat from the autopilot yet
    waiting_for_pose  heartbeat, no fresh pose yet
    arming            COMPONENT_ARM_DISARM sent (refusals retried every second, the reason logged)
    taking_off        NAV_TAKEOFF to the first goal's height (MIS_TAKEOFF_ALT set first)
    streaming         setpoints flow (holding where the vehicle is); OFFBOARD is being asked for
    offboard          the heartbeat shows OFFBOARD (a vehicle already flying is picked up here)
    flying            following the mission's goal
    holding           at the mission's end (``at_end = hold``), or braking: a stale pose, an
                      unusable MPC solve, a refused goal; the reason says which
    landing           NAV_LAND sent; ``done`` once the vehicle disarms
    done              landed and disarmed
    failsafe          the vehicle left OFFBOARD (pilot or autopilot failsafe), refused it, or a
                      takeoff failed: we stop commanding and never ask again by ourselves
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np
from pymavlink.dialects.v20 import common as M

from guidance.model import VehicleParams, state_from_pose
from guidance.obstacle_map import ObstacleMap
from guidance.planner import CoverMode, PlanStatus
from guidance.stack import GuidanceOutput, GuidanceStack, HoldReason, StackSettings, StackStatus
from protocol.offboard import OffboardPhase
from service.companion.link import Companion
from service.companion.link_quality import LinkQuality, SlowDown
from service.daemon.build import companion_for, stack_settings
from service.daemon.config import DaemonConfig
from service.daemon.mission import AtEnd, Mission
from service.daemon.schedule import Figures, Periodic
from service.daemon.states import STREAMS, State
from service.daemon.takeoff import Takeoff

REFUSED_GOALS = (PlanStatus.GOAL_IN_COLLISION, PlanStatus.GOAL_OUT_OF_BOUNDS, PlanStatus.NO_PATH)
STOP_HOLD_S = 0.2  # s of hold setpoints after SIGTERM before exiting
MAX_DOWNLINK_S = 0.3  # s: the setpoint is predicted over the measured leg, at most this far
MIN_DOWNLINK_S = 0.01  # s: a shorter leg (loopback, a wire) is within the lead's and the
# round trip's own resolution: not predicted over (docs/decisions.md "A poor MAVLink link")
SPEED_RAMP = 0.1  # m/s per tick the speed cap may fall (well inside a tilt-limited brake)
OFFBOARD_ROUNDS = 3  # rounds of OFFBOARD requests (4 tries each) that may go unanswered
ARRIVE_TOLERANCE_M = 0.25  # m: "reached" (the stack's own arrival is 0.2 m)


class DaemonCore:
    def __init__(self, cfg: DaemonConfig, omap: ObstacleMap, *,
                 timer: Callable[[], float] = time.perf_counter, plan_inline: bool = False,
                 start: float = 0.0, settings: StackSettings | None = None,
                 predict: bool = True, link_aware: bool = True,
                 observers: tuple = ()) -> None:
        """``settings``: the stack's, instead of those the configuration gives (experiments);
        ``predict``: each pose is predicted over its age (False: taken as the state now);
        ``link_aware``: each setpoint is predicted over the measured way to the vehicle and
        the speed is capped on a poor link (SlowDown); False: neither (experiments);
        ``observers``: who to hide from at the start (build.configured_observers)."""
        self.cfg = cfg
        v = cfg.vehicle
        self.params = VehicleParams(mass=v.mass_kg, inertia=v.inertia_kg_m2)
        self.stack = GuidanceStack(omap, settings or stack_settings(cfg, observers), self.params,
                                   timer=timer, plan_inline=plan_inline,
                                   observers=tuple(observers))
        self.predict = predict
        self.slow_down = SlowDown() if link_aware else None
        self.link: Companion = companion_for(cfg)
        self.kind = self.link.kind
        self.mission = Mission([(np.asarray(w.goal, float), w.hold_s)
                                for w in cfg.mission.waypoints], AtEnd(cfg.mission.at_end))
        self.state = State.WAITING_FOR_LINK
        self.reason = "starting"
        self.tick = Periodic(cfg.guidance.rate_hz, start)
        self.stream = Periodic(cfg.setpoints.rate_hz, start)
        self.report = Periodic(1.0, start)
        self._timer = timer
        self.output: GuidanceOutput | None = None
        self._brake = None  # a brake setpoint in force (stale pose, unusable solve)
        self._stale_since: float | None = None
        self.takeoff = Takeoff()  # arming and the climb (service/daemon/takeoff.py)
        self._stop_at: float | None = None
        self.finished = False
        self.events: list[dict] = []
        self.figures = {k: Figures() for k in ("compute", "late", "stream_gap", "pose_age",
                                                "corridor")}
        self._last_stream: float | None = None
        self.counts = {"ticks": 0, "setpoints": 0, "brakes": 0, "mpc_restarts": 0, "plans": 0,
                       "maps": 0}
        self.last_tick_at = -math.inf
        self._planned_goal = False  # the mission's current goal has had a plan
        self._offboard_rounds = 0
        self.warm = None  # an object with is_set() (the runner's warm-up); None: warm already

    # ------------------------------------------------------------------ events
    def _event(self, now: float, event: str, **fields) -> None:
        self.events.append({"t": round(now, 4), "event": event, **fields})

    def note(self, now: float, event: str, **fields) -> None:
        """An event from a part beside the core (the zenoh link), logged with the core's."""
        self._event(now, event, **fields)

    def drain_events(self) -> list[dict]:
        out, self.events = self.events, []
        return out

    def _to(self, state: State, now: float, reason: str) -> None:
        if state is not self.state or reason != self.reason:
            self._event(now, "state", **{"from": self.state.value, "to": state.value,
                                         "reason": reason})
            self.state, self.reason = state, reason

    @property
    def ready(self) -> bool:
        """The link and the pose are live (systemd's READY)."""
        return self.state not in (State.WAITING_FOR_LINK, State.WAITING_FOR_POSE)

    # ------------------------------------------------------------------ inputs
    def receive_mavlink(self, data: bytes, now: float) -> tuple[list, bool]:
        before = self.link.foreign
        msgs = self.link.receive_mavlink(data, now)
        return msgs, len(msgs) > self.link.foreign - before

    def receive_mocap(self, data: bytes, now: float) -> None:
        self.link.receive_mocap(data, now)

    def set_goals(self, goals: list[tuple[np.ndarray, float]], now: float) -> None:
        """Replace the mission's waypoints (a new --goal, a goal command)."""
        self.mission = Mission(goals, self.mission.at_end, self.mission.start_ned)
        if self.state in (State.FLYING, State.HOLDING) and self.mission.goal is not None:
            self.stack.set_goal(self.mission.goal, now)
            self._planned_goal = False
            self._to(State.FLYING, now, "new goal")

    def replace_map(self, omap: ObstacleMap, changed: list, now: float, **figures) -> None:
        """A new obstacle map (composed off the tick); ``changed``: NED boxes (lo, hi) that
        differ, for ReplanPolicy. The corridor and the cover cost follow on the next tick."""
        self.stack.replace_map(omap, changed)
        self.counts["maps"] += 1
        self._event(now, "map", changed=len(changed), **figures)

    def set_observers(self, observers, now: float, source: str) -> tuple[bool, str]:
        """Who to hide from, replacing the last set (a zenoh message, issue 14): (accepted,
        what now). Taken in any state; they matter when the cover is sight or both."""
        observers = tuple(observers)
        self.stack.set_observers(observers, now)
        self.counts["observer_sets"] = self.counts.get("observer_sets", 0) + 1
        mode = self.stack.settings.cover
        self._event(now, "observers", source=source, count=len(observers), cover=mode.value,
                    names=[o.name for o in observers[:8]])
        if mode not in (CoverMode.SIGHT, CoverMode.BOTH):
            return True, f"{len(observers)} observer(s) kept; cover is {mode.value}, so they " \
                "do not change the flight"
        return True, f"{len(observers)} observer(s); replanning"

    def command(self, cmd, now: float) -> tuple[bool, str]:
        """A goal command (protocol/goal_command.py) or an observers message
        (protocol/observers_message.py): (accepted, why not / what now)."""
        kind = cmd.kind
        if kind == "observers":
            return self.set_observers(cmd.observers, now, "zenoh")
        if self.state in (State.DONE, State.FAILSAFE, State.LANDING):
            return False, f"not flying: {self.state.value} ({self.reason})"
        if kind == "hold":
            pose = self.link.pose(now)
            if pose is None or self.state not in STREAMS:
                return False, f"no position to hold in {self.state.value}"
            self.mission = Mission([], AtEnd.HOLD, self.mission.start_ned)
            self.stack.hold(pose.pos_ned, now)
            self._to(State.HOLDING, now, "hold commanded")
            return True, "holding where it is"
        if kind == "land":
            self.link.command(M.MAV_CMD_NAV_LAND, now=now)
            self._brake = None
            self._to(State.LANDING, now, "land commanded")
            return True, "NAV_LAND sent"
        goals = [(cmd.goal_ned, 0.0)] if kind == "goal" else \
            [(w.ned, w.hold_s) for w in cmd.waypoints]
        for i, (g, _) in enumerate(goals):
            is_free = getattr(self.stack, "is_free", self.stack.omap.is_free)  # a site: its own
            if not bool(is_free(np.asarray(g, float)[None])[0]):
                return False, f"goal {i} {np.round(g, 2).tolist()}: inside an obstacle (with " \
                    f"the vehicle's {self.stack.settings.vehicle_radius:g} m radius)"
        self.set_goals([(np.asarray(g, float), h) for g, h in goals], now)
        return True, f"{len(goals)} goal(s); {self.state.value}"

    def stop(self, now: float) -> None:
        if self._stop_at is None:
            self._stop_at = now + STOP_HOLD_S
            self._event(now, "stopping", reason="signal", hold_s=STOP_HOLD_S)

    # ------------------------------------------------------------------ planning off the tick
    def take_plan_job(self):
        return self.stack.take_plan_job()

    def finish_plan(self, job, result) -> None:
        self.stack.finish_plan(job, result)
        self.counts["plans"] += 1
        ms = [t for t in (result.heuristic_time, result.plan_time) if t is not None]
        tr = result.trajectory
        self._event(job.made_at, "plan", status=result.status.value, trigger=job.trigger.value,
                    ms=round(sum(ms) * 1e3, 1) if ms else None, expansions=result.expansions,
                    segments=len(tr.segments) if tr is not None else 0,
                    duration_s=round(tr.duration, 3) if tr is not None else None)

    # ------------------------------------------------------------------ timers
    def next_timer(self) -> float:
        times = [self.tick.next_at, self.link.next_timer(), self.report.next_at]
        if self.state in STREAMS or self._stop_at is not None:
            times.append(self.stream.next_at)
        if self._stop_at is not None:
            times.append(self._stop_at)
        return min(times)

    def on_timer(self, now: float) -> None:
        self.link.poll(now)
        if self._stop_at is not None and now >= self._stop_at:
            self.finished = True
            return
        if self.tick.due(now):
            late = self.tick.fire(now)
            self.figures["late"].add(late)
            t0 = self._timer()
            self._tick(now)
            self.figures["compute"].add(self._timer() - t0)
            self.last_tick_at = now
        if self.stream.due(now):
            self.stream.fire(now)
            if self.state in STREAMS or self._stop_at is not None:
                self._send_setpoint(now)
        if self.report.due(now):
            self.report.fire(now)
            self._event(now, "figures", state=self.state.value, misses=self.tick.missed,
                        compute=self.figures["compute"].summary(10),
                        late=self.figures["late"].summary(10),
                        pose_age=self.figures["pose_age"].summary(10),
                        corridor=self.figures["corridor"].summary(10),
                        stream_gap=self.figures["stream_gap"].summary(50),
                        **self.link_figures(), **self.counts)

    def link_figures(self) -> dict:
        """What the link refused so far, by kind (the "figures" event carries it): frames the
        codec dropped by DropReason, messages from another system or component (``foreign``),
        poses the pose source refused by reason; and the link's measured quality (``link``:
        loss, one_way_ms, frames received and lost, the stack's speed_cap m/s)."""
        link = self.link
        return {"dropped": {r.value: n for r, n in link.codec.stats.dropped.items() if n},
                "foreign": link.foreign, "pose_refused": dict(link.pose_source.refused),
                "link": {**link.quality.summary(link.clock),
                         "speed_cap": round(self.stack.speed_limit, 2)}}

    def datagrams_to_send(self) -> list[bytes]:
        return self.link.datagrams_to_send()

    # ------------------------------------------------------------------ setpoints
    def _send_setpoint(self, now: float) -> None:
        if self._brake is not None:
            sp = self._brake
        elif self.output is not None:
            # sampled where the plan has the vehicle when the setpoint lands, one leg later
            sp = self.kind.setpoint(self.output, now + self._downlink_s())
        else:
            return
        self.link.send_setpoint(sp, now)
        if self._last_stream is not None:
            gap = now - self._last_stream
            self.figures["stream_gap"].add(gap)
            if gap > 3.0 * self.stream.period:
                self._event(now, "stall", what="setpoint stream", gap_ms=round(gap * 1e3, 1),
                            state=self.state.value)
        self._last_stream = now
        self.counts["setpoints"] += 1

    # ------------------------------------------------------------------ link quality
    def _downlink_s(self) -> float:
        """The way to the vehicle, s: half the median TIMESYNC round trip (0 unmeasured)."""
        if self.slow_down is None:
            return 0.0
        d = LinkQuality.one_way_s(self.link.clock)
        return 0.0 if d is None or d < MIN_DOWNLINK_S else min(d, MAX_DOWNLINK_S)

    def _limit_speed(self) -> None:
        """The stack's speed cap follows the link (SlowDown), falling at most SPEED_RAMP a
        tick so the plan can always brake to it."""
        if self.slow_down is None:
            return
        q, stack = self.link.quality, self.stack
        want = self.slow_down.cap(stack.settings.max_speed, q.one_way_s(self.link.clock),
                                  q.loss)
        stack.set_speed_limit(max(want, stack.speed_limit - SPEED_RAMP))

    def _where_now(self, pose, now: float) -> np.ndarray:
        """The pose's position carried over its age at its velocity (at most stale_s): a brake
        held at the last measured point of a vehicle moving at 1.5 m/s would pull it 0.45 m
        back when the pose goes stale, where it is to stop in place."""
        age = min(max(now - pose.time, 0.0), self.cfg.pose.stale_s)
        return np.asarray(pose.pos_ned, float) + age * np.asarray(pose.vel_ned, float)

    def _brake_at(self, pos, now: float, why: str) -> None:
        yaw = self.stack.yaw_ned or 0.0
        self._brake = self.kind.brake(pos, yaw)
        self.counts["brakes"] += 1
        self._send_setpoint(now)  # in the same tick, not at the next stream slot
        self._event(now, "brake", reason=why)

    # ------------------------------------------------------------------ the tick
    def _tick(self, now: float) -> None:
        self.counts["ticks"] += 1
        link, phase = self.link, self.link.offboard.phase
        if self.state in (State.DONE, State.FAILSAFE):
            return
        if phase is OffboardPhase.NO_VEHICLE:
            return
        if self.state is State.WAITING_FOR_LINK:
            self._to(State.WAITING_FOR_POSE, now, "heartbeat from the autopilot")
        pose = link.pose(now)
        fresh = pose is not None and now - pose.time <= self.cfg.pose.stale_s
        if self.state is State.WAITING_FOR_POSE:
            if self.warm is not None and not self.warm.is_set():
                self._to(State.WAITING_FOR_POSE, now, "warming up: compiling the guidance")
            elif fresh:
                self._start_from_ground_or_air(pose, now)
            return
        if phase is OffboardPhase.LEFT and self.state in STREAMS:
            self._to(State.FAILSAFE, now, link.offboard.events[-1].reason)
            return
        if phase is OffboardPhase.REFUSED and self.state is State.STREAMING:
            why = link.offboard.events[-1].reason
            if "no COMMAND_ACK" in why and self._offboard_rounds < OFFBOARD_ROUNDS:
                self._offboard_rounds += 1  # a lossy link, not a refusal: ask again
                self._event(now, "refused", reason=f"{why}; asking again "
                            f"({self._offboard_rounds}/{OFFBOARD_ROUNDS})")
                link.offboard.request_again(now)
            else:
                self._to(State.FAILSAFE, now, why)
            return
        if self.state is State.ARMING:
            return self.takeoff.arming(self, now)
        if self.state is State.TAKING_OFF:
            return self.takeoff.taking_off(self, pose, fresh, now)
        if self.state is State.LANDING:
            if not link.offboard.armed:
                self._to(State.DONE, now, "landed and disarmed")
            return
        if self.state in STREAMS:
            self._guide(pose, fresh, now)

    def _start_from_ground_or_air(self, pose, now: float) -> None:
        off = self.link.offboard
        self.mission.start_ned = pose.pos_ned.copy()
        in_air = off.armed and self.link.landed_state in (None, M.MAV_LANDED_STATE_IN_AIR)
        if off.phase is OffboardPhase.ACTIVE:
            self._to(State.OFFBOARD, now, "picked up in OFFBOARD")
        elif in_air:
            self._to(State.STREAMING, now, "picked up in the air: streaming before OFFBOARD")
        else:
            self._to(State.ARMING, now, "pose live, on the ground")

    def _guide(self, pose, fresh: bool, now: float) -> None:
        if not fresh:
            self._stale(pose, now)
            return
        if self._stale_since is not None:
            self._event(now, "pose_back", after_s=round(now - self._stale_since, 3))
            self._stale_since, self._brake = None, None
            if self.state is State.HOLDING and self.reason.startswith("pose stale"):
                self._resume(now, keep_plan=True)
        age = max(now - pose.time, 0.0)
        self.figures["pose_age"].add(age)
        x = state_from_pose(pose.pos_ned, pose.q_wxyz, pose.vel_ned, pose.omega_frd)
        self._limit_speed()
        out = self.stack.tick(x, now, measured_at=pose.time if self.predict else None)
        self.output = out
        self.figures["corridor"].add(out.timing.region)  # the region's share of the tick
        if out.status is StackStatus.HOLDING and out.hold_reason is HoldReason.MPC_UNUSABLE or \
                not np.all(np.isfinite(out.x_pred)):  # fmt: skip
            self.stack.restart_solver()
            self.counts["mpc_restarts"] += 1
            self.output = None
            self._brake_at(self._where_now(pose, now), now, "MPC solution unusable: cold restart")
            return
        self._brake = None
        if self.state is State.STREAMING and self.link.offboard.phase is OffboardPhase.ACTIVE:
            self._to(State.OFFBOARD, now, "the heartbeat shows OFFBOARD")
        if self.state is State.OFFBOARD:
            self._resume(now)
        elif self.state is State.HOLDING and self.reason.startswith("no path") and \
                out.plan is not None:  # fmt: skip
            self._to(State.FLYING, now, "a path again: flying on")
        elif self.state is State.FLYING:
            self._follow(pose, out, now)

    def _resume(self, now: float, keep_plan: bool = False) -> None:
        """Fly the mission's goal; ``keep_plan``: after a brake, the plan in hand (if it is for
        this goal) goes on (ReplanPolicy replans if the vehicle strayed from it)."""
        goal = self.mission.goal
        if goal is None:
            self._to(State.HOLDING, now, "mission done: holding at the last goal")
            return
        same = self.stack.goal_ned is not None and np.array_equal(self.stack.goal_ned, goal)
        if not (keep_plan and same):
            self.stack.set_goal(goal, now)
            self._planned_goal = False
        self._to(State.FLYING, now, f"to {np.round(goal, 2).tolist()}")

    def _follow(self, pose, out: GuidanceOutput, now: float) -> None:
        failure = out.plan_failure
        if out.plan is not None:
            self._planned_goal = True
        if failure is not None and failure.status in REFUSED_GOALS:
            why = failure.status.value + (f" ({failure.reason})" if getattr(failure, "reason", "")
                                          else "")
            if not self._planned_goal:  # the goal's first plan: the goal itself is the problem
                self.stack.hold(pose.pos_ned, now)
                self._to(State.HOLDING, now, f"goal refused: {why}")
            else:  # a replan failed (the map changed): hold; the stack retries as it changes
                self._to(State.HOLDING, now, f"no path since the map changed: {why}; holding, "
                         "replanning")
            return
        at_goal = float(np.linalg.norm(pose.pos_ned - self.mission.goal)) <= ARRIVE_TOLERANCE_M
        if not at_goal:
            self.mission.left_goal()
            return
        if self.mission.arrived(now) and self.mission.goal is not None:
            self.stack.set_goal(self.mission.goal, now)
            self._planned_goal = False
            self._to(State.FLYING, now, f"to {np.round(self.mission.goal, 2).tolist()}")
        elif self.mission.finished:
            self._event(now, "arrived", goal=np.round(pose.pos_ned, 3).tolist())
            if self.mission.at_end is AtEnd.HOLD:
                self._to(State.HOLDING, now, "mission done: holding at the last goal")
            else:
                self.link.command(M.MAV_CMD_NAV_LAND, now=now)
                self._to(State.LANDING, now, "mission done: NAV_LAND")

    def _stale(self, pose, now: float) -> None:
        if self._stale_since is None:
            self._stale_since = now
            last = self._where_now(pose, now) if pose is not None else np.zeros(3)
            self._brake_at(last, now, "pose stale")
            self._to(State.HOLDING, now, f"pose stale (older than {self.cfg.pose.stale_s:g} s)")
        elif now - self._stale_since > self.cfg.pose.land_after_s:
            self._brake = None
            self.link.command(M.MAV_CMD_NAV_LAND, now=now)
            self._to(State.LANDING, now, f"pose stale for {self.cfg.pose.land_after_s:g} s")
