"""The daemon's parts made from its configuration, in one place: the stack's settings, the
observers and the cover mode, the pose source, the setpoint kind and the companion link.
Adding a pose source or a setpoint kind means one class in service/companion/ and one branch
here."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from common.world import MocapFrame, Observer
from guidance.planner import CoverMode
from guidance.stack import StackSettings
from service.companion.link import Companion
from service.companion.pose_sources import OdometryPose, ViconPose
from service.companion.setpoint_kinds import AttitudeTarget, PositionTarget
from service.daemon.config import DaemonConfig


def configured_observers(cfg: DaemonConfig, world_observers=()) -> tuple[Observer, ...]:
    """The [[guidance.observers]] of the configuration, else the world file's."""
    if not cfg.guidance.observers:
        return tuple(world_observers)
    out = []
    for i, o in enumerate(cfg.guidance.observers):
        look = o.fov_direction_ned if any(o.fov_direction_ned) else None
        out.append(Observer(np.array(o.position_ned), range=o.range_m or None,
                            fov_direction=None if look is None else np.array(look),
                            fov_half_angle=None if look is None else
                            float(np.radians(o.fov_half_angle_deg)),
                            weight=o.weight, name=o.name or f"observer{i}",
                            group=o.group or None))
    return tuple(out)


def cover_mode(cfg: DaemonConfig, observers=()) -> CoverMode:
    """``guidance.cover``; ``auto`` is sight with observers, else wall (issue 14)."""
    c = cfg.guidance.cover
    if c == "auto":
        return CoverMode.SIGHT if observers else CoverMode.WALL
    return CoverMode(c)


def stack_settings(cfg: DaemonConfig, observers=()) -> StackSettings:
    """The guidance stack for this vehicle and rate and the cover mode (``cover_mode``);
    ``none`` turns both cover terms off (the planner's rho_c and the MPC's w_obs): the
    baseline of the thesis flights."""
    v, g = cfg.vehicle, cfg.guidance
    s = StackSettings(dt=1.0 / g.rate_hz, T=g.horizon, vehicle_radius=v.collision_radius_m,
                      max_tilt=v.max_tilt_rad, max_speed=v.max_speed_m_s)
    return with_cover(s, cover_mode(cfg, observers))


def with_cover(s: StackSettings, mode: CoverMode) -> StackSettings:
    """``s`` flying cover ``mode``; ``none`` also turns the wall terms off (the baseline)."""
    s = replace(s, cover=mode)
    if mode is CoverMode.NONE:
        s = replace(s, w_obs=0.0, planner=s.planner.baseline())
    return s


def pose_source(cfg: DaemonConfig):
    p = cfg.pose
    target = (cfg.mavlink.target_system, cfg.mavlink.target_component)
    if p.source == "vicon":
        vc = p.vicon
        room = MocapFrame(axes=vc.room_axes, origin_ned=np.array(vc.room_origin_ned))
        return ViconPose(object_name=vc.object, room=room,
                         rate_hz=vc.rate_hz, latency=vc.latency_s,
                         forward_ev=vc.forward_to_autopilot)
    return OdometryPose(target=target)


def setpoint_kind(cfg: DaemonConfig):
    if cfg.setpoints.kind == "attitude":
        v = cfg.vehicle
        return AttitudeTarget(mass=v.mass_kg, hover_thrust=v.hover_thrust)
    return PositionTarget(lead=cfg.setpoints.lead_s)


def companion_for(cfg: DaemonConfig) -> Companion:
    m = cfg.mavlink
    return Companion(pose_source(cfg), setpoint_kind(cfg), system=m.system, component=m.component,
                     target=(m.target_system, m.target_component))
