"""The daemon's configuration: one TOML schema, validated before any socket opens.

Every key, its unit and its default is a field below; deploy/tacguide.toml is the same schema
written out with comments (a test checks the two agree). Precedence: defaults < file < flags.
Every error is a ``ConfigError`` naming the key (``mission.waypoints[1].hold_s``) or the file;
the command prints it on one line and exits 2.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import MISSING, dataclass, field, fields, is_dataclass, replace
from pathlib import Path
from typing import Any, get_args, get_origin, get_type_hints

from common.vehicle import load_vehicle
from common.world import Observer, ObserverError, check_groups


class ConfigError(ValueError):
    """A configuration that cannot be flown; the message names the key or the file."""


def _key(*, doc: str, lo: float | None = None, hi: float | None = None,
         choices: tuple | None = None, default=MISSING, default_factory=MISSING):
    meta = {"doc": doc, "lo": lo, "hi": hi, "choices": choices}
    if default_factory is not MISSING:
        return field(default_factory=default_factory, metadata=meta)
    return field(default=default, metadata=meta)


_F450 = load_vehicle("f450")  # the defaults are the SITL's airframe, from its one file


@dataclass(frozen=True)
class VehicleSection:
    """The vehicle the guidance models (defaults: the SITL's F450, common/vehicles/f450.json)."""

    mass_kg: float = _key(default=_F450.mass, lo=0.01, hi=100.0, doc="kg")
    inertia_kg_m2: tuple[float, float, float] = _key(
        default=tuple(_F450.principal_inertia), lo=1e-6, hi=100.0,
        doc="principal moments about body x, y, z (FRD), kg m^2")
    hover_thrust: float = _key(default=round(_F450.hover_thrust_fraction, 4), lo=0.05, hi=0.95,
                               doc="fraction of maximum collective thrust that hovers "
                                   "(PX4 MPC_THR_HOVER); attitude setpoints are scaled by it")
    collision_radius_m: float = _key(default=_F450.collision_radius, lo=0.01, hi=5.0,
                                     doc="the ball that must stay clear of every obstacle, m")
    max_tilt_rad: float = _key(default=0.35, lo=0.05, hi=1.2, doc="rad")
    max_speed_m_s: float = _key(default=2.5, lo=0.1, hi=30.0, doc="each velocity component")


@dataclass(frozen=True)
class MavlinkSection:
    url: str = _key(default="udpout:127.0.0.1:14540",
                    doc="udpout:HOST:PORT (send to the autopilot listening there: the SITL's "
                        "--mavlink udpin) or udpin:HOST:PORT (listen; answer the vehicle)")
    system: int = _key(default=1, lo=1, hi=255, doc="our MAVLink system id (the vehicle's)")
    component: int = _key(default=191, lo=1, hi=255, doc="our component id (191: onboard "
                                                         "computer)")
    target_system: int = _key(default=1, lo=1, hi=255, doc="the autopilot's system id")
    target_component: int = _key(default=1, lo=1, hi=255, doc="the autopilot's component id")
    signing_key: str = _key(default="", doc="file of 64 hex characters (MAVLink 2 signing); "
                                            "empty: unsigned. Under systemd: a credential name")


@dataclass(frozen=True)
class ViconSection:
    url: str = _key(default="udpin:127.0.0.1:51001", doc="where the Tracker's UDP Object "
                                                         "Stream arrives")
    object: str = _key(default="tacguide", doc="the tracked object's name")
    rate_hz: float = _key(default=100.0, lo=1.0, hi=2000.0, doc="the Tracker's frame rate")
    latency_s: float = _key(default=0.005, lo=0.0, hi=0.5,
                            doc="capture to arrival of the least delayed frame, s")
    room_axes: str = _key(default="NED", choices=("NED", "ENU", "YUP"),
                          doc="the room frame's axes")
    room_origin_ned: tuple[float, float, float] = _key(default=(0.0, 0.0, 0.0), lo=-1e4,
                                                       hi=1e4, doc="the room origin in NED, m")
    forward_to_autopilot: bool = _key(default=True, doc="send the fused pose to the autopilot "
                                                        "as external-vision ODOMETRY")


@dataclass(frozen=True)
class PoseSection:
    source: str = _key(default="odometry", choices=("odometry", "vicon"),
                       doc="odometry: MAVLink ODOMETRY (LOCAL_POSITION_NED + "
                           "ATTITUDE_QUATERNION fallback); vicon: the [pose.vicon] stream")
    stale_s: float = _key(default=0.3, lo=0.02, hi=5.0,
                          doc="a pose older than this brakes and holds, s")
    land_after_s: float = _key(default=3.0, lo=0.1, hi=60.0,
                               doc="a pose stale this long lands the vehicle, s")
    vicon: ViconSection = _key(default_factory=ViconSection, doc="motion capture")


@dataclass(frozen=True)
class ObserverSection:
    """Someone the vehicle hides from (the world file's observer, common/world.py)."""

    position_ned: tuple[float, float, float] = _key(default=(0.0, 0.0, -1.0), lo=-1e5, hi=1e5,
                                                    doc="where the observer's eye is, N, E, D m")
    range_m: float = _key(default=0.0, lo=0.0, hi=1e5, doc="detection range, m (0: unlimited)")
    fov_direction_ned: tuple[float, float, float] = _key(
        default=(0.0, 0.0, 0.0), lo=-1e3, hi=1e3,
        doc="the direction it looks along, NED, any length ((0, 0, 0): it sees all round)")
    fov_half_angle_deg: float = _key(default=180.0, lo=0.1, hi=180.0,
                                     doc="half angle of its view cone, deg (with a direction)")
    weight: float = _key(default=1.0, lo=0.0, hi=1e6,
                         doc="its importance (> 0), or with a group its probability (0 .. 1)")
    name: str = _key(default="", doc="a label for logs and reports")
    group: str = _key(default="", doc="a suspected observer's name: the observers sharing it "
                                      "are its candidate positions, one of them (or none) "
                                      "real; their probabilities sum to at most 1")

    def __post_init__(self) -> None:
        try:  # the world file's rules (common/world.py), one implementation
            Observer(self.position_ned, weight=self.weight, group=self.group or None)
        except ObserverError as exc:
            raise ConfigError(f"guidance.observers: {exc}") from None


@dataclass(frozen=True)
class GuidanceSection:
    world: str = _key(default="lwall_cage", doc="world file, or a shipped world's name")
    rate_hz: float = _key(default=10.0, lo=2.0, hi=50.0, doc="guidance ticks per second: one "
                                                             "MPC solve, one horizon stage")
    horizon: int = _key(default=20, lo=2, hi=100, doc="MPC stages")
    cover: str = _key(default="auto", choices=("auto", "wall", "sight", "both", "none"),
                      doc="wall: near obstacles (the thesis); sight: out of the observers' "
                          "sight; both; none: shortest path; auto: sight with observers, else "
                          "wall")
    observers: tuple[ObserverSection, ...] = _key(
        default=(), doc="who the vehicle hides from (none here: the world file's; "
                        "tacguide/<vehicle>/observers over zenoh replaces them in flight)")

    def __post_init__(self) -> None:
        try:
            check_groups(((o.group or None, o.weight) for o in self.observers),
                         "guidance.observers")
        except ObserverError as exc:
            raise ConfigError(str(exc)) from None


@dataclass(frozen=True)
class SetpointSection:
    kind: str = _key(default="position", choices=("position", "attitude"),
                     doc="position: SET_POSITION_TARGET_LOCAL_NED; attitude: SET_ATTITUDE_TARGET")
    rate_hz: float = _key(default=50.0, lo=10.0, hi=250.0, doc="stream rate, sampled from the "
                                                               "latest MPC plan")
    lead_s: float = _key(default=0.1, lo=0.0, hi=1.0,
                         doc="position setpoints sample the plan this far ahead of now, s")


@dataclass(frozen=True)
class Waypoint:
    goal: tuple[float, float, float] = _key(default=(0.0, 0.0, -1.0), lo=-1e5, hi=1e5,
                                            doc="N, E, D in metres")
    hold_s: float = _key(default=0.0, lo=0.0, hi=3600.0, doc="hold there before the next, s")


@dataclass(frozen=True)
class MissionSection:
    waypoints: tuple[Waypoint, ...] = _key(default=(), doc="goals in order (--goal replaces "
                                                           "them with one)")
    at_end: str = _key(default="hold", choices=("hold", "land", "return"),
                       doc="after the last waypoint: hold there, land, or fly back to the "
                           "start and land")
    takeoff: str = _key(default="command", choices=("command", "offboard"),
                        doc="command: MAV_CMD_NAV_TAKEOFF to the first goal's height; "
                            "offboard: enter OFFBOARD on the ground and climb under guidance")
    takeoff_timeout_s: float = _key(default=30.0, lo=1.0, hi=600.0, doc="s")


@dataclass(frozen=True)
class MapSource:
    key: str = _key(default="", doc="zenoh key expression (empty: tacguide/<vehicle>/map/"
                                    "<mode>); a ROS topic through zenoh-bridge-ros2dds is its "
                                    "name without the leading /, rmw_zenoh's keys take a * for "
                                    "the hash")
    mode: str = _key(default="replace", choices=("replace", "add"),
                     doc="replace: each message is the whole map of this source; add: scans "
                         "accumulated, deduplicated per voxel, oldest dropped past the budget")
    format: str = _key(default="pointcloud2", choices=("pointcloud2", "xyz_f32"),
                       doc="the payload when the sample's zenoh encoding does not say")
    frame: str = _key(default="tacguide_ned", doc="frame of xyz_f32 payloads (PointCloud2 "
                                                  "carries its frame_id)")
    budget_points: int = _key(default=500_000, lo=1, hi=50_000_000, doc="points kept at most")
    max_points: int = _key(default=2_000_000, lo=1, hi=100_000_000,
                           doc="a larger message is refused")


@dataclass(frozen=True)
class FrameTransformSection:
    id: str = _key(default="map_enu", doc="a cloud's frame_id")
    rotation: str = _key(default="enu", choices=("ned", "enu", "flu"),
                         doc="the frame's axes, turned into NED once at the boundary")
    translation_m: tuple[float, float, float] = _key(default=(0.0, 0.0, 0.0), lo=-1e6, hi=1e6,
                                                     doc="the frame's origin in NED, m")


@dataclass(frozen=True)
class ZenohSection:
    enabled: bool = _key(default=False, doc="maps and goals in, state out over Eclipse Zenoh "
                                            "(on with any --zenoh-* or --map-key flag)")
    vehicle: str = _key(default="default", doc="the key namespace: tacguide/<vehicle>/...")
    mode: str = _key(default="peer", choices=("peer", "client"), doc="zenoh session mode")
    connect: tuple[str, ...] = _key(default=("tcp/127.0.0.1:7447",),
                                    doc="endpoints to connect to (a router on this machine)")
    listen: tuple[str, ...] = _key(default=("tcp/127.0.0.1:0",), doc="endpoints a peer "
                                                                    "listens on (loopback)")
    multicast_scouting: bool = _key(default=False, doc="zenoh's multicast discovery")
    config_file: str = _key(default="", doc="a zenoh JSON5 file passed through (TLS, "
                                            "user/password, shared memory); our keys go over it")
    publish_hz: float = _key(default=10.0, lo=0.5, hi=50.0, doc="state and pose publishing rate")
    map_min_interval_s: float = _key(default=0.5, lo=0.0, hi=10.0,
                                     doc="at most one map rebuild per this many seconds (maps "
                                         "arriving meanwhile coalesce), so the tick keeps its "
                                         "share of the interpreter")
    maps: tuple[MapSource, ...] = _key(default=(MapSource(mode="replace"), MapSource(mode="add")),
                                       doc="map subscriptions")
    frames: tuple[FrameTransformSection, ...] = _key(default=(), doc="transforms of cloud "
                                                                     "frames into NED")


@dataclass(frozen=True)
class LiveSection:
    enabled: bool = _key(default=False, doc="serve the live view (Foxglove WebSocket protocol)")
    host: str = _key(default="127.0.0.1", doc="address the live view binds to (keep loopback; "
                                              "tunnel with ssh -L)")
    port: int = _key(default=8765, lo=0, hi=65535, doc="TCP port of the live view (0: any free)")
    record: bool = _key(default=True, doc="write every flight's channels to an MCAP file")
    mcap_dir: str = _key(default="", doc="directory of the MCAP recordings (empty: the log "
                                         "directory, beside the tlog)")


@dataclass(frozen=True)
class LogSection:
    dir: str = _key(default="", doc="where the tlog goes (empty: no tlog)")
    level: str = _key(default="info", choices=("debug", "info", "warning"),
                      doc="structured log lines on stderr at this level and above")


@dataclass(frozen=True)
class SiteSection:
    """An outdoor site (issue 15 part 3): a dense window that scrolls over a coarse site map
    (guidance/scale/). Off: the one dense map of the world, as in the cage."""

    enabled: bool = _key(default=False, doc="fly the world as a site: the window and the "
                                            "coarse route instead of one dense map")
    points: str = _key(default="", doc="a .npy file of (N, 3) NED m obstacle points as the "
                                       "site map (empty: the world's boxes and the ground "
                                       "sampled every spacing_m); zenoh scans are merged in")
    spacing_m: float = _key(default=0.1, lo=0.02, hi=1.0, doc="surface sample spacing of the "
                                                             "world's boxes and the ground, m")
    coarse_m: float = _key(default=1.0, lo=0.25, hi=10.0, doc="coarse cell edge of the site "
                                                             "map and the route, m")
    window_half_m: tuple[float, float, float] = _key(
        default=(6.0, 6.0, 4.0), lo=1.0, hi=50.0, doc="the dense window's half extents N, E, D, "
                                                      "m (0.1 m voxels)")
    window_edge_m: float = _key(default=1.5, lo=0.0, hi=20.0,
                                doc="a new window when the vehicle is this near an inner face, m")
    lookahead_m: float = _key(default=3.0, lo=0.0, hi=40.0,
                              doc="the window's centre this far ahead of the vehicle, m (at "
                                  "most min(half N, E) - edge - 1)")
    rescroll_m: float = _key(default=2.5, lo=0.1, hi=40.0, doc="a new window and route every "
                                                              "this many metres flown")
    alt_min_m: float = _key(default=1.0, lo=0.0, hi=1000.0, doc="the route's lowest height "
                                                               "above the ground, m")
    alt_max_m: float = _key(default=12.0, lo=0.5, hi=1000.0, doc="the route's highest, m")

    def __post_init__(self) -> None:
        room = min(self.window_half_m[:2]) - self.window_edge_m - 1.0
        if self.window_edge_m >= min(self.window_half_m):
            raise ConfigError(f"site.window_edge_m: {self.window_edge_m:g} must be below the "
                              f"smallest half extent ({min(self.window_half_m):g} m)")
        if self.lookahead_m > room:
            raise ConfigError(f"site.lookahead_m: {self.lookahead_m:g} is more than "
                              f"min(window_half_m N, E) - window_edge_m - 1 = {room:g} m")
        if self.alt_max_m <= self.alt_min_m:
            raise ConfigError(f"site.alt_max_m: {self.alt_max_m:g} must exceed alt_min_m "
                              f"{self.alt_min_m:g}")


@dataclass(frozen=True)
class DaemonConfig:
    vehicle: VehicleSection = _key(default_factory=VehicleSection, doc="the modelled vehicle")
    mavlink: MavlinkSection = _key(default_factory=MavlinkSection, doc="the autopilot link")
    pose: PoseSection = _key(default_factory=PoseSection, doc="where the pose comes from")
    guidance: GuidanceSection = _key(default_factory=GuidanceSection, doc="the guidance stack")
    setpoints: SetpointSection = _key(default_factory=SetpointSection, doc="what is streamed")
    mission: MissionSection = _key(default_factory=MissionSection, doc="what is flown")
    zenoh: ZenohSection = _key(default_factory=ZenohSection, doc="the robot's data bus")
    live: LiveSection = _key(default_factory=LiveSection, doc="the live view and recordings")
    site: SiteSection = _key(default_factory=SiteSection, doc="an outdoor site on a scrolling "
                                                             "window")
    log: LogSection = _key(default_factory=LogSection, doc="logs")


# ---------------------------------------------------------------------------------- loading
def _type_name(tp) -> str:
    origin = get_origin(tp)
    if origin is tuple:
        args = get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list of {_type_name(args[0])}"
        return f"a list of {len(args)} numbers"
    return {float: "a number", int: "an integer", str: "a string", bool: "true or false"}.get(
        tp, getattr(tp, "__name__", str(tp)))


def _value(key: str, tp, raw, meta: dict):
    origin = get_origin(tp)
    if is_dataclass(tp):
        if not isinstance(raw, dict):
            raise ConfigError(f"{key}: expected a table, got {raw!r}")
        return _section(key, tp, raw)
    if origin is tuple:
        args = get_args(tp)
        if not isinstance(raw, list):
            raise ConfigError(f"{key}: expected {_type_name(tp)}, got {raw!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_value(f"{key}[{i}]", args[0], v, meta) for i, v in enumerate(raw))
        if len(raw) != len(args):
            raise ConfigError(f"{key}: expected {_type_name(tp)}, got {len(raw)}: {raw!r}")
        return tuple(_value(f"{key}[{i}]", a, v, meta) for i, (a, v) in
                     enumerate(zip(args, raw, strict=True)))
    if tp is bool:
        if not isinstance(raw, bool):
            raise ConfigError(f"{key}: expected true or false, got {raw!r}")
        return raw
    if tp is str:
        if not isinstance(raw, str):
            raise ConfigError(f"{key}: expected a string, got {raw!r}")
        if meta.get("choices") and raw not in meta["choices"]:
            raise ConfigError(f"{key}: expected one of {', '.join(meta['choices'])}, got {raw!r}")
        return raw
    if tp in (int, float):
        if isinstance(raw, bool) or not isinstance(raw, int | float) or \
                (tp is int and not isinstance(raw, int)):  # fmt: skip
            raise ConfigError(f"{key}: expected {_type_name(tp)}, got {raw!r}")
        if not math.isfinite(raw):
            raise ConfigError(f"{key}: expected a finite number, got {raw!r}")
        lo, hi = meta.get("lo"), meta.get("hi")
        if (lo is not None and raw < lo) or (hi is not None and raw > hi):
            raise ConfigError(f"{key}: {raw!r} is outside {lo:g} .. {hi:g}")
        return tp(raw)
    raise ConfigError(f"{key}: unsupported type {tp!r}")  # a schema bug, not a user's


def _section(prefix: str, cls, table: dict):
    known = {f.name: f for f in fields(cls)}
    values = {}
    for name, raw in table.items():
        key = f"{prefix}.{name}" if prefix else name
        if name not in known:
            raise ConfigError(f"{key}: unknown key (expected one of {', '.join(known)})")
        f = known[name]
        values[name] = _value(key, _resolve(cls, f), raw, dict(f.metadata))
    return cls(**values)


def _resolve(cls, f):
    return get_type_hints(cls)[f.name]


def load_config(path: str | Path | None) -> DaemonConfig:
    """The configuration in ``path`` (None: the defaults)."""
    if path is None:
        return DaemonConfig()
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read the configuration ({exc.strerror or exc})") from None
    except UnicodeDecodeError as exc:  # TOML is UTF-8
        raise ConfigError(f"{p}: not UTF-8 text (byte {exc.start})") from None
    try:
        table = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML ({exc})") from None
    return _section("", DaemonConfig, table)


def with_overrides(cfg: DaemonConfig, **dotted: Any) -> DaemonConfig:
    """``cfg`` with ``section__key=value`` replaced (a flag's value, checked as the file's)."""
    for name, raw in dotted.items():
        if raw is None:
            continue
        section, key = name.split("__")
        sec = getattr(cfg, section)
        f = next(f for f in fields(sec) if f.name == key)
        value = _value(f"{section}.{key}", _resolve(type(sec), f), raw, dict(f.metadata))
        cfg = replace(cfg, **{section: replace(sec, **{key: value})})
    return cfg


def to_toml(cfg, comments: bool = False) -> str:
    """The effective configuration as TOML (``--check-config`` prints it); ``comments``: each
    table and key preceded by its documentation, range and choices (deploy/tacguide.toml)."""
    out: list[str] = []

    def doc(f) -> None:
        m = f.metadata
        extra = ""
        if m.get("choices"):
            extra = f" ({' | '.join(m['choices'])})"
        elif m.get("lo") is not None:
            extra = f" ({m['lo']:g} .. {m['hi']:g})"
        out.append(f"# {m.get('doc', '')}{extra}")

    def emit(obj, name: str, header: str, head_field=None) -> None:
        subs = []
        if header:
            out.append("")
            if comments and head_field is not None:
                doc(head_field)
            out.append(header)
        for f in fields(obj):
            v = getattr(obj, f.name)
            if is_dataclass(v):
                subs.append((f"{name}{f.name}", v, False, f))
            elif _is_table_array(type(obj), f):
                subs += [(f"{name}{f.name}", w, True, f) for w in v]  # none: no key at all
            else:
                if comments:
                    doc(f)
                out.append(f"{f.name} = {_toml_value(v)}")
        for sub, v, array, f in subs:
            emit(v, f"{sub}.", f"[[{sub}]]" if array else f"[{sub}]", f)

    emit(cfg, "", "")
    return "\n".join(out).strip() + "\n"


def _is_table_array(cls, f) -> bool:
    args = get_args(_resolve(cls, f))
    return get_origin(_resolve(cls, f)) is tuple and len(args) == 2 and is_dataclass(args[0])


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return repr(v)


DEPLOY_HEADER = """\
# tacguide run: the guidance daemon's configuration (TOML). Every key with its unit, range and
# default: this file is the built-in defaults written out (a test keeps it so; regenerate with
# `python -m service.daemon.config > deploy/tacguide.toml`). Flags override the file; unknown
# keys are refused with the key named. `tacguide run --check-config` prints the effective one.
"""

DEPLOY_FOOTER = """
# Waypoints, flown in order (none by default: --goal N,E,D gives one):
# [[mission.waypoints]]
# goal = [7.0, 2.0, -1.0]   # N, E, D in metres
# hold_s = 2.0              # hold there before the next, s
#
# Observers to hide from (none by default: the world file's; --observer N,E,D[,RANGE] gives
# them on the command line; tacguide/<vehicle>/observers over zenoh replaces them in flight):
# [[guidance.observers]]
# position_ned = [11.0, 1.0, -1.5]
# range_m = 8.0                        # 0: unlimited
# fov_direction_ned = [-1.0, 0.0, 0.0]  # (0, 0, 0): sees all round
# fov_half_angle_deg = 30.0
# group = "sentry"   # a suspected observer: its candidates share a group, weight = probability
"""


def deploy_toml() -> str:
    """deploy/tacguide.toml: the defaults, documented."""
    return DEPLOY_HEADER + "\n" + to_toml(DaemonConfig(), comments=True) + DEPLOY_FOOTER


if __name__ == "__main__":
    print(deploy_toml(), end="")
