"""``tacguide run``: the guidance daemon, flying a PX4-style vehicle over MAVLink in real time.

    tacguide run [--config FILE] [--mavlink URL] [--pose odometry|vicon:udpin:HOST:PORT]
                 [--world FILE|NAME] [--goal N,E,D] [--signing-key FILE] [--log-dir DIR]
                 [--setpoint position|attitude] [--observer N,E,D[,RANGE] ...]
                 [--cover wall|sight|both|none] [--check-config]

Everything is validated before any socket opens: a bad key, value, file or flag is one line
naming it and exit status 2. With no configuration file the defaults fly the built-in SITL on
loopback (``make sitl`` in another terminal).
"""

from __future__ import annotations

import asyncio
import os
import signal
import sys
import threading
import time
from pathlib import Path

from service.commands.observer_flags import add_observer_flags, parse_observer
from service.errors import fail


def register(sub) -> None:
    p = sub.add_parser(
        "run", help="the guidance daemon: fly a PX4-style vehicle over MAVLink",
        description="Read the pose (MAVLink ODOMETRY or a Vicon stream), run the guidance stack "
        "at a fixed rate and stream setpoints over MAVLink; as a systemd notify service or in a "
        "terminal. Flags override the configuration file (deploy/tacguide.toml documents it).")
    p.add_argument("--config", metavar="FILE", help="TOML configuration (default: built-in)")
    p.add_argument("--mavlink", metavar="URL", help="udpout:HOST:PORT or udpin:HOST:PORT")
    p.add_argument("--pose", metavar="SOURCE",
                   help="odometry, or vicon:udpin:HOST:PORT (the Tracker's UDP stream)")
    p.add_argument("--world", metavar="FILE|NAME", help="world file or shipped world name")
    p.add_argument("--goal", metavar="N,E,D", help="fly there (replaces the file's waypoints)")
    p.add_argument("--at-end", choices=("hold", "land", "return"), help="after the last goal")
    p.add_argument("--signing-key", metavar="FILE", help="MAVLink 2 signing key (64 hex)")
    p.add_argument("--log-dir", metavar="DIR", help="write the tlog here")
    p.add_argument("--setpoint", choices=("position", "attitude"), help="what to stream")
    add_observer_flags(p)
    z = p.add_argument_group("zenoh (maps and goals in, state out)")
    z.add_argument("--zenoh-connect", action="append", metavar="ENDPOINT",
                   help="connect to this zenoh endpoint, e.g. tcp/127.0.0.1:7447 (repeatable)")
    z.add_argument("--zenoh-listen", action="append", metavar="ENDPOINT",
                   help="listen on this zenoh endpoint, e.g. tcp/127.0.0.1:7448 (repeatable)")
    z.add_argument("--map-key", action="append", metavar="KEY",
                   help="take whole maps from this zenoh key (repeatable; default "
                   "tacguide/<vehicle>/map/replace and .../map/add)")
    z.add_argument("--vehicle", metavar="NAME", help="the zenoh namespace tacguide/NAME/...")
    p.add_argument("--live", metavar="HOST:PORT",
                   help="serve a live 3D view (Foxglove WebSocket protocol) there, e.g. "
                   "127.0.0.1:8765 (keep loopback; tunnel with ssh -L)")
    p.add_argument("--check-config", action="store_true",
                   help="validate, print the effective configuration and exit")
    p.set_defaults(func=_run)


def _goal(text: str) -> tuple[float, float, float]:
    try:
        v = tuple(float(x) for x in text.split(","))
    except ValueError:
        v = ()
    if len(v) != 3 or not all(map(_finite, v)):
        raise ValueError(f"--goal {text!r}: expected three numbers N,E,D in metres")
    return v


def _finite(x: float) -> bool:
    return x == x and abs(x) != float("inf")


def effective_config(args):
    """The configuration file with the flags laid over it (ConfigError / ValueError name it)."""
    from dataclasses import replace

    from service.daemon.config import Waypoint, load_config, with_overrides

    cfg = load_config(args.config)
    pose, vicon_url = args.pose, None
    if pose is not None:
        if pose.startswith("vicon:"):
            pose, vicon_url = "vicon", pose[len("vicon:"):]
        elif pose != "odometry":
            raise ValueError(f"--pose {args.pose!r}: expected odometry or vicon:udpin:HOST:PORT")
    cfg = with_overrides(cfg, mavlink__url=args.mavlink, pose__source=pose,
                         guidance__world=args.world, mavlink__signing_key=args.signing_key,
                         log__dir=args.log_dir, setpoints__kind=args.setpoint,
                         guidance__cover=args.cover, mission__at_end=args.at_end)
    if vicon_url is not None:
        cfg = replace(cfg, pose=replace(cfg.pose, vicon=replace(cfg.pose.vicon, url=vicon_url)))
    if args.goal is not None:
        wp = (Waypoint(goal=_goal(args.goal)),)
        cfg = replace(cfg, mission=replace(cfg.mission, waypoints=wp))
    if args.observer:
        cfg = replace(cfg, guidance=replace(cfg.guidance, observers=tuple(
            _observer_section(parse_observer(x)) for x in args.observer)))
    if args.live is not None:
        from service.live.config import parse_live_flag

        cfg = replace(cfg, live=parse_live_flag(args.live, cfg.live))
    return _zenoh_flags(cfg, args)


