"""The box-room scenario of thesis section 4.3 (figures 4.1-4.3), closed loop on the linear model.

In the 8 ft square room (``common/worlds/box_room.json``) the vehicle flies corner to corner
three ways (``Behaviour``): (a) plain goal tracking (4.1)-(4.2), (b) obstacle attraction
(4.3)-(4.4) without the cap, (c) attraction with the capped goal pull (4.9). The plant is the
same discrete linear model the MPC predicts with (section 3.4), so differences between the runs
come from the cost alone.

Constraints, per stage and at the terminal state:
    hard  position box: the room shrunk by ``hard_margin``; roll/pitch, speed, thrust in
          [-2 m g, 0] and torques bounded
    soft  the position box shrunk by a further ``soft_delta`` (the safety margin delta of
          (5.45)-(5.47)), with the problem's exact-penalty weight ``soft_weight``

Departures from the thesis
    - The thesis's figures are a 2-D top view; we fly in 3-D at the start altitude, and only the
      four side walls attract (``wall_points``): the floor and ceiling are not cover, and the
      nearest surface of a point 1 m above the floor would otherwise often be the floor.
    - (4.9) is implemented as the bounded-magnitude pull of ``guidance.fmpc.tactical`` (see there).
    - The attraction is ``Attraction.SURFACE`` (normal-only) by default: with the thesis's
      isotropic (4.3) the vehicle stalls on the sampled wall before the first corner.

Tuning (``BOX_MPC``, the MPC of ``BoxScenarioConfig``). Along a wall at distance d the
attraction pulls with 2 w_obs d (= 7 at d = 0.35 m) and the capped goal with at most
2 q_pos gamma (= 6), so the vehicle hugs the wall while the goal lies mostly along it, and
leaves for the next wall near the corner, where the goal's pull turns perpendicular (helped
by the soft margin's push).
Uncapped, the goal pull 2 q_pos ||e|| dominates far from the goal and (b) flies nearly straight.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from common.world import World, load_world
from guidance.flight_metrics import SolveStats
from guidance.fmpc import MpcProblem, MpcSolution
from guidance.fmpc.limits import limit_rows
from guidance.fmpc.tactical import Attraction, TacticalCost, TacticalWeights
from guidance.model import N_INPUT, N_STATE, POS, DiscreteModel, quadrotor_model
from guidance.obstacle_map import ObstacleMap, sample_box_surface
from guidance.stack.settings import MpcSettings, tracking_weights
from guidance.validate import check_fields


class Behaviour(Enum):
    """The three runs of figures 4.1-4.3."""

    GOAL = "goal"  # (a) plain goal tracking
    ATTRACT = "attract"  # (b) obstacle attraction, uncapped goal
    CAPPED = "capped"  # (c) attraction with the capped goal pull


class Controller(Enum):
    """Which solver closes the loop."""

    FAST = "fast"  # guidance.fmpc.FastMPC (barrier method, fixed budget)
    CLARABEL = "clarabel"  # exact MPC (guidance.fmpc.reference_mpc)
    OSQP = "osqp"


# The MPC of the figures: the stack's settings (guidance.stack.MpcSettings) where they differ.
BOX_MPC = MpcSettings(
    dt=0.05, T=30,  # a 1.5 s horizon at twice the stack's rate: the room is 2.4 m across
    soft_delta=0.05,  # m: the soft box 5 cm inside the hard one (5.47)
    q_vel=2.0,  # more damping: the vehicle stops in a corner, not at a moving reference
    max_speed=1.0,  # m/s, each velocity component, as in the figures' room
    w_obs=10.0, gamma=0.3,  # attraction of (b), (c) and the cap radius of (c): see "Tuning"
    attraction=Attraction.SURFACE,  # the isotropic (4.3) stalls on the sampled walls
)


@dataclass(frozen=True)
class BoxScenarioConfig:
    """Every knob of the scenario (SI units): the MPC's in ``mpc``, the room's and run's here."""

    mpc: MpcSettings = BOX_MPC
    max_time: float = 15.0  # s, a run stops here if it has not reached the goal
    # The corner goal is 0.35 m from both walls: it lies 2 cm inside the soft box, several
    # 1/soft_rho, so the fast MPC's smoothed penalty (2.39) does not push the vehicle off it.
    hard_margin: float = 0.28  # m, hard position box inside the walls
    goal_tolerance: float = 0.1  # m: "reached"
    hold_time: float = 1.0  # s flown on after first reaching the goal (shows the arrival)
    wall_spacing: float = 0.05  # m, spacing of the wall sample points
    controller: Controller = Controller.FAST

    def __post_init__(self) -> None:
        check_fields(self, positive=("max_time", "hard_margin", "goal_tolerance", "hold_time",
                                     "wall_spacing"),
                     enums={"controller": Controller}, types={"mpc": MpcSettings})

    def tactical_weights(self, behaviour: Behaviour) -> TacticalWeights:
        m = self.mpc
        if behaviour is Behaviour.GOAL:
            return TacticalWeights()
        if behaviour is Behaviour.ATTRACT:
            return TacticalWeights(w_obs=m.w_obs, attraction=m.attraction)
        return TacticalWeights(w_obs=m.w_obs, gamma=m.gamma, attraction=m.attraction)


