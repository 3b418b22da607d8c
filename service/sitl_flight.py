"""The daemon's logic flying the simulated vehicle in one process, in simulated time.

The same ``DaemonCore`` as ``tacguide run`` (service/daemon/core.py: arm, NAV_TAKEOFF, stream,
OFFBOARD confirmed from the heartbeat, the mission), driven by the simulator's clock instead
of the wall clock: its datagrams go to the SITL through the real MAVLink codecs and back, the
plant is the SITL's nonlinear physics under its PX4-like controller, and planning runs inside
the tick (simulated time does not pass while it runs). No sockets and no wall clock:
deterministic, so tests and figures can rely on it. Link-fault measurements are in
docs/decisions.md ("A poor MAVLink link").
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from common.world import World, box_clearance
from guidance.flight_metrics import FlightOutcome, SolveStats
from guidance.obstacle_map import ObstacleMap
from guidance.stack import StackSettings
from protocol.offboard import OffboardPhase
from service.daemon.config import DaemonConfig, Waypoint
from service.daemon.core import DaemonCore, State
from sitl.mocap import MocapConfig
from sitl.simulator import Simulator

STEP_S = 0.005  # s of simulated time between message pumps at most (telemetry runs at 30 Hz)


class FlightError(RuntimeError):
    """The scripted flight could not go on (a command refused, a takeoff that never ends);
    the message says which step and what the vehicle said."""


@dataclass(frozen=True)
class SitlFlight(FlightOutcome):
    """One flight: time_s (K,) s since the goal was set; pos_ned (K, 3) the vehicle's true
    position (the simulator's, not the estimate); setpoint_ned (K, 3) what was streamed;
    plan_ned (P, 3) the first plan every 0.05 s; clearance (K,) m to the boxes beyond the
    radius; time_to_goal s (None: never arrived); collisions the SITL counted; statuses: ticks
    per StackStatus value; offboard_kept: still in OFFBOARD at the end (no failsafe);
    tick_stats: the stack's time per tick, ms (plan, region, cost and MPC)."""

    goal_name: str
    goal_ned: np.ndarray
    radius: float
    time_s: np.ndarray
    pos_ned: np.ndarray
    setpoint_ned: np.ndarray
    plan_ned: np.ndarray
    clearance: np.ndarray
    time_to_goal: float | None
    collisions: int
    statuses: dict[str, int]
    offboard_kept: bool
    tick_stats: SolveStats  # ms per GuidanceStack.tick (its own timer)
    site: dict | None = None  # site mode: the pilot's counts and window build times

    def to_json(self) -> dict:
        return {
            "goal_name": self.goal_name, "plant": "sitl", "goal_ned": self.goal_ned.tolist(),
            "vehicle_radius_m": self.radius, "reached": self.reached,
            "time_to_goal_s": self.time_to_goal, "min_clearance_m": self.min_clearance,
            "collisions": self.collisions, "offboard_kept": self.offboard_kept,
            "statuses": self.statuses, "tick_ms": vars(self.tick_stats),
            "time_s": np.round(self.time_s, 4).tolist(),
            "pos_ned": np.round(self.pos_ned, 4).tolist(),
            "setpoint_ned": np.round(self.setpoint_ned, 4).tolist(),
            "plan_ned": np.round(self.plan_ned, 4).tolist(),
        }  # fmt: skip


class SimulatedLink:
    """The daemon's core and the simulator on one simulated clock: datagrams both ways through
    the real codecs, the core's timers fired when due. ``cut_vehicle`` / ``cut_companion``
    (set and clear them mid-flight) drop every datagram in that direction; ``cut_mocap`` the
    Vicon stream: the faults the failsafes are for."""

    PEER = "companion"

    def __init__(self, sim: Simulator, core: DaemonCore):
        self.sim, self.core = sim, core
        sim.add_mavlink_peer(self.PEER)
        self.cut_vehicle = self.cut_companion = self.cut_mocap = False
        self.sent: list[tuple[float, bytes]] = []  # (time, datagram) the core sent

    def advance(self, until: float) -> None:
        sim, core = self.sim, self.core
        while sim.time < until - 1e-9:
            # the physics advances in whole steps: never ask for less than one
            sim.advance(min(max(until, sim.time + sim.dt), sim.time + STEP_S,
                            max(core.next_timer(), sim.time + sim.dt)))
            for data, _ in sim.mavlink_datagrams():
                if not self.cut_vehicle:
                    core.receive_mavlink(data, sim.time)
            if sim.mocap is not None:
                for data in sim.mocap_datagrams():
                    if not self.cut_mocap:
                        core.receive_mocap(data, sim.time)
            if core.next_timer() <= sim.time + 1e-9:
                core.on_timer(sim.time)
            for data in core.datagrams_to_send():
                self.sent.append((sim.time, data))
                if not self.cut_companion:
                    sim.receive_mavlink(data, self.PEER)


def fly_sitl(world: World, goal, settings: StackSettings | None = None, *,
             vehicle: str = "f450", max_time: float = 20.0, hold_time: float = 1.0,
             wind=None, link_faults=None, seed: int = 0, predict: bool = True,
             link_aware: bool = True,
             pose_source: str = "odometry", mocap: MocapConfig | None = None,
             yaw0: float = 0.0, setpoint_kind: str = "position", observers=(), site=None,
             progress: Callable[[str], None] | None = None) -> SitlFlight:  # fmt: skip
    """Take off to the world's start, then fly to ``goal`` (a goal name of the world or a
    (3,) NED point) as the daemon does; stops ``hold_time`` after arriving or at ``max_time``
    s after the goal was set. ``wind`` (sitl.environment.Wind) and ``link_faults``
    (sitl.faults.FaultConfig: loss, latency, jitter of every MAVLink datagram, both ways)
    disturb the flight, seeded by ``seed``. ``predict``: each pose is predicted over its age
    (``GuidanceStack.tick``'s ``measured_at``). ``link_aware``: the daemon predicts each
    setpoint over the measured way to the vehicle and slows down on a poor link (DaemonCore).
    ``pose_source`` "mocap": the daemon flies on the
    Vicon stream (``mocap``: its rate, noise, latency, dropouts) instead of ODOMETRY. ``yaw0``:
    the vehicle's heading on the ground, rad. ``setpoint_kind``: position or attitude.
    ``observers``: who the daemon hides from (with a sight or both cover in ``settings``).
    ``site``: a config.SiteSection: the world is flown as a site (service/daemon/site_source.py,
    the window and its route built inside the tick)."""
    if pose_source not in ("odometry", "mocap"):
        raise FlightError(f"pose_source: expected 'odometry' or 'mocap', got {pose_source!r}")
    if isinstance(goal, str):
        goal_name, goal_ned = goal, world.goal(goal)
    else:
        goal_name, goal_ned = "custom", np.asarray(goal, float)
    start = world.start
    if start is None:
        raise FlightError(f"world {world.name!r} has no start to take off to")
    mocap = (mocap or MocapConfig()) if pose_source == "mocap" else None
    sim = Simulator(world, vehicle=vehicle, mocap=mocap, wind=wind, link_faults=link_faults,
                    seed=seed, yaw0=yaw0)
    cfg = flight_config(world, [(start, 0.0), (goal_ned, 0.0)], pose_source, mocap,
                        setpoint_kind)
    if site is not None:
        from service.daemon.site_source import site_core

        cfg = replace(cfg, site=replace(site, enabled=True))
        core = site_core(cfg, world, inline=True, plan_inline=True, settings=settings,
                         predict=predict, link_aware=link_aware, observers=tuple(observers))
    else:
        omap = ObstacleMap.from_world(world, resolution=0.1, vehicle_radius=cfg.vehicle.
                                      collision_radius_m, surface_spacing=0.05)
        core = DaemonCore(cfg, omap, plan_inline=True, settings=settings, predict=predict,
                          link_aware=link_aware, observers=tuple(observers))
    link = SimulatedLink(sim, core)
    advance = link.advance

    deadline = 40.0  # s of simulated time to be flying the goal: link, arming, takeoff
    while not (core.state is State.FLYING and core.mission.index == 1):
        advance(sim.time + 0.05)
        if core.state is State.FAILSAFE or sim.time > deadline:
            raise FlightError(f"not flying to the goal after {sim.time:.1f} s: {core.state.value}"
                              f" ({core.reason})")
    t0 = sim.time
    times, truth, sent, statuses, ticks = [], [], [], {}, []
    plan_ned, arrived_at, next_report = np.zeros((0, 3)), None, 2.0
    ticked = core.counts["ticks"]
    bare: list[float] = []
    while sim.time < t0 + max_time and core.state not in (State.FAILSAFE, State.DONE):
        advance(sim.time + STEP_S)
        if core.counts["ticks"] == ticked or core.output is None:
            continue
        ticked = core.counts["ticks"]
        out = core.output
        if sent:  # the vehicle one tick after each setpoint was computed
            times.append(sim.time - t0)
            truth.append(sim.state.pos_ned.copy())
        sent.append(out.setpoint.pos_ned.copy())
        ticks.append(core.figures["compute"].values[-1])  # s: SolveStats reports ms
        if site is not None:  # less the inline view build and plan (the daemon's are off it)
            bare.append(ticks[-1] - core.stack.tick_build_s - out.timing.plan)
        statuses[out.status.value] = statuses.get(out.status.value, 0) + 1
        if not len(plan_ned) and out.plan is not None:
            tr = out.plan.trajectory
            plan_ned = tr.sample(tr.times(0.05))[0]
        near = float(np.linalg.norm(sim.state.pos_ned - goal_ned)) <= core.stack.settings.\
            goal_tolerance
        if near and arrived_at is None:
            arrived_at = sim.time - t0
        if progress is not None and times and times[-1] >= next_report:
            progress(f"  t = {times[-1]:4.1f} s  at {np.round(truth[-1], 2).tolist()}  "
                     f"{out.status.value}")  # fmt: skip
            next_report += 2.0
        if arrived_at is not None and sim.time - t0 >= arrived_at + hold_time:
            break
    truth_a = np.array(truth).reshape(-1, 3)
    radius = core.stack.settings.vehicle_radius
    return SitlFlight(
        goal_name=goal_name,
        goal_ned=goal_ned,
        radius=radius,
        time_s=np.array(times),
        pos_ned=truth_a,
        setpoint_ned=np.array(sent[: len(truth_a)]).reshape(-1, 3),
        plan_ned=plan_ned,
        clearance=box_clearance(world, truth_a, radius) if world.obstacles else
        np.full(len(truth_a), np.inf),  # fmt: skip
        time_to_goal=arrived_at,
        collisions=int(sim.collisions.count),
        statuses=statuses,
        offboard_kept=core.link.offboard.phase is OffboardPhase.ACTIVE,
        tick_stats=SolveStats.of(np.array(ticks)),
        site=None if site is None else {**core.stack.counts, "failures": core.stack.failures,
                                        "last_failure": core.stack.last_failure,
                                        "build_ms": SolveStats.of(np.array(core.stack.build_s))
                                        if core.stack.build_s else None,
                                        "tick_ms_daemon": _percentiles(bare)},
    )


def flight_config(world: World, waypoints, pose_source: str, mocap: MocapConfig | None,
                  setpoint_kind: str = "position") -> DaemonConfig:
    """The daemon's configuration for a SITL flight: the F450, the world's mocap room."""
    cfg = DaemonConfig()
    wps = tuple(Waypoint(goal=tuple(float(v) for v in g), hold_s=h) for g, h in waypoints)
    cfg = replace(cfg, mission=replace(cfg.mission, waypoints=wps, at_end="hold"),
                  setpoints=replace(cfg.setpoints, kind=setpoint_kind))
    if pose_source == "mocap":
        room = world.mocap
        vicon = replace(cfg.pose.vicon, rate_hz=mocap.rate_hz, room_axes=room.axes,
                        room_origin_ned=tuple(float(v) for v in room.origin_ned),
                        object=mocap.object_name, latency_s=mocap.faults.latency_s)
        cfg = replace(cfg, pose=replace(cfg.pose, source="vicon", vicon=vicon))
    return cfg


def _percentiles(times_s: list[float]) -> dict | None:
    """median, p99 and max in ms (None: no sample)."""
    if not times_s:
        return None
    ms = 1e3 * np.asarray(times_s)
    return {"median": float(np.median(ms)), "p99": float(np.percentile(ms, 99)),
            "max": float(ms.max()), "n": len(ms)}