def _observer_section(o):
    from service.daemon.config import ObserverSection

    return ObserverSection(position_ned=tuple(float(v) for v in o.position),
                           range_m=o.range or 0.0, name=o.name)


def check_cover(cfg, world) -> tuple:
    """The observers the daemon starts with; a sight cover with nobody to hide from and no
    zenoh to hear of them is refused (ValueError naming guidance.cover)."""
    from guidance.planner import CoverMode
    from service.daemon.build import configured_observers, cover_mode

    observers = configured_observers(cfg, world.observers)
    mode = cover_mode(cfg, observers)
    if mode in (CoverMode.SIGHT, CoverMode.BOTH) and not observers and not cfg.zenoh.enabled:
        raise ValueError(f"guidance.cover = {mode.value}: no observers to hide from; give "
                         "--observer N,E,D, [[guidance.observers]], a world that lists them, or "
                         "zenoh (tacguide/<vehicle>/observers)")
    return observers


def _zenoh_flags(cfg, args):
    from dataclasses import replace

    from service.daemon.config import MapSource, with_overrides

    flags = (args.zenoh_connect, args.zenoh_listen, args.map_key, args.vehicle)
    if not any(f is not None for f in flags):
        return cfg
    z = replace(cfg.zenoh, enabled=True)
    if args.zenoh_connect:
        z = replace(z, connect=tuple(args.zenoh_connect))
    if args.zenoh_listen:
        z = replace(z, listen=tuple(args.zenoh_listen))
    if args.zenoh_connect and not args.zenoh_listen and z.mode == "peer":
        z = replace(z, listen=())
    if args.map_key:
        z = replace(z, maps=tuple(MapSource(key=k, mode="replace") for k in args.map_key))
    cfg = replace(cfg, zenoh=z)
    return with_overrides(cfg, zenoh__vehicle=args.vehicle)


def signing_key_path(name: str) -> Path:
    """A key file, or under systemd a credential name (LoadCredential=) when it has no '/'."""
    creds = os.environ.get("CREDENTIALS_DIRECTORY")
    if creds and "/" not in name:
        return Path(creds) / name
    return Path(name)


def _run(args) -> int:
    import numpy as np

    from common.world import WorldError, load_world
    from protocol.mavlink import MavlinkError, load_signing_key
    from service.daemon.config import ConfigError, to_toml
    from service.sitl_runner import UrlError, parse_udp_url, resolve
    from service.zenoh_session import ZenohConfigError

    try:
        cfg = effective_config(args)
        mavlink = parse_udp_url(cfg.mavlink.url, "mavlink.url")
        resolve(mavlink)
        mocap = None
        if cfg.pose.source == "vicon":
            mocap = parse_udp_url(cfg.pose.vicon.url, "pose.vicon.url", allow=("udpin",))
            resolve(mocap)
        world = load_world(cfg.guidance.world)
        key = load_signing_key(signing_key_path(cfg.mavlink.signing_key)) \
            if cfg.mavlink.signing_key else None
        if cfg.zenoh.enabled:
            from service.daemon.zenoh_link import check_zenoh

            check_zenoh(cfg)
        for w in cfg.mission.waypoints:
            if not bool(world.in_bounds(np.asarray(w.goal))):
                raise ValueError(f"goal {list(w.goal)}: outside the world {world.name!r}'s bounds")
        check_cover(cfg, world)
    except (ConfigError, UrlError, WorldError, MavlinkError, ZenohConfigError, ValueError) as exc:
        return fail(str(exc))
    if args.check_config:
        print(to_toml(cfg), end="")
        return 0
    if not cfg.mission.waypoints:
        print("tacguide run: no goal (--goal N,E,D or [[mission.waypoints]]): the vehicle will "
              "take off and hold", file=sys.stderr, flush=True)
    from service.daemon.log import EventLog

    log = EventLog(cfg.log.level)
    try:
        code = asyncio.run(_serve(cfg, world, mavlink, mocap, key, log))
    except UrlError as exc:
        return fail(str(exc))
    # Every socket, session, thread and file was closed above; skip the interpreter's teardown
    # (numba, zenoh, matplotlib finalisers: up to a second on a loaded machine), so that a
    # SIGTERM ends the process within a second of the signal.
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def build_core(cfg, world, key, start: float):
    from guidance.obstacle_map import ObstacleMap
    from service.daemon.core import DaemonCore

    if cfg.site.enabled:  # the world as a site: a scrolling window (service/daemon/site_source.py)
        from service.daemon.site_source import site_core

        core = site_core(cfg, world, start=start, observers=check_cover(cfg, world))
    else:
        omap = ObstacleMap.from_world(world, resolution=0.1, vehicle_radius=cfg.vehicle.
                                      collision_radius_m, surface_spacing=0.05)
        core = DaemonCore(cfg, omap, start=start, observers=check_cover(cfg, world))
    if key is not None:
        core.link.codec.setup_signing(key, time.time())
    return core


