"""The whole simulated vehicle, sans-I/O: physics + controller + autopilot + endpoint + mocap.

    sim = Simulator(world)                   # boots at t = 0, on the floor below world.start
    sim.receive_mavlink(data, peer)          # a datagram arrived (at the current sim time)
    sim.advance(t)                           # integrate to sim time t [s] at the physics rate
    sim.mavlink_datagrams() -> [(bytes, peer)]
    sim.mocap_datagrams()   -> [bytes]
    sim.next_timer()                         # when something is next due [s]

Boot (a vehicle on the link before its numba kernels are ready):
    sim = Simulator(world, defer_vehicle=True)  # the link half only: no kernel module imported
    parts = sim.prepare_vehicle()            # slow, any thread: airframe, physics, compile
    sim.end_boot(text, parts)                # attach; STANDBY
Until ``end_boot`` the vehicle is in MAV_STATE_BOOT and refuses to arm with the reason; it rests
disarmed where it starts, no kernel runs, while time, telemetry, the commander and mocap go on.
``hold_boot(reason)`` puts a built simulator in the same state (its physics frozen) while
``warm_up`` compiles elsewhere.

Rates: physics and controller at ``physics_rate_hz`` (default 1 kHz, fixed step); the
commander (autopilot mode logic) at COMMANDER_RATE_HZ, as PX4's runs far slower than its rate
loop; mocap frames at their own rate, captured on the physics step that reaches them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from common.world import World
from sitl.autopilot import Autopilot, Severity
from sitl.endpoint import Endpoint, SigningSetup
from sitl.faults import FaultConfig, LinkFaults
from sitl.floor import floor_height
from sitl.mocap import MocapConfig, MocapEmitter
from sitl.params_store import ParamStore
from sitl.types import VehicleState

COMMANDER_RATE_HZ = 100.0
DEFAULT_MOCAP = MocapConfig()
BOOT_REASON = "still starting (compiling kernels)"  # one STATUSTEXT after "Arming denied: "


@dataclass
class VehicleParts:
    """The slow half of a simulator (numba kernels): built by ``prepare_vehicle``."""

    vehicle: Any  # sitl.params.QuadParams
    physics: Any  # sitl.physics.QuadrotorPhysics
    controller: Any  # sitl.controller.CascadedController


class Simulator:
    def __init__(self, world: World, vehicle: str = "f450", physics_rate_hz: float = 1000.0,
                 params: dict[str, float] | None = None, signing: SigningSetup | None = None,
                 mocap: MocapConfig | None = DEFAULT_MOCAP, link_faults: FaultConfig | None = None,
                 start_ned: np.ndarray | None = None, wind=None, seed: int = 0,
                 defer_vehicle: bool = False, yaw0: float = 0.0):
        """``start_ned``: initial position (default: the floor below ``world.start``, or the
        floor at the bounds' centre); ``yaw0``: initial heading, rad; ``mocap`` None: no Vicon
        stream; ``link_faults`` impair MAVLink both ways (seeded); ``defer_vehicle``: boot
        (see the module)."""
        if not physics_rate_hz > 0:
            raise ValueError(f"physics_rate_hz: expected > 0, got {physics_rate_hz}")
        self.world = world
        self.dt = 1.0 / physics_rate_hz
        self.time = 0.0
        if start_ned is None:
            xy = world.start[:2] if world.start is not None else \
                0.5 * (world.bounds.min[:2] + world.bounds.max[:2])
            start_ned = np.array([xy[0], xy[1], floor_height(world)])
        start_ned = np.asarray(start_ned, float)
        q0 = np.array([np.cos(yaw0 / 2), 0.0, 0.0, np.sin(yaw0 / 2)])  # about NED z
        self._build_args = (vehicle, start_ned.copy(), wind, q0)
        self._rest = VehicleState(pos_ned=start_ned.copy(), q_wxyz=q0.copy())  # before physics
        self.params = ParamStore(params)
        self._hover_given = "MPC_THR_HOVER" in (params or {})
        self.autopilot = Autopilot(self.params, pose_fault=self._pose_fault(world, start_ned))
        self.endpoint = Endpoint(self.autopilot, self.params, signing=signing)
        self.endpoint.on_param_set = self._param_set
        self.mocap = None if mocap is None else MocapEmitter(world.mocap, mocap, seed=seed)
        faults = link_faults if link_faults is not None and not link_faults.perfect else None
        self._faults_in = LinkFaults(faults, seed + 10) if faults else None
        self._faults_out = LinkFaults(faults, seed + 11) if faults else None
        self._commander_every = max(1, round(physics_rate_hz / COMMANDER_RATE_HZ))
        self._step = 0
        self._collisions_reported = 0
        self._warmed = False
        self._booting = False
        self._setpoint = None
        self._zero = np.zeros(4)
        self.vehicle = self.physics = self.controller = None
        if defer_vehicle:
            self.hold_boot(BOOT_REASON)
        else:
            self._attach(self._build())

    def _build(self) -> VehicleParts:
        from sitl.controller import CascadedController  # numba kernels: imported only here
        from sitl.params import load_vehicle
        from sitl.physics import QuadrotorPhysics

        vehicle_name, start_ned, wind, q0 = self._build_args
        vehicle = load_vehicle(vehicle_name)
        physics = QuadrotorPhysics(vehicle, world=self.world,
                                   state=VehicleState(pos_ned=start_ned.copy(), q_wxyz=q0.copy()),
                                   wind=wind)
        return VehicleParts(vehicle, physics, CascadedController(vehicle))

    def _attach(self, parts: VehicleParts) -> None:
        self.vehicle, self.physics, self.controller = parts.vehicle, parts.physics, \
            parts.controller
        if not self._hover_given:  # the airframe's hover thrust, unless set otherwise
            self.params.set("MPC_THR_HOVER",
                            min(0.9, max(0.1, self.vehicle.hover_thrust_fraction)))
        self.controller.hover_thrust = self.params.get("MPC_THR_HOVER")

    def _param_set(self, name: str, value: float) -> None:
        if name == "MPC_THR_HOVER":  # the controller's thrust feed-forward follows the parameter
            self._hover_given = True
            if self.controller is not None:
                self.controller.hover_thrust = value

    @staticmethod
    def _pose_fault(world: World, p: np.ndarray) -> str | None:
        hit = [b.name for b in world.obstacles if b.contains(p)[0]]
        if hit:
            return f"vehicle starts inside obstacle {hit[0]!r}"
        if not world.in_bounds(p)[0]:
            return f"vehicle starts outside the world bounds at {np.round(p, 2).tolist()}"
        return None

    # -- inputs ----------------------------------------------------------------------------
    def receive_mavlink(self, data: bytes, peer) -> None:
        if self._faults_in is None:
            self.endpoint.receive_datagram(data, peer, self.time, self.state)
        else:
            self._faults_in.push((data, peer), self.time)

    def add_mavlink_peer(self, peer) -> None:
        self.endpoint.add_peer(peer, self.time)

    # -- boot ------------------------------------------------------------------------------
    @property
    def warmed(self) -> bool:
        """Whether the kernels have been compiled (``warm_up`` or ``prepare_vehicle``)."""
        return self._warmed

    @property
    def booting(self) -> bool:
        return self._booting

    def hold_boot(self, reason: str) -> None:
        """Hold the vehicle in MAV_STATE_BOOT, refusing to arm with ``reason``, until
        ``end_boot``. Only before it has ever been armed (it rests on the floor)."""
        if self.autopilot.armed or self._setpoint is not None:
            raise ValueError("hold_boot: the vehicle has been armed; boot is only at start")
        self._booting = True
        self.autopilot.starting = reason

    def prepare_vehicle(self) -> VehicleParts:
        """The slow half: load the airframe, build the physics and controller, compile their
        kernels. Safe in another thread while this simulator runs: it changes nothing here."""
        parts = self._build()
        _compile_kernels(self.world, parts.vehicle, self.dt)
        return parts

    def end_boot(self, text: str = "Ready", parts: VehicleParts | None = None) -> None:
        """Leave the boot state (attaching ``parts`` if the vehicle was deferred): STANDBY,
        armable once the estimator is up; tells ``text``."""
        if parts is not None:
            self._attach(parts)
            self._warmed = True
        if self.physics is None:
            raise ValueError("end_boot: the vehicle was deferred: pass prepare_vehicle()'s parts")
        if not self._booting:
            return
        self._booting = False
        self.autopilot.starting = None
        self.physics.time = self.time  # built or frozen before now: its clock (gusts) catches up
        self.autopilot.say(Severity.INFO, text)

    # -- time ------------------------------------------------------------------------------
    def warm_up(self) -> None:
        """Call every numba kernel of the flight path once, on a throwaway vehicle.

        Numba compiles a kernel (or loads it from its cache) on its first call. In a real-time
        run that first call would otherwise land mid-flight (the first takeoff, the first
        attitude setpoint) and stall the loop for seconds, long enough for a ground station to
        declare the heartbeat lost. It leaves this simulator's state untouched; a second call
        does nothing. (A deferred simulator compiles in ``prepare_vehicle`` instead.)
        """
        if self._warmed:
            return
        if self.vehicle is None:
            raise ValueError("warm_up: the vehicle was deferred: use prepare_vehicle()")
        self._warmed = True
        _compile_kernels(self.world, self.vehicle, self.dt)

    def advance(self, until: float) -> None:
        """Step the physics at the fixed rate until sim time reaches ``until`` [s]."""
        n = int(math.floor((until - self.time) / self.dt + 1e-9))
        physics, controller, autopilot, mocap = self.physics, self.controller, self.autopilot, \
            self.mocap
        dt = self.dt
        faults_in, every, frozen = self._faults_in, self._commander_every, self._booting
        rest = self.state if frozen else None  # frozen: one state for the whole advance
        for _ in range(n):
            t = self.time
            state = rest if frozen else physics.state
            if faults_in is not None:
                for data, peer in faults_in.pop_due(t):
                    self.endpoint.receive_datagram(data, peer, t, state)
            if self._step % every == 0:
                sp = autopilot.update(state, frozen or physics.landed, t)
                if sp is not None and self._setpoint is None:
                    controller.reset()  # motors start: no integrator state from before
                self._setpoint = sp
                if autopilot.armed:
                    self.endpoint.armed_time += dt * every
            if mocap is not None and mocap.capture_due(t):
                mocap.capture(state, t)
            sp = self._setpoint
            self._step += 1
            self.time = self._step * dt
            if frozen:
                continue
            physics.step(self._zero if sp is None else controller.update(state, sp, dt), dt)
            if physics.collisions.count != self._collisions_reported:
                self._report_collision()

    def _report_collision(self) -> None:
        """Every new hit of an obstacle is told to the ground station (never passed silently)."""
        log = self.physics.collisions
        self._collisions_reported = log.count
        p = log.last_pos_ned
        where = "" if p is None else f" at ({p[0]:.2f}, {p[1]:.2f}, {p[2]:.2f}) m NED"
        self.autopilot.say(Severity.CRITICAL,
                           f"Collision #{log.count} with {log.last_obstacle}{where}")

    @property
    def state(self) -> VehicleState:
        """The vehicle's current state (a copy, built on demand)."""
        return self._rest.copy() if self.physics is None else self.physics.state

    # -- outputs ---------------------------------------------------------------------------
    def mavlink_datagrams(self) -> list[tuple[bytes, object]]:
        ep = self.endpoint
        out = ep.datagrams_to_send(self.time, self.state) if ep.has_output(self.time) \
            else []  # the state is built only when something is due
        if self._faults_out is None:
            return out
        for item in out:
            self._faults_out.push(item, self.time)
        return self._faults_out.pop_due(self.time)

    def mocap_datagrams(self) -> list[bytes]:
        return [] if self.mocap is None else self.mocap.datagrams_due(self.time)

    def next_timer(self) -> float:
        times = [self.endpoint.next_timer()]
        if self.mocap is not None:
            times.append(self.mocap.next_timer())
        for f in (self._faults_in, self._faults_out):
            if f is not None:
                times.append(f.next_time())
        return min(times)

    @property
    def collisions(self):
        """The physics' CollisionLog (built with the vehicle)."""
        return self.physics.collisions

    @property
    def collision_count(self) -> int:
        return 0 if self.physics is None else self.physics.collisions.count


def _compile_kernels(world: World, vehicle, dt: float) -> None:
    """Every kernel of the flight path called once, on a throwaway vehicle and controller."""
    from protocol.setpoints import AttitudeSetpoint, TrajectorySetpoint
    from sitl.controller import CascadedController
    from sitl.environment import Wind
    from sitl.physics import QuadrotorPhysics

    start = np.array([*(0.5 * (world.bounds.min[:2] + world.bounds.max[:2])),
                      floor_height(world)])
    physics = QuadrotorPhysics(vehicle, world=world, state=VehicleState(pos_ned=start),
                               wind=Wind(steady_ned=np.array([0.5, 0.0, 0.0]), gust_std=0.1))
    controller = CascadedController(vehicle)
    setpoints = [
        TrajectorySetpoint(pos_ned=start + [0.0, 0.0, -1.0], yaw=0.0),
        TrajectorySetpoint(vel_ned=np.array([0.5, 0.0, 0.0]), yaw_rate=0.1),
        TrajectorySetpoint(acc_ned=np.array([0.0, 0.5, 0.0])),
        AttitudeSetpoint(q_wxyz=np.array([1.0, 0.0, 0.0, 0.0]), thrust=0.5),
        AttitudeSetpoint(body_rates_frd=np.zeros(3), thrust=0.5),
    ]
    for setpoint in setpoints:
        for _ in range(30):
            physics.step(controller.update(physics.state, setpoint, dt), dt)
