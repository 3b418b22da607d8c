"""``tacguide sitl``: run the simulated PX4-like vehicle on MAVLink UDP links, with a Vicon stream.

    tacguide sitl --world FILE --mavlink URL [--mavlink URL ...] [--mocap udpout:HOST:PORT]
                  [--speed X] [--vehicle f450] [--signing-key FILE] [--duration S]
                  [--link-loss P --link-latency S --link-jitter S] [--mocap-loss P ...]
                  [--wind N,E,D --gust M/S] [--seed N]
"""

from __future__ import annotations

import asyncio
import signal
import time

from service.errors import fail


def register(sub) -> None:
    p = sub.add_parser(
        "sitl", help="run the simulated vehicle (MAVLink over UDP, Vicon stream)",
        description="Run the simulated PX4-like quadrotor: MAVLink 2 over UDP as system 1 "
        "component 1, a Vicon Tracker UDP Object Stream of its pose, physics at 1 kHz. "
        "Stops on SIGINT/SIGTERM or after --duration simulated seconds.")
    p.add_argument("--world", required=True, metavar="FILE",
                   help="world JSON file, or a shipped world's name (box_room, lwall_cage)")
    p.add_argument("--mavlink", action="append", required=True, metavar="URL",
                   help="udpout:HOST:PORT (send to a ground station listening there, like PX4 "
                   "SITL's 14550 link) or udpin:HOST:PORT (listen); repeat for more links")
    p.add_argument("--mocap", metavar="udpout:HOST:PORT",
                   help="send the Vicon UDP Object Stream there (Tracker's default port 51001)")
    p.add_argument("--speed", type=float, default=1.0, metavar="X",
                   help="simulated seconds per wall second (default 1: real time)")
    p.add_argument("--vehicle", default="f450", metavar="NAME",
                   help="airframe: a shipped name (f450, crazyflie) or a JSON file")
    p.add_argument("--signing-key", metavar="FILE",
                   help="MAVLink 2 signing key: a file of 64 hex characters; unsigned, badly "
                   "signed and replayed messages are then dropped")
    p.add_argument("--duration", type=float, metavar="S",
                   help="stop after this many simulated seconds (default: run until stopped)")
    faults = p.add_argument_group("fault injection (seeded, for tests)")
    faults.add_argument("--link-loss", type=float, default=0.0, metavar="P",
                        help="probability 0..1 that a MAVLink datagram is dropped, each way")
    faults.add_argument("--link-latency", type=float, default=0.0, metavar="S",
                        help="fixed MAVLink delay in seconds, each way")
    faults.add_argument("--link-jitter", type=float, default=0.0, metavar="S",
                        help="extra MAVLink delay uniform in [0, S] seconds (may reorder)")
    faults.add_argument("--mocap-rate", type=float, default=100.0, metavar="HZ",
                        help="Vicon frame rate (default 100)")
    faults.add_argument("--mocap-loss", type=float, default=0.0, metavar="P",
                        help="probability 0..1 that a Vicon frame is dropped")
    faults.add_argument("--mocap-latency", type=float, default=0.005, metavar="S",
                        help="Vicon delay in seconds (default 0.005)")
    faults.add_argument("--mocap-noise", type=float, default=0.0005, metavar="M",
                        help="Vicon position noise, standard deviation per axis in metres")
    faults.add_argument("--wind", default="0,0,0", metavar="N,E,D",
                        help="steady wind in NED m/s (the direction the air moves towards)")
    faults.add_argument("--gust", type=float, default=0.0, metavar="M/S",
                        help="gust standard deviation per axis, m/s")
    faults.add_argument("--seed", type=int, default=0, help="seed of every random fault")
    p.set_defaults(func=_run)


