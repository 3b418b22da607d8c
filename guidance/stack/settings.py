"""Knobs of the guidance stack and the MPC rows that do not change from tick to tick.

MpcSettings    horizon, tracking weights Q, Qf, R (4.1)-(4.2), limits, soft rows (5.45)-(5.47)
               and cover attraction (4.3)-(4.4), (4.9): what every closed loop flown with the
               fast MPC sets (the stack; the box scenario holds one with its own values)
StackSettings  MpcSettings plus the stack's rates, corridor, planner and arrival settings, and
               what cover means (``cover``: wall proximity, the observers' sight, both, none)
tracking_weights(s)  Q, Qf, R of an MpcSettings

SI units; weights in the thesis's convention, no 1/2. ``limit_rows`` are the tilt, speed,
thrust and torque rows of every stage (guidance.fmpc.limits). Why a default is what it is:
one line at the field; the measurements behind it are in docs/decisions.md.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from enum import Enum

import numpy as np

from guidance.corridor import Method
from guidance.fmpc.limits import limit_rows  # noqa: F401  (re-exported for the stack)
from guidance.fmpc.tactical import Attraction, TacticalWeights
from guidance.model import EULER, F450_VEHICLE, N_STATE, POS, VEL
from guidance.planner import Limits, PlannerConfig, ReplanPolicy
from guidance.planner.cost import CoverMode, cover_cost
from guidance.validate import check_fields
from guidance.visibility import Observer


class Feedback(Enum):
    """Which parts of the estimated state the MPC starts each solve from.

    POSITION_VELOCITY  measured position and velocity; attitude and body rates from the MPC's
                       own prediction of this tick (x_1 of the last usable plan). For a vehicle
                       whose autopilot tracks the position setpoints with its own attitude loop
                       (PX4 OFFBOARD with SET_POSITION_TARGET_LOCAL_NED): that loop owns the
                       attitude, and feeding its attitude back into a plan that assumes the MPC's
                       own torques sets the two controllers against each other (on the SITL,
                       FULL collides and never arrives: docs/decisions.md).
    FULL               the whole measured state (a plant that takes the MPC's inputs, such as
                       the linear model of the scenarios, where both give the same flight)."""

    POSITION_VELOCITY = "position_velocity"
    FULL = "full"


@dataclass(frozen=True)
class MpcSettings:
    """The MPC's horizon, goal-tracking weights, limits, soft rows and cover attraction.

    The defaults are the stack's (the section 6.4 flights); a scenario that flies otherwise
    holds an MpcSettings of its own (guidance.scenarios.box.BOX_MPC)."""

    dt: float = 0.1  # s, one tick = one MPC solve = one stage of the horizon
    T: int = 20  # horizon, stages (2 s at dt 0.1)
    soft_delta: float = 0.1  # m, the soft rows' offset (5.47)
    soft_weight: float = 20.0  # exact-penalty weight of the soft rows (per metre)
    soft_rho: float = 200.0  # 1/m, smoothing of the soft penalty in the fast MPC (2.39)
    # Goal tracking weights (the tactical cost's Q)
    q_pos: float = 10.0
    q_att: float = 1.0
    q_vel: float = 1.0
    q_rate: float = 0.1
    r_thrust: float = 0.05
    r_torque: float = 5.0
    terminal_factor: float = 5.0  # Qf = terminal_factor * Q
    # Cover attraction (4.3)-(4.4) and capped goal pull (4.9)
    w_obs: float = 3.0
    gamma: float = 1.0  # m
    attraction: Attraction = Attraction.SURFACE  # see guidance.fmpc.tactical
    max_tilt: float = 0.35  # rad, roll and pitch
    max_speed: float = 2.5  # m/s, each velocity component (above the planner's 2 m/s norm)
    max_torque: tuple[float, float, float] = (1.0, 1.0, 0.2)  # N m

    def __post_init__(self) -> None:
        check_fields(
            self,
            positive=("dt", "soft_delta", "soft_weight", "soft_rho", "q_pos", "q_att", "q_vel",
                      "q_rate", "r_thrust", "r_torque", "terminal_factor", "gamma", "max_tilt",
                      "max_speed"),
            non_negative=("w_obs",),
            integers={"T": 2},
            enums={"attraction": Attraction},
        )


@dataclass(frozen=True)
class StackSettings(MpcSettings):
    """MpcSettings plus the stack's rates, corridor and planner settings."""

    mpc_iterations: int = 10  # Newton steps per warm solve (FastMPC budget)
    mpc_restart_iterations: int = 5  # per kappa decade when a poor warm start restarts
    # Regions: regenerated every ``region_every`` ticks, and at once when the vehicle comes
    # within ``region_margin`` of the kept region's boundary or the map changed; every tick,
    # as a stale region leaves the plain FMPC unusable solves (docs/decisions.md).
    region_every: int = 1
    region_margin: float = 0.3  # m
    region_method: Method = Method.GREEDY
    region_box_half: float = 2.0  # m, the corridor's local box
    # m, the ball that must stay clear of every obstacle: the vehicle file's collision radius
    # (common/vehicles/f450.json); a smaller vehicle sets its own
    vehicle_radius: float = F450_VEHICLE.collision_radius
    feedback: Feedback = Feedback.POSITION_VELOCITY
    max_state_age: float = 0.3  # s: an older estimate is predicted forward this far at most
    # Regions are made 1 cm larger than the radius: a ball can slip between surface samples
    # 5 cm apart by s^2 / 4r < 3 mm (tests/guidance/test_corridor_closed_loop.py).
    region_allowance: float = 0.01  # m
    attraction_range: float = 1.0  # m: only cover within this distance attracts
    arrive_radius: float = 0.5  # m: closer to the goal than this, no cover attraction
    # True: the cover attraction pulls across the plan's direction of travel only, never
    # along it, so it cannot hold the vehicle back behind the plan (docs/decisions.md, opengoal)
    attraction_across: bool = True
    use_planner: bool = True  # False: the plain FMPC pulled straight at the goal
    planner: PlannerConfig = field(default_factory=lambda: PlannerConfig(limits=Limits()))
    replan: ReplanPolicy = field(default_factory=ReplanPolicy)
    track_progress: bool = True  # the reference waits for a lagging vehicle (follow.py)
    goal_tolerance: float = 0.2  # m: "arrived"
    # What cover means (issue 14): WALL the thesis's wall proximity (planner rho_c, MPC w_obs);
    # SIGHT out of the observers' sight (planner w_seen = cost.W_SEEN, MPC w_exposure); BOTH;
    # NONE the shortest path. The observers are the stack's (GuidanceStack(observers=...),
    # set_observers), not ``planner.observers``.
    cover: CoverMode = CoverMode.WALL
    # MPC exposure term: weight per expected detection over the horizon (tactical.py), and the
    # blur (m) of the rate field it follows (guidance.visibility.smooth)
    w_exposure: float = 200.0  # lwall_watched closed loop: docs/decisions.md "Exposure in the MPC"
    exposure_blur: float = 0.3
    # m: the exposure pull is capped to shift a stage's reference at most this far against the
    # position weight (pull <= 2 q_pos shift); uncapped, the SITL was driven past its hard rows
    exposure_shift_max: float = 0.3

    def __post_init__(self) -> None:
        super().__post_init__()
        check_fields(
            self,
            positive=("region_margin", "region_box_half", "vehicle_radius", "attraction_range",
                      "arrive_radius", "goal_tolerance", "max_state_age", "exposure_shift_max"),
            non_negative=("region_allowance", "w_exposure", "exposure_blur"),
            integers={"mpc_iterations": 1, "mpc_restart_iterations": 1, "region_every": 1},
            enums={"region_method": Method, "feedback": Feedback, "cover": CoverMode},
            types={"planner": PlannerConfig, "replan": ReplanPolicy},
        )

    @property
    def region_radius(self) -> float:
        return self.vehicle_radius + self.region_allowance

    @property
    def wall_cover(self) -> bool:
        return self.cover in (CoverMode.WALL, CoverMode.BOTH)

    @property
    def sight_cover(self) -> bool:
        return self.cover in (CoverMode.SIGHT, CoverMode.BOTH)

    def tactical_weights(self) -> TacticalWeights:
        """The MPC's cover terms as ``cover`` says: wall attraction w_obs, exposure w_exposure
        (per stage: times dt, so the horizon's sum approximates the integral over time)."""
        return TacticalWeights(w_obs=self.w_obs if self.wall_cover else 0.0, gamma=self.gamma,
                               attraction_range=self.attraction_range, attraction=self.attraction,
                               w_exposure=self.w_exposure * self.dt if self.sight_cover else 0.0,
                               across=self.attraction_across,
                               exposure_pull_max=2.0 * self.q_pos * self.exposure_shift_max)

    def planner_config(self, observers: tuple[Observer, ...] = ()) -> PlannerConfig:
        """``planner`` with the cost of ``cover`` (cost.cover_cost: rho_c kept for WALL/BOTH,
        w_seen = W_SEEN for SIGHT/BOTH) and the stack's observers. WALL leaves ``planner`` as
        it is when its cost has w_seen = 0 (the default)."""
        return replace(self.planner, cost=cover_cost(self.cover, base=self.planner.cost),
                       observers=tuple(observers))


def tracking_weights(s: MpcSettings) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Goal-tracking Q, Qf (12 x 12) and input weight R (4 x 4)."""
    q = np.zeros(N_STATE)
    q[POS], q[EULER], q[VEL], q[9:12] = s.q_pos, s.q_att, s.q_vel, s.q_rate
    Q = np.diag(q)
    R = np.diag([s.r_thrust] + [s.r_torque] * 3)
    return Q, s.terminal_factor * Q, R
