"""``tacguide zenoh-router``: a zenoh router on this machine, for a laptop or CI without zenohd.

    tacguide zenoh-router [--listen tcp/127.0.0.1:7447 ...] [--config ROUTER.json5]
                          [--status-every S] [--duration S]

A zenoh session in mode ``router`` (eclipse-zenoh's Python binding; zenohd itself ships no
wheel), listening on the given endpoints (loopback 7447 by default; ``tls/...`` with the
certificates in the JSON5 file), multicast and gossip scouting off. The daemon, the map
publisher and ``tacguide status`` connect to it as clients (``--zenoh-connect``, ``--connect``).
``--config`` is zenoh's own JSON5 (``transport.link.tls.listen_certificate`` /
``listen_private_key``, ``transport.auth.usrpwd.dictionary_file``, ``access_control``);
``--listen`` is set over it. Lines on stdout:

    zenoh-router: ready zid=<hex> listen=[...]       once the endpoints are bound
    zenoh-router: clients=N peers=M routers=K        when the count of linked sessions changes
    zenoh-router: stopped                            on SIGTERM / SIGINT / --duration, exit 0

A file or endpoint it cannot use: one line naming it, exit 2 (a port in use included).
"""

from __future__ import annotations

import signal
import threading
import time


def register(sub) -> None:
    p = sub.add_parser("zenoh-router", help="run a zenoh router on this machine (no zenohd "
                       "needed)", description="A zenoh router for the daemon, the map "
                       "publisher and tacguide status to meet at, from eclipse-zenoh's Python "
                       "binding.")
    p.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                   help="endpoint to listen on (repeatable; default tcp/127.0.0.1:7447)")
    p.add_argument("--config", default=None, metavar="FILE",
                   help="zenoh JSON5 configuration beneath (TLS, user/password, access control)")
    p.add_argument("--status-every", type=float, default=1.0, metavar="S",
                   help="s between checks of the linked peers")
    p.add_argument("--duration", type=float, default=0.0, metavar="S",
                   help="stop after S s (0: until SIGTERM or Ctrl-C)")
    p.set_defaults(func=_run)


def linked(session) -> dict[str, int]:
    """Sessions linked to ``session`` now, by kind (client, peer, router)."""
    out = {"clients": 0, "peers": 0, "routers": 0}
    for t in session.info.transports():
        kind = str(t.whatami).rsplit(".", 1)[-1].lower() + "s"
        if kind in out:
            out[kind] += 1
    return out


def _run(args) -> int:
    import zenoh

    from service.errors import fail
    from service.zenoh_session import ZenohConfigError, router_config

    if not args.status_every > 0 or args.duration < 0:
        return fail(f"--status-every > 0 and --duration >= 0 s expected, got "
                    f"{args.status_every}, {args.duration}")
    listen = args.listen or ["tcp/127.0.0.1:7447"]
    try:
        config = router_config(listen, args.config)
    except ZenohConfigError as exc:
        return fail(str(exc))
    try:
        session = zenoh.open(config)
    except Exception as exc:  # zenoh's error: an endpoint it cannot bind (in use, bad address)
        return fail(f"zenoh-router: cannot listen on {listen} ({str(exc).split(' at ')[0]})")
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    end = time.monotonic() + args.duration if args.duration > 0 else None
    with session:
        print(f"zenoh-router: ready zid={session.zid()} listen={listen}", flush=True)
        links = None
        while not stop.wait(args.status_every if end is None else
                            max(0.0, min(args.status_every, end - time.monotonic()))):
            if end is not None and time.monotonic() >= end:
                break
            now = linked(session)
            if now != links:
                links = now
                print("zenoh-router: " + " ".join(f"{k}={v}" for k, v in now.items()), flush=True)
    print("zenoh-router: stopped", flush=True)
    return 0