def _run(args) -> int:
    from common.vehicle import VehicleError
    from common.world import WorldError, load_world
    from protocol.mavlink import MavlinkError, load_signing_key
    from service.sitl_runner import UrlError, parse_udp_url, resolve
    from sitl.endpoint import SigningSetup
    from sitl.simulator import Simulator  # its link half: numba loads later, behind the link

    if not args.speed > 0:
        return fail(f"--speed {args.speed}: expected a number > 0")
    if args.duration is not None and not args.duration > 0:
        return fail(f"--duration {args.duration}: expected a number of seconds > 0")
    try:
        links = [parse_udp_url(u, "--mavlink") for u in args.mavlink]
        mocap = parse_udp_url(args.mocap, "--mocap", allow=("udpout",)) if args.mocap else None
        for url in links + ([mocap] if mocap else []):
            resolve(url)
        world = load_world(args.world)
        signing = None
        if args.signing_key:
            signing = SigningSetup(load_signing_key(args.signing_key), time.time())
        link_faults, mocap_cfg, wind = _faults(args)
        sim = Simulator(world, vehicle=args.vehicle, signing=signing, link_faults=link_faults,
                        mocap=mocap_cfg, wind=wind, seed=args.seed, defer_vehicle=True)
    except (UrlError, WorldError, MavlinkError, VehicleError, ValueError) as exc:
        return fail(str(exc))
    # No warm-up here: run_sitl puts the vehicle on the link first and compiles behind it.
    print(f"tacguide sitl: world {world.name}, vehicle {args.vehicle}, MAVLink "
          f"{', '.join(map(str, links))}" + (f", mocap {mocap}" if mocap else "") +
          f", speed x{args.speed:g}" + (", signed" if signing else ""), flush=True)
    try:
        summary = asyncio.run(_serve(sim, links, mocap, args.speed, args.duration))
    except UrlError as exc:
        return fail(str(exc))
    except ValueError as exc:  # the airframe is loaded behind the link: its errors come here
        from sitl.params import VehicleParamsError

        if isinstance(exc, VehicleParamsError):
            return fail(str(exc))
        raise
    ev = sim.endpoint.vision
    refused = ", ".join(f"{k} {n}" for k, n in sorted(ev.refused.items())) or "none"
    print(f"tacguide sitl: stopped at t={summary.sim_time:.2f} s (wall {summary.wall_time:.2f} s,"
          f" rx {summary.received}, tx {summary.sent}, mocap {summary.mocap_sent}, external "
          f"vision {ev.valid} (refused: {refused}))", flush=True)
    return 0


def _faults(args):
    """The fault options as the simulator's configuration; ValueError names the option."""
    import numpy as np

    from sitl.faults import FaultConfig
    from sitl.mocap import MocapConfig

    def config(prefix, loss, latency, jitter=0.0):
        try:
            return FaultConfig(loss=loss, latency_s=latency, jitter_s=jitter)
        except ValueError as exc:
            raise ValueError(f"--{prefix}-loss/--{prefix}-latency: {exc}") from None

    link = config("link", args.link_loss, args.link_latency, args.link_jitter)
    if not args.mocap_rate > 0 or not args.mocap_noise >= 0:
        raise ValueError("--mocap-rate must be > 0 and --mocap-noise >= 0")
    mocap = MocapConfig(rate_hz=args.mocap_rate, pos_noise_m=args.mocap_noise,
                        faults=config("mocap", args.mocap_loss, args.mocap_latency))
    try:
        steady = np.array([float(v) for v in args.wind.split(",")])
    except ValueError:
        steady = np.array([])
    if steady.shape != (3,) or not np.all(np.isfinite(steady)):
        raise ValueError(f"--wind {args.wind!r}: expected three numbers N,E,D in m/s")
    if not args.gust >= 0:
        raise ValueError(f"--gust {args.gust}: expected a standard deviation >= 0 in m/s")
    wind = None
    if np.any(steady != 0) or args.gust > 0:
        from sitl.environment import Wind  # numba kernels: imported only when there is wind

        wind = Wind(steady_ned=steady, gust_std=np.full(3, args.gust), seed=args.seed)
    return (None if link.perfect else link), mocap, wind


async def _serve(sim, links, mocap, speed, duration):
    from service.sitl_runner import run_sitl

    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    try:
        return await run_sitl(sim, links, mocap, speed=speed, duration=duration, stop=stop,
                              status=lambda line: print(line, flush=True))
    finally:
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.remove_signal_handler(sig)
