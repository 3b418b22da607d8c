"""``tacguide status``: a terminal view of a running daemon, read from its ``state`` key.

    tacguide status [--vehicle NAME] [--connect ENDPOINT | --listen ENDPOINT] [--once]
                    [--timeout S] [--interval S]

Subscribes to ``tacguide/<vehicle>/state`` (JSON, published by the daemon at a steady rate;
service/zenoh_bridge.py) and redraws a table of it: nested objects flattened to dotted names,
numbers to 4 significant digits, lists of numbers inline; the header says how old the last
state is and whether the daemon's liveliness token (``tacguide/<vehicle>/alive``) is seen.
``--once`` prints the first state and exits 0; no state within ``--timeout`` s exits 1 with a
line saying where it looked. Connects to the local zenoh router (tcp/127.0.0.1:7447) unless told.
"""

from __future__ import annotations

import json
import sys
import time

from service.commands.publish_map import DEFAULT_VEHICLE

CLEAR = "\x1b[H\x1b[2J"


def register(sub) -> None:
    p = sub.add_parser("status", help="show a running daemon's state, read from zenoh",
                       description="A terminal view of a running tacguide daemon, from its "
                       "tacguide/<vehicle>/state key.")
    p.add_argument("--vehicle", default=DEFAULT_VEHICLE, help="the daemon's vehicle name")
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="zenoh endpoint to connect to (default tcp/127.0.0.1:7447)")
    p.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                   help="zenoh endpoint to listen on as a peer instead")
    p.add_argument("--once", action="store_true", help="print one state and exit")
    p.add_argument("--timeout", type=float, default=5.0, help="s to wait for a state")
    p.add_argument("--interval", type=float, default=0.5, help="s between redraws")
    p.set_defaults(func=_run)


def _number(v) -> str:
    if isinstance(v, bool) or not isinstance(v, int | float):
        return json.dumps(v)
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def flatten(obj, prefix: str = "") -> list[tuple[str, str]]:
    """(dotted name, text) rows of a JSON object."""
    rows = []
    for k, v in obj.items():
        name = f"{prefix}{k}"
        if isinstance(v, dict):
            rows += flatten(v, name + ".")
        elif isinstance(v, list) and all(isinstance(x, int | float) for x in v) and len(v) <= 12:
            rows.append((name, "[" + ", ".join(_number(x) for x in v) + "]"))
        elif isinstance(v, list):
            rows.append((name, f"[{len(v)} items]"))
        else:
            rows.append((name, v if isinstance(v, str) else _number(v)))
    return rows


def render(state, vehicle: str, age_s: float, alive: bool | None) -> str:
    """The view of one state (pure: tests call it)."""
    seen = {True: "alive", False: "no liveliness token", None: "liveliness unknown"}[alive]
    head = f"tacguide/{vehicle}: state {age_s:.1f} s old, {seen}"
    if not isinstance(state, dict):
        return f"{head}\n  (state is not a JSON object: {str(state)[:60]})"
    rows = flatten(state)
    width = max((len(n) for n, _ in rows), default=0)
    return "\n".join([head] + [f"  {n:<{width}}  {t}" for n, t in rows])


def _alive(session, vehicle: str) -> bool | None:
    try:
        replies = session.liveliness().get(f"tacguide/{vehicle}/alive", timeout=0.3)
        return any(r.ok is not None for r in replies)
    except Exception:  # an older zenoh without liveliness get: say nothing
        return None


def _run(args) -> int:
    import zenoh

    from service.errors import fail
    from service.zenoh_session import DEFAULT_CONNECT, ZenohConfigError, session_config

    if not args.timeout > 0 or not args.interval > 0:
        return fail(f"--timeout and --interval: expected > 0 s, got {args.timeout}, "
                    f"{args.interval}")
    connect = args.connect or ([] if args.listen else list(DEFAULT_CONNECT))
    try:
        config = session_config(connect, args.listen)
    except ZenohConfigError as exc:
        return fail(str(exc))
    try:
        session = zenoh.open(config)
    except Exception as exc:
        return fail(f"zenoh: cannot open the session at {connect or args.listen} ({exc})")
    key = f"tacguide/{args.vehicle}/state"
    tty = sys.stdout.isatty() and not args.once
    with session:
        sub = session.declare_subscriber(key, zenoh.handlers.RingChannel(1))
        last, last_at, deadline = None, None, time.monotonic() + args.timeout
        while True:
            sample = sub.try_recv()
            if sample is not None:
                try:
                    last = json.loads(sample.payload.to_bytes())
                except ValueError:
                    last = sample.payload.to_bytes()[:60].decode("utf-8", "replace")
                last_at = time.monotonic()
            if last_at is None and time.monotonic() > deadline:
                sub.undeclare()
                return fail(f"no state on {key} within {args.timeout:g} s (is the daemon "
                            f"running and reachable at {connect or args.listen}?)", 1)
            if last_at is not None:
                view = render(last, args.vehicle, time.monotonic() - last_at,
                              _alive(session, args.vehicle))
                print((CLEAR if tty else "") + view, flush=True)
                if args.once:
                    sub.undeclare()
                    return 0
                time.sleep(args.interval)
            else:
                time.sleep(0.02)
