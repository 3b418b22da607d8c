"""``tacguide observers``: tell a running daemon who to hide from, over zenoh (issue 14).

    tacguide observers (--observer N,E,D[,RANGE] ... | --world NAME | --clear)
                       --connect tcp/127.0.0.1:7447 [--listen ENDPOINT] [--vehicle NAME]
                       [--timeout 5]

Publishes one message on ``tacguide/<vehicle>/observers`` (protocol/observers_message.py: the
set replaces the daemon's last one; ``--clear`` sends the empty set) and prints the daemon's
answer from ``observers/ack``. Exit status: 0 accepted, 1 refused, 2 a bad flag or no daemon
answered within ``--timeout`` s. Observers that move: run it again (or publish the same JSON
from your own program) as often as they do.
"""

from __future__ import annotations

import json
import threading
import time

from service.commands.observer_flags import parse_observer


def register(sub) -> None:
    p = sub.add_parser("observers", help="tell a running daemon who to hide from (zenoh)",
                       description="Publish observers (NED m) to a running tacguide daemon on "
                       "tacguide/<vehicle>/observers and print its answer.")
    who = p.add_mutually_exclusive_group(required=True)
    who.add_argument("--observer", action="append", metavar="N,E,D[,RANGE]",
                     help="an observer at N,E,D (NED m), optional range m; repeatable")
    who.add_argument("--world", help="the observers a world file lists")
    who.add_argument("--clear", action="store_true", help="nobody is watching any more")
    p.add_argument("--vehicle", default="default", help="the daemon's vehicle name")
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="zenoh endpoint to connect to (e.g. tcp/127.0.0.1:7447)")
    p.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                   help="zenoh endpoint to listen on as a peer instead")
    p.add_argument("--timeout", type=float, default=5.0, help="wait this long for the answer, s")
    p.set_defaults(func=_run)


def _observers(args) -> tuple:
    from common.world import load_world

    if args.clear:
        return ()
    if args.world is not None:
        world = load_world(args.world)
        if not world.observers:
            raise ValueError(f"--world {args.world!r}: the world lists no observers")
        return world.observers
    return tuple(parse_observer(x) for x in args.observer)


def _run(args) -> int:
    import zenoh

    from common.world import WorldError
    from protocol.observers_message import encode_observers
    from service.errors import fail
    from service.zenoh_session import ZenohConfigError, session_config

    try:
        observers = _observers(args)
        if not args.timeout > 0:
            raise ValueError(f"--timeout: expected > 0 s, got {args.timeout}")
        config = session_config(args.connect, args.listen)
    except (ValueError, WorldError, ZenohConfigError) as exc:
        return fail(str(exc))
    key = f"tacguide/{args.vehicle}/observers"
    cid = f"observers-{time.time_ns()}"
    try:
        session = zenoh.open(config)
    except Exception as exc:  # zenoh's own error: nothing listens at --connect, say
        return fail(f"zenoh: cannot open the session ({exc})")
    answer: dict = {}
    got = threading.Event()

    def on_ack(sample) -> None:
        try:
            ack = json.loads(sample.payload.to_bytes())
        except ValueError:
            return
        if isinstance(ack, dict) and ack.get("id") == cid:
            answer.update(ack)
            got.set()

    with session:
        session.declare_subscriber(f"{key}/ack", on_ack)
        pub = session.declare_publisher(key)
        deadline = time.monotonic() + args.timeout
        while not pub.matching_status.matching and time.monotonic() < deadline:
            time.sleep(0.05)
        if not pub.matching_status.matching:
            return fail(f"no daemon subscribes to {key} (within {args.timeout:g} s)")
        pub.put(encode_observers(observers, cid=cid))
        if not got.wait(max(0.0, deadline - time.monotonic())):
            return fail(f"no answer on {key}/ack within {args.timeout:g} s")
    verdict = "accepted" if answer.get("accepted") else "refused"
    print(f"observers: {len(observers)} sent on {key}: {verdict}: {answer.get('reason', '')}",
          flush=True)
    return 0 if answer.get("accepted") else 1