@dataclass(frozen=True)
class BoxRun:
    """One closed-loop flight.

    time_s (K+1,), pos_ned (K+1, 3) m, u (K, 4), wall_distance (K+1,) m (horizontal, to the
    nearest side wall); mean_wall_distance averages it up to the goal (or over the whole run);
    time_to_goal s (None: never within goal_tolerance); min_wall_distance over the run.
    """

    behaviour: Behaviour
    time_s: np.ndarray
    pos_ned: np.ndarray
    u: np.ndarray
    wall_distance: np.ndarray
    mean_wall_distance: float
    min_wall_distance: float
    time_to_goal: float | None
    left_room: bool
    solve_stats: SolveStats
    n_unusable: int  # solves whose status was not usable

    @property
    def reached(self) -> bool:
        return self.time_to_goal is not None


@dataclass(frozen=True)
class BoxScenarioResult:
    world: World
    config: BoxScenarioConfig
    start_ned: np.ndarray
    goal_ned: np.ndarray
    runs: dict[Behaviour, BoxRun] = field(default_factory=dict)

    def to_json(self) -> dict:
        """Plain data (lists, floats) for a JSON file."""
        lo, hi = self.world.bounds.min, self.world.bounds.max
        return {
            "world": self.world.name,
            "room_min_ned": lo.tolist(), "room_max_ned": hi.tolist(),
            "start_ned": self.start_ned.tolist(), "goal_ned": self.goal_ned.tolist(),
            "controller": self.config.controller.value,
            "dt": self.config.mpc.dt, "hard_margin": self.config.hard_margin,
            "runs": {b.value: {
                "time_s": r.time_s.tolist(), "pos_ned": r.pos_ned.tolist(),
                "mean_wall_distance": r.mean_wall_distance,
                "min_wall_distance": r.min_wall_distance,
                "time_to_goal": r.time_to_goal, "reached": r.reached, "left_room": r.left_room,
                "solve_ms": {"median": r.solve_stats.median, "p90": r.solve_stats.p90,
                             "max": r.solve_stats.max},
                "n_unusable": r.n_unusable,
            } for b, r in self.runs.items()},
        }


# ---------------------------------------------------------------------------- geometry
def wall_points(world: World, spacing: float) -> np.ndarray:
    """Sample points (K, 3) on the four side walls of the room (x and y faces of the bounds)."""
    lo, hi = world.bounds.min, world.bounds.max
    pts = sample_box_surface(lo, hi, spacing)
    on_side = np.isclose(pts[:, 0], lo[0]) | np.isclose(pts[:, 0], hi[0])
    on_side |= np.isclose(pts[:, 1], lo[1]) | np.isclose(pts[:, 1], hi[1])
    return pts[on_side]


def horizontal_wall_distance(world: World, pos_ned: np.ndarray) -> np.ndarray:
    """Exact distance (K,) m from each position to the nearest side wall, in the top view."""
    p = np.atleast_2d(pos_ned)
    lo, hi = world.bounds.min, world.bounds.max
    return np.min(np.stack([p[:, 0] - lo[0], hi[0] - p[:, 0], p[:, 1] - lo[1], hi[1] - p[:, 1]]),
                  axis=0)


