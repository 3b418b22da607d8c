"""The guidance stack flying the simulated vehicle in one process, in simulated time.

A ground station arms the SITL and takes off to the start's height; a companion computer reads
ODOMETRY, ticks the GuidanceStack at its rate, streams SET_POSITION_TARGET_LOCAL_NED (position,
velocity and acceleration feed-forward, yaw), asks for OFFBOARD once setpoints flow and confirms
it from the heartbeat's custom_mode (shared/reference/px4-mavlink.md "Offboard"). Both talk
MAVLink through the real codecs, datagram by datagram; the plant is the SITL's nonlinear physics
under its PX4-like controller, not the linear model the MPC predicts with. No sockets and no
wall clock: deterministic, so tests and figures can rely on it (the daemon does the same over
UDP in real time).

Measured with link faults (``link_faults``, both ways; open, hidden and behind goals):
10-30 % loss alone flies as a clean link does (~6 s, no collision). 30 ms latency with 20 ms
jitter: taking each ODOMETRY as the state now, the flights came within 0.006-0.046 m of the
walls' reach and one touched; predicting it over its age (``predict``, the default) keeps
0.12-0.13 m, as on a clean link, arriving in 6.5-7.5 s. 20 % loss with 50 ms latency each
way touches a wall once per flight either way (with the prediction, 21-24 of ~85 ticks hold):
the setpoint's own 50 ms on the way back is not compensated. Predicting further, to when the
setpoint lands (50-70 ms ahead), was tried and made it worse (48-136 holding ticks, more
contacts): the MPC then starts from a state the vehicle has not reached. Left for the
reliability work.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as M

from common.rotations import quat_to_matrix
from common.world import World, box_clearance
from guidance.estimation import PoseEstimator
from guidance.flight_metrics import FlightOutcome, SolveStats
from guidance.model import state_from_pose
from guidance.stack import GuidanceStack, StackSettings
from protocol.mavlink import MavlinkCodec
from protocol.odometry import decode_odometry
from protocol.offboard import OffboardPhase, OffboardSession
from protocol.setpoints import TrajectorySetpoint
from protocol.vicon import decode_frame, object_to_pose
from sitl.environment import floor_height
from sitl.mocap import MocapConfig
from sitl.simulator import Simulator

GCS, COMPANION = "gcs", "companion"
STEP_S = 0.005  # s of simulated time between message pumps (telemetry runs at 30 Hz)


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


class InProcessLink:
    """The SITL plus a ground station and a companion computer, over in-memory MAVLink; with
    ``estimator``, the companion also hears the Vicon stream and fuses every frame, stamped
    with its capture time (frame number / rate)."""

    def __init__(self, sim: Simulator, estimator: PoseEstimator | None = None):
        self.sim = sim
        self.estimator = estimator
        self.codecs = {GCS: MavlinkCodec(255, 190), COMPANION: MavlinkCodec(1, 191)}
        self.offboard = OffboardSession(self.codecs[COMPANION].mav)  # the companion's side
        for peer in self.codecs:
            sim.add_mavlink_peer(peer)
        self.last: dict[str, dict[str, object]] = {peer: {} for peer in self.codecs}
        self.acks: list[tuple[str, int, int]] = []
        self.texts: list[str] = []

    def run_until(self, t: float) -> None:
        while self.sim.time < t - 1e-9:
            self.sim.advance(min(t, self.sim.time + STEP_S))
            for data, peer in self.sim.mavlink_datagrams():
                for m in self.codecs[peer].parse(data):
                    kind = m.get_type()
                    self.last[peer][kind] = m
                    if peer == COMPANION:
                        self.offboard.receive(m, self.sim.time)
                    if kind == "COMMAND_ACK":
                        self.acks.append((peer, m.command, m.result))
                    elif kind == "STATUSTEXT" and peer == GCS:
                        self.texts.append(m.text)
            if self.estimator is not None:
                self._fuse(self.sim.mocap_datagrams())

    def _fuse(self, datagrams) -> None:
        cfg, room = self.sim.mocap.config, self.sim.world.mocap
        for data in datagrams:
            frame = decode_frame(data)
            for obj in frame.objects:
                if obj.name == cfg.object_name:
                    pos, q = object_to_pose(obj, room)
                    self.estimator.update(frame.frame_number / cfg.rate_hz, pos, q)

    def send(self, peer: str, msg) -> None:
        self.sim.receive_mavlink(self.codecs[peer].pack(msg), peer)

    def command(self, peer: str, cmd: int, *params: float) -> int:
        """Send a COMMAND_LONG and return its COMMAND_ACK result. Unanswered, it is sent again
        every 0.5 s, four times in all, as ground stations and SDKs do (the vehicle handles
        repeats idempotently; ``confirmation`` counts them)."""
        p = list(params) + [0.0] * (7 - len(params))
        seen = len(self.acks)
        for attempt in range(4):
            self.send(peer, self.codecs[peer].mav.command_long_encode(1, 1, cmd, attempt, *p))
            for _ in range(5):
                self.run_until(self.sim.time + 0.1)
                results = [r for who, c, r in self.acks[seen:] if who == peer and c == cmd]
                if results:
                    return results[-1]
        raise FlightError(f"command {cmd}: no COMMAND_ACK after 4 tries over 2 s")

    def state(self) -> tuple[np.ndarray, float]:
        """The stack's state vector from the latest ODOMETRY (what the daemon will read), or
        from the motion-capture estimate, and the time it describes (the vehicle's clock and
        the capture clock are the simulation's here). Body rates are not measured by motion
        capture (zeros: the stack's Feedback takes its own)."""
        if self.estimator is not None:
            est = self.estimator.estimate(self.sim.time)
            if est is None:
                raise FlightError("no motion-capture frame fused yet")
            if est.stale:
                raise FlightError(f"motion capture stale: the newest frame is {est.age:.2f} s old")
            vel_frd = quat_to_matrix(est.q_wxyz).T @ est.vel_ned
            return state_from_pose(est.pos_ned, est.q_wxyz, vel_frd, np.zeros(3)), est.time
        msg = self.last[COMPANION].get("ODOMETRY")
        if msg is None:
            raise FlightError("no ODOMETRY received yet")
        odo = decode_odometry(msg)
        return state_from_pose(odo.pos_ned, odo.q_wxyz, odo.vel_frd, odo.omega_frd), odo.time_s

    def stream(self, setpoint) -> None:
        """This tick's setpoint, then whatever the OFFBOARD session has due (its heartbeat,
        the mode request and its resends)."""
        now = self.sim.time
        msg = self.offboard.setpoint(
            TrajectorySetpoint(pos_ned=setpoint.pos_ned, vel_ned=setpoint.vel_ned,
                               acc_ned=setpoint.acc_ned, yaw=setpoint.yaw),  # fmt: skip
            now,
        )
        for m in [msg, *self.offboard.poll(now)]:
            self.send(COMPANION, m)

def fly_sitl(world: World, goal, settings: StackSettings | None = None, *,
             vehicle: str = "f450", max_time: float = 20.0, hold_time: float = 1.0,
             wind=None, link_faults=None, seed: int = 0, predict: bool = True,
             pose_source: str = "odometry", mocap: MocapConfig | None = None,
             progress: Callable[[str], None] | None = None) -> SitlFlight:  # fmt: skip
    """Take off to the world's start, then fly to ``goal`` (a goal name of the world or a
    (3,) NED point) with the GuidanceStack; stops ``hold_time`` after arriving or at
    ``max_time`` s after the goal was set. ``wind`` (sitl.environment.Wind) and
    ``link_faults`` (sitl.faults.FaultConfig: loss, latency, jitter of every MAVLink datagram,
    both ways) disturb the flight, seeded by ``seed``. ``predict``: the stack predicts each
    ODOMETRY over its age (``GuidanceStack.tick``'s ``measured_at``). ``pose_source``
    "mocap": the stack flies on the Vicon stream (``mocap``: its rate, noise, latency,
    dropouts) through guidance.estimation.PoseEstimator instead of ODOMETRY."""
    if pose_source not in ("odometry", "mocap"):
        raise FlightError(f"pose_source: expected 'odometry' or 'mocap', got {pose_source!r}")
    if isinstance(goal, str):
        goal_name, goal_ned = goal, world.goal(goal)
    else:
        goal_name, goal_ned = "custom", np.asarray(goal, float)
    start = world.start
    if start is None:
        raise FlightError(f"world {world.name!r} has no start to take off to")
    use_mocap = pose_source == "mocap"
    sim = Simulator(world, vehicle=vehicle, mocap=(mocap or MocapConfig()) if use_mocap else None,
                    wind=wind, link_faults=link_faults, seed=seed,
                    params={"MIS_TAKEOFF_ALT": floor_height(world) - float(start[2])})  # fmt: skip
    link = InProcessLink(sim, PoseEstimator() if use_mocap else None)
    stack = GuidanceStack(world, settings)
    dt = stack.settings.dt

    link.run_until(2.0)  # the estimator warms up before arming is allowed
    for cmd, what in ((M.MAV_CMD_COMPONENT_ARM_DISARM, "arm"), (M.MAV_CMD_NAV_TAKEOFF, "takeoff")):
        result = link.command(GCS, cmd, 1 if what == "arm" else 0)
        if result != M.MAV_RESULT_ACCEPTED:
            raise FlightError(f"{what} refused (result {result}): {' | '.join(link.texts[-3:])}")
    deadline = sim.time + 20.0
    while True:
        link.run_until(sim.time + dt)
        x, _ = link.state()
        if abs(x[2] - start[2]) < 0.1 and np.linalg.norm(x[6:9]) < 0.1:
            break
        if sim.time > deadline:
            raise FlightError(f"takeoff did not reach {start[2]:.2f} m NED; at {x[:3].round(2)}")

    def tick():
        x, measured_at = link.state()
        out = stack.tick(x, sim.time, measured_at=measured_at if predict else None)
        link.stream(out.setpoint)
        link.run_until(sim.time + dt)
        return out

    # no goal yet: hold setpoints; the session asks for OFFBOARD once they flow and believes
    # it from the heartbeat (protocol/offboard.py)
    session = link.offboard
    give_up = sim.time + 10.0
    while session.phase is not OffboardPhase.ACTIVE:
        if session.phase is OffboardPhase.REFUSED or sim.time > give_up:  # LOST may recover
            last = session.events[-1].reason if session.events else "no vehicle heartbeat"
            raise FlightError(f"OFFBOARD not reached: {last}")
        tick()
    stack.set_goal(goal_ned, sim.time)

    t0 = sim.time
    times, truth, sent, statuses, ticks = [], [], [], {}, []
    plan_ned, arrived_at, next_report = np.zeros((0, 3)), None, 2.0
    while sim.time < t0 + max_time:
        out = tick()
        times.append(sim.time - t0)
        truth.append(sim.state.pos_ned.copy())
        sent.append(out.setpoint.pos_ned.copy())
        ticks.append(out.timing.total)
        statuses[out.status.value] = statuses.get(out.status.value, 0) + 1
        if not len(plan_ned) and out.plan is not None:
            tr = out.plan.trajectory
            plan_ned = tr.sample(tr.times(0.05))[0]
        if out.arrived and arrived_at is None:
            arrived_at = sim.time - t0
        if progress is not None and times[-1] >= next_report:
            progress(f"  t = {times[-1]:4.1f} s  at {np.round(truth[-1], 2).tolist()}  "
                     f"{out.status.value}")  # fmt: skip
            next_report += 2.0
        if arrived_at is not None and sim.time - t0 >= arrived_at + hold_time:
            break
    truth_a = np.array(truth)
    radius = stack.settings.vehicle_radius
    return SitlFlight(
        goal_name=goal_name,
        goal_ned=goal_ned,
        radius=radius,
        time_s=np.array(times),
        pos_ned=truth_a,
        setpoint_ned=np.array(sent),
        plan_ned=plan_ned,
        clearance=box_clearance(world, truth_a, radius) if world.obstacles else
        np.full(len(truth_a), np.inf),  # fmt: skip
        time_to_goal=arrived_at,
        collisions=int(sim.collisions.count),
        statuses=statuses,
        offboard_kept=session.phase is OffboardPhase.ACTIVE,
        tick_stats=SolveStats.of(np.array(ticks)),
    )
