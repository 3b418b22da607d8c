"""``tacguide sitl``: run the simulated PX4-like vehicle on MAVLink UDP links, with a Vicon stream.

    tacguide sitl --world FILE --mavlink URL [--mavlink URL ...] [--mocap udpout:HOST:PORT]
                  [--speed X] [--vehicle f450] [--signing-key FILE] [--duration S]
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
    p.set_defaults(func=_run)


def _run(args) -> int:
    from protocol.mavlink import MavlinkError, load_signing_key
    from protocol.world import WorldError, load_world
    from service.sitl_runner import UrlError, parse_udp_url, resolve
    from sitl.endpoint import SigningSetup
    from sitl.params import VehicleParamsError
    from sitl.simulator import Simulator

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
        sim = Simulator(world, vehicle=args.vehicle, signing=signing)
    except (UrlError, WorldError, MavlinkError, VehicleParamsError) as exc:
        return fail(str(exc))
    print(f"tacguide sitl: world {world.name}, vehicle {args.vehicle}, MAVLink "
          f"{', '.join(map(str, links))}" + (f", mocap {mocap}" if mocap else "") +
          f", speed x{args.speed:g}" + (", signed" if signing else ""), flush=True)
    try:
        summary = asyncio.run(_serve(sim, links, mocap, args.speed, args.duration))
    except UrlError as exc:
        return fail(str(exc))
    print(f"tacguide sitl: stopped at t={summary.sim_time:.2f} s (wall {summary.wall_time:.2f} s,"
          f" rx {summary.received}, tx {summary.sent}, mocap {summary.mocap_sent})", flush=True)
    return 0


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
