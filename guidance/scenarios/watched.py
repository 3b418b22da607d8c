"""Flights hiding from observers (issue 14): the L-wall flights of lwall.py with a cover mode,
and the flown track's exposure.

    run = fly_watched(CoverMode.SIGHT)                 lwall_watched, start to "north_east"
    run.exposure.time_visible, run.exposure.integrated_rate

The plant is the stack's linear model (lwall.py); the whole GuidanceStack flies, with the
world's observers and ``cover`` as given. Exposure is measured apart from the guidance:
guidance.visibility.trajectory_exposure on the flown positions (every tick, 0.1 s) from the
visibility fields of a map built like the stack's, up to arrival (or the end of the run).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from common.world import World, load_world
from guidance.errors import InvalidInputError
from guidance.obstacle_map import ObstacleMap
from guidance.planner import CoverMode
from guidance.scenarios.lwall import LwallConfig, LwallRun, Variant, fly
from guidance.visibility import DetectionModel, Exposure, Visibility, trajectory_exposure


@dataclass(frozen=True)
class WatchedRun:
    """One flight (lwall.LwallRun) and its exposure up to arrival."""

    cover: CoverMode
    w_exposure: float
    run: LwallRun
    exposure: Exposure

    def to_json(self) -> dict:
        return {"cover": self.cover.value, "w_exposure": self.w_exposure,
                "exposure": vars(self.exposure), **self.run.to_json()}


def fly_watched(cover: CoverMode = CoverMode.SIGHT, w_exposure: float | None = None,
                goal: str = "north_east", config: LwallConfig | None = None,
                world: World | None = None, variant: Variant = Variant.FULL) -> WatchedRun:
    """Fly ``world`` (default lwall_watched) from its start to ``goal`` with ``cover``;
    ``w_exposure``: the MPC's exposure weight (None: the settings' default; 0: no term)."""
    config = config or LwallConfig()
    if not isinstance(config, LwallConfig):
        raise InvalidInputError(f"config: expected LwallConfig, got {type(config).__name__}")
    world = world or load_world("lwall_watched")
    if not world.observers:
        raise InvalidInputError(f"world: {world.name!r} lists no observers to hide from")
    s = replace(config.stack, cover=CoverMode(cover))
    if w_exposure is not None:
        s = replace(s, w_exposure=w_exposure)
    run = fly(goal, variant, replace(config, stack=s), world=world)
    omap = ObstacleMap.from_world(world, resolution=0.1, vehicle_radius=s.vehicle_radius,
                                  surface_spacing=0.05)
    vis = Visibility.of(omap, world.observers)
    upto = len(run.time_s) if run.time_to_goal is None else \
        int(round(run.time_to_goal / s.dt)) + 1
    exp = trajectory_exposure(vis, DetectionModel(), run.time_s[:upto], run.pos_ned[:upto])
    return WatchedRun(cover=s.cover, w_exposure=s.w_exposure, run=run, exposure=exp)
