"""Zenoh sessions as tacguide opens them (shared/reference/zenoh-ros2-systemd.md "Zenoh").

A daemon must not scout by multicast or listen on every interface (zenoh's defaults), so every
session here is built from explicit endpoints with scouting off: ``connect`` endpoints make a
client (it fails at once when nothing listens there), ``listen`` endpoints a peer others
connect to. Endpoints are zenoh locators such as ``tcp/127.0.0.1:7447``.
"""

from __future__ import annotations

import json

PROTOCOLS = ("tcp", "udp", "tls", "quic", "unixsock-stream")  # the locators we accept


class ZenohConfigError(ValueError):
    """Endpoints that do not make a session; the message says which and why."""


def session_config(connect: list[str] | None = None, listen: list[str] | None = None):
    """A zenoh.Config: a client of ``connect``, or a peer listening on ``listen``."""
    import zenoh

    connect, listen = list(connect or []), list(listen or [])
    if bool(connect) == bool(listen):
        raise ZenohConfigError("zenoh: give --connect or --listen endpoints (one of them)")
    for e in connect + listen:
        if "/" not in e or e.split("/", 1)[0] not in PROTOCOLS:
            raise ZenohConfigError(
                f"zenoh endpoint {e!r}: expected a locator such as tcp/127.0.0.1:7447"
            )
    off = {"multicast": {"enabled": False}, "gossip": {"enabled": False}}
    if connect:
        cfg = {"mode": "client", "connect": {"endpoints": connect}, "scouting": off}
    else:
        cfg = {"mode": "peer", "listen": {"endpoints": listen}, "scouting": off}
    try:
        return zenoh.Config.from_json5(json.dumps(cfg))
    except Exception as exc:  # zenoh raises its own error types for a bad config
        raise ZenohConfigError(f"zenoh config: {exc}") from None