# ---------------------------------------------------------------------------- the MPC problem
def _box_rows(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position rows (6, 12) and right-hand sides: lo <= p <= hi."""
    Fx = np.zeros((6, N_STATE))
    Fx[0:3, POS], Fx[3:6, POS] = np.eye(3), -np.eye(3)
    return Fx, np.concatenate([hi, -lo])


def build_problem(world: World, config: BoxScenarioConfig, model: DiscreteModel,
                  goal_ned: np.ndarray) -> MpcProblem:
    """The base problem: constraints, goal weights, hover input reference (per-tick terms apart)."""
    m = config.mpc
    lo = world.bounds.min + config.hard_margin
    hi = world.bounds.max - config.hard_margin
    Fx_pos, f_pos = _box_rows(lo, hi)
    rows_x, rows_u, rhs = [Fx_pos], [np.zeros((6, N_INPUT))], [f_pos]
    Fx_lim, Fu_lim, f_lim, _ = limit_rows(model.params, m.max_tilt, m.max_speed, m.max_torque)
    rows_x.append(Fx_lim)
    rows_u.append(Fu_lim)
    rhs.append(f_lim)
    Fx, Fu_all, f = np.vstack(rows_x), np.vstack(rows_u), np.concatenate(rhs)
    state_rows = slice(0, 16)  # position, tilt, speed: also the terminal rows
    Fs, fs = _box_rows(lo + m.soft_delta, hi - m.soft_delta)
    Q, Qf, R = tracking_weights(m)
    T = m.T
    x_goal = np.zeros(N_STATE)
    x_goal[POS] = goal_ned
    return MpcProblem(
        model.Ad, model.Bd, Q, R, Qf, T, Fx, Fu_all, f, Fx[state_rows], f[state_rows],
        w=model.w_bar, x_ref=np.tile(x_goal, (T, 1)), u_ref=np.tile(model.hover_input, (T, 1)),
        Fx_soft=Fs, Fu_soft=np.zeros((6, N_INPUT)), f_soft=fs, Ff_soft=Fs, ff_soft=fs,
        soft_weight=m.soft_weight, soft_rho=m.soft_rho,
    )


def make_controller(problem: MpcProblem, controller: Controller):
    """A solver with ``solve(x0, problem=None) -> MpcSolution``."""
    if controller is Controller.FAST:
        from guidance.fmpc import FastMPC

        return FastMPC(problem)
    from guidance.fmpc.reference_mpc import ExactMPC

    return ExactMPC(problem, controller.value)


# ---------------------------------------------------------------------------- closed loop
def run_behaviour(behaviour: Behaviour, config: BoxScenarioConfig | None = None,
                  world: World | None = None, progress=None) -> BoxRun:
    """Fly one behaviour from the world's start to its corner goal; ``progress(str)`` is told."""
    config = config or BoxScenarioConfig()
    world = world or load_world("box_room")
    start, goal = world.start, world.goal("corner")
    dt = config.mpc.dt
    model = quadrotor_model(dt=dt)
    base = build_problem(world, config, model, goal)
    Q, Qf, _ = tracking_weights(config.mpc)
    omap = ObstacleMap(wall_points(world, config.wall_spacing), world.bounds.min, world.bounds.max,
                       resolution=config.wall_spacing * 2, vehicle_radius=0.0)
    tactical = TacticalCost(Q, Qf, config.tactical_weights(behaviour), omap)
    ctrl = make_controller(base, config.controller)

    x = np.zeros(N_STATE)
    x[POS] = start
    steps = int(round(config.max_time / dt))
    pos, inputs, times = [x[POS].copy()], [], []
    previous: MpcSolution | None = None
    reached_at, unusable = None, 0
    for k in range(steps):
        problem, _ = tactical.apply(base, x, goal, None if previous is None else previous.x)
        sol = ctrl.solve(x, problem)
        times.append(sol.solve_time)
        unusable += int(not getattr(sol.status, "usable", True))
        u = sol.u[0]
        x = model.Ad @ x + model.Bd @ u + model.w_bar
        previous = sol
        pos.append(x[POS].copy())
        inputs.append(u.copy())
        err = float(np.linalg.norm(x[POS] - goal))
        if reached_at is None and err < config.goal_tolerance:
            reached_at = k + 1
        if progress is not None and (k + 1) % 50 == 0:
            progress(f"  {behaviour.value}: t = {(k + 1) * dt:4.1f} s, {err:.2f} m to goal")
        if reached_at is not None and (k + 1 - reached_at) * dt >= config.hold_time:
            break
    pos_ned = np.array(pos)
    wall = horizontal_wall_distance(world, pos_ned)
    upto = len(pos_ned) if reached_at is None else reached_at + 1
    return BoxRun(
        behaviour=behaviour,
        time_s=dt * np.arange(len(pos_ned)),
        pos_ned=pos_ned,
        u=np.array(inputs),
        wall_distance=wall,
        mean_wall_distance=float(np.mean(wall[:upto])),
        min_wall_distance=float(wall.min()),
        time_to_goal=None if reached_at is None else reached_at * dt,
        left_room=bool(np.any(~world.in_bounds(pos_ned))),
        solve_stats=SolveStats.of(np.array(times)),
        n_unusable=unusable,
    )


def run_box_scenario(config: BoxScenarioConfig | None = None,
                     behaviours: tuple[Behaviour, ...] = tuple(Behaviour),
                     progress=None) -> BoxScenarioResult:
    """All three behaviours (or the ones given), in order; ``progress(str)`` gets status lines."""
    config = config or BoxScenarioConfig()
    world = load_world("box_room")
    result = BoxScenarioResult(world=world, config=config, start_ned=world.start.copy(),
                               goal_ned=world.goal("corner").copy())
    for b in behaviours:
        if progress is not None:
            progress(f"box scenario: flying '{b.value}' "
                     f"with the {config.controller.value} controller")
        run = run_behaviour(b, config, world, progress)
        result.runs[b] = run
        if progress is not None:
            ttg = "not reached" if run.time_to_goal is None else f"goal at {run.time_to_goal:.2f} s"
            progress(f"  {b.value}: mean wall distance {run.mean_wall_distance:.3f} m, {ttg}, "
                     f"solve median {run.solve_stats.median:.2f} ms")
    return result