async def _serve(cfg, world, mavlink, mocap, key, log) -> int:
    from service.daemon.runner import run_daemon
    from service.daemon.tlog import Tlog
    from service.daemon.warmup import warm_up

    loop = asyncio.get_running_loop()
    core = build_core(cfg, world, key, loop.time())
    stop = asyncio.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    warm = threading.Event()
    core.warm = warm  # the core waits for it before leaving waiting_for_pose
    threading.Thread(target=warm_up, args=(core, warm, log), name="warm-up", daemon=True).start()
    tlog = None
    if cfg.log.dir:
        stamp = time.strftime("%Y%m%d-%H%M%S")
        tlog = Tlog(Path(cfg.log.dir) / f"tacguide-{stamp}.tlog")
        log({"t": round(loop.time(), 4), "event": "tlog", "path": str(tlog.path)})
    plugins = []
    view = _live_view(core, cfg, world, log, loop.time())
    if view is not None:
        plugins.append(view)
    site = None
    if cfg.site.enabled:
        from service.daemon.site_source import SiteWorker

        site = SiteWorker(core.stack)
        site.start()
        plugins.append(site)
    if cfg.zenoh.enabled:
        from service.daemon.zenoh_link import DaemonZenoh, subscriptions

        bus = DaemonZenoh(cfg, core.stack.omap, (world.bounds.min, world.bounds.max))
        if site is not None:
            bus.updater.site = site.submit_scan  # scans to the site map, not composed
        bus.start()
        plugins.append(bus)
        log({"t": round(loop.time(), 4), "event": "zenoh", "vehicle": cfg.zenoh.vehicle,
             "mode": cfg.zenoh.mode, "connect": list(cfg.zenoh.connect),
             "listen": list(cfg.zenoh.listen),
             "maps": [s.key for s in subscriptions(cfg)]})
    try:
        summary = await run_daemon(core, mavlink, mocap, stop=stop, log=log, tlog=tlog,
                                   plugins=tuple(plugins))
    finally:
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.remove_signal_handler(sig)
        for plugin in plugins:
            await asyncio.to_thread(plugin.close)
    log({"t": round(loop.time(), 4), "event": "exit", "state": summary.state,
         "reason": summary.reason, "rx": summary.received, "tx": summary.sent,
         "mocap": summary.mocap})
    return 0


class _LiveTick:
    """The live view as a runner plugin: a snapshot handed over after each tick."""

    def __init__(self, view):
        self.view = view

    def poll(self, core, now: float, ticked: bool) -> None:
        if ticked:
            self.view(core, now)

    def close(self) -> None:
        self.view.close()


def _live_view(core, cfg, world, log, now: float):
    """The Foxglove live view and the MCAP recording beside the tlog, if either is on."""
    if not (cfg.live.enabled or (cfg.live.record and (cfg.live.mcap_dir or cfg.log.dir))):
        return None  # nothing to serve or record: foxglove is not even imported
    from service.live.hook import attach_live_view
    from service.live.view import LiveError

    try:
        view = attach_live_view(core, cfg.live, world, log_dir=cfg.log.dir, scene=world.name)
    except LiveError as exc:  # a port in use: fly on without the view, and say so
        log({"t": round(now, 4), "event": "error", "where": "live view", "error": str(exc)})
        return None
    if view is None:
        return None
    if view.port:
        log({"t": round(now, 4), "event": "live", "url": f"ws://{cfg.live.host}:{view.port}"})
    if getattr(view, "mcap_path", None):
        log({"t": round(now, 4), "event": "mcap", "path": str(view.mcap_path)})
    return _LiveTick(view)
