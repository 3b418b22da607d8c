"""Zenoh sessions as tacguide opens them (shared/reference/zenoh-ros2-systemd.md "Zenoh").

A daemon must not scout by multicast or listen on every interface (zenoh's defaults), so every
session here is built from explicit endpoints with scouting off unless asked for.

    ZenohSettings      the ``[zenoh]`` table: mode (peer | client), connect and listen endpoints
                       (loopback by default), multicast scouting (off by default), an optional
                       zenoh JSON5 file for what we do not model (TLS, user/password, shared
                       memory), passed through: our keys are set on top of it, and the files
                       it names are found from its folder and checked before any open
    settings_config    ZenohSettings -> zenoh.Config
    session_config     the one-shot form the commands use: a client of ``connect`` or a peer
                       listening on ``listen``
    explain_refusal    why a session could not be opened, found by probing each connect
                       endpoint (zenoh itself says only "Unable to connect")
    router_config      a router listening on ``listen`` (``tacguide zenoh-router``: no zenohd
                       on PyPI, but the binding opens a session in mode router)

Endpoints are zenoh locators such as ``tcp/127.0.0.1:7447``. Behaviour worth knowing (measured
with eclipse-zenoh 1.x on loopback): a client's ``open`` fails at once when nothing listens, and
once open it reconnects by itself when its router comes back; a peer's ``open`` returns after
~0.5 s whatever answers, and keeps retrying its connect endpoints itself.
"""

from __future__ import annotations

import json
import socket
import ssl
from dataclasses import dataclass
from pathlib import Path

PROTOCOLS = ("tcp", "udp", "tls", "quic", "unixsock-stream")
MODES = ("peer", "client", "router")  # the daemon's table allows peer and client
DEFAULT_CONNECT = ("tcp/127.0.0.1:7447",)  # a zenoh router on this machine
DEFAULT_LISTEN = ("tcp/127.0.0.1:0",)  # a peer listens, on loopback only, on any free port


class ZenohConfigError(ValueError):
    """Settings that do not make a session; the message names the key and why."""


def check_endpoint(where: str, endpoint: str) -> str:
    if not isinstance(endpoint, str) or endpoint.split("/", 1)[0] not in PROTOCOLS or (
        "/" not in endpoint
    ):
        raise ZenohConfigError(
            f"{where} {endpoint!r}: expected a locator such as tcp/127.0.0.1:7447"
        )
    return endpoint


@dataclass(frozen=True)
class ZenohSettings:
    """The ``[zenoh]`` table (see the module docstring); ``client`` needs connect endpoints."""

    mode: str = "peer"
    connect: tuple[str, ...] = DEFAULT_CONNECT
    listen: tuple[str, ...] = DEFAULT_LISTEN
    multicast_scouting: bool = False
    config_file: str | None = None

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ZenohConfigError(f"zenoh.mode: {self.mode!r}; expected one of {list(MODES)}")
        for key in ("connect", "listen"):
            value = getattr(self, key)
            if isinstance(value, str) or not isinstance(value, list | tuple):
                raise ZenohConfigError(f"zenoh.{key}: expected a list of endpoints, got {value!r}")
            for i, e in enumerate(value):
                check_endpoint(f"zenoh.{key}[{i}]", e)
            object.__setattr__(self, key, tuple(value))
        if self.mode == "client" and not self.connect:
            raise ZenohConfigError("zenoh.connect: a client needs at least one endpoint")
        if self.mode == "client" and self.listen not in ((), DEFAULT_LISTEN):
            raise ZenohConfigError("zenoh.listen: a client does not listen (use mode = \"peer\")")
        if not isinstance(self.multicast_scouting, bool):
            raise ZenohConfigError(
                f"zenoh.multicast_scouting: expected true or false, got {self.multicast_scouting!r}"
            )
        if self.config_file is not None and not Path(self.config_file).is_file():
            raise ZenohConfigError(f"zenoh.config_file: {self.config_file!r} is not a file")


def settings_config(settings: ZenohSettings):
    """The zenoh.Config of ``settings``: the JSON5 file (if any), our keys set on top."""
    import zenoh

    try:
        cfg = zenoh.Config.from_file(settings.config_file) if settings.config_file else (
            zenoh.Config())
    except Exception as exc:  # zenoh's own error type: a JSON5 it cannot read
        raise ZenohConfigError(f"zenoh.config_file {settings.config_file!r}: {exc}") from None
    listen = [] if settings.mode == "client" else list(settings.listen)
    keys = {
        "mode": settings.mode,
        "connect/endpoints": list(settings.connect),
        "listen/endpoints": listen,
        "scouting/multicast/enabled": settings.multicast_scouting,
        "scouting/gossip/enabled": settings.multicast_scouting,
    }
    if settings.mode == "client":
        keys["connect/timeout_ms"] = 0  # fail at once: the caller retries, and can stop
    for key, value in keys.items():
        try:
            cfg.insert_json5(key, json.dumps(value))
        except Exception as exc:
            raise ZenohConfigError(f"zenoh config {key}: {exc}") from None
    _resolve_files(cfg, settings.config_file)
    return cfg


TLS_FILES = ("root_ca_certificate", "listen_certificate", "listen_private_key",
             "connect_certificate", "connect_private_key")


def _security(cfg) -> tuple[dict, dict]:
    """(transport.link.tls, transport.auth.usrpwd) of a zenoh.Config, as zenoh reads them."""
    t = json.loads(str(cfg)).get("transport", {})
    return t.get("link", {}).get("tls", {}) or {}, t.get("auth", {}).get("usrpwd", {}) or {}


def _resolve_files(cfg, source: str | None) -> None:
    """Files named by the TLS and user/password keys: a relative path is taken from the JSON5
    file's folder (zenoh would take it from the working directory, / under systemd), and must
    exist (zenoh finds out only at open, and then says "Unable to connect")."""
    tls, usrpwd = _security(cfg)
    named = {f"transport/link/tls/{k}": tls.get(k) for k in TLS_FILES}
    named["transport/auth/usrpwd/dictionary_file"] = usrpwd.get("dictionary_file")
    for key, path in named.items():
        if not path:
            continue
        full = Path(source).parent / path if source else Path(path)
        if not full.is_file():
            raise ZenohConfigError(f"zenoh.config_file {source!r}: {key.replace('/', '.')} "
                                   f"{path!r} is not a file")
        cfg.insert_json5(key, json.dumps(str(full.resolve())))


def _host_port(endpoint: str) -> tuple[str, int] | None:
    try:
        address = endpoint.split("/", 1)[1].split("?")[0].split("#")[0]
        host, port = address.rsplit(":", 1)
        return host.strip("[]"), int(port)
    except (IndexError, ValueError):
        return None


def _tls_probe(host: str, port: int, tls: dict, timeout: float) -> str | None:
    """None when a TLS handshake with ``tls``'s root CA (and client certificate, mTLS)
    succeeds, else why not."""
    ctx = ssl.SSLContext(ssl.PROTOCOL_TLS_CLIENT)
    ctx.check_hostname = tls.get("verify_name_on_connect") is not False
    if tls.get("root_ca_certificate"):
        ctx.load_verify_locations(tls["root_ca_certificate"])
    else:
        ctx.load_default_certs()
    if tls.get("enable_mtls") and tls.get("connect_certificate"):
        ctx.load_cert_chain(tls["connect_certificate"], tls.get("connect_private_key"))
    try:
        with socket.create_connection((host, port), timeout=timeout) as raw:
            with ctx.wrap_socket(raw, server_hostname=host):
                return None
    except ssl.SSLCertVerificationError as exc:
        return (f"TLS: the router's certificate is not trusted ({exc.verify_message}; "
                f"root_ca_certificate {tls.get('root_ca_certificate') or 'system CAs'!r})")
    except (ssl.SSLError, OSError) as exc:
        return f"TLS handshake failed ({getattr(exc, 'reason', None) or exc})"


def explain_refusal(cfg, timeout: float = 1.0) -> str:
    """Why ``cfg``'s connect endpoints gave no session, one clause per endpoint: nothing
    listens, a TLS certificate the configured root CA does not trust, or a link that opened
    but a session the other side refused (user/password). Blocks up to ``timeout`` s per
    endpoint: call it off the event loop. Never names the password."""
    conf = json.loads(str(cfg))
    tls, usrpwd = _security(cfg)
    out = []
    for ep in conf.get("connect", {}).get("endpoints", []) or []:
        proto, hp = ep.split("/", 1)[0], _host_port(ep)
        if proto not in ("tcp", "tls") or hp is None:
            out.append(f"{ep}: no session (zenoh says only 'Unable to connect')")
            continue
        try:
            socket.create_connection(hp, timeout=timeout).close()
        except OSError as exc:
            out.append(f"{ep}: nothing answers ({exc.strerror or exc})")
            continue
        why = _tls_probe(*hp, tls, timeout) if proto == "tls" else None
        if why is None and usrpwd.get("user"):
            why = (f"reachable, but the session was refused: user {usrpwd['user']!r} not "
                   "accepted (wrong password, or not in the router's dictionary)")
        elif why is None:
            why = ("reachable, but the session was refused (does it require user/password, "
                   "transport.auth.usrpwd, or TLS?)")
        out.append(f"{ep}: {why}")
    return "; ".join(out) or "no connect endpoints"


def session_config(connect: list[str] | None = None, listen: list[str] | None = None):
    """A zenoh.Config: a client of ``connect``, or a peer listening on ``listen``."""
    connect, listen = list(connect or []), list(listen or [])
    if bool(connect) == bool(listen):
        raise ZenohConfigError("zenoh: give --connect or --listen endpoints (one of them)")
    for e in connect + listen:
        check_endpoint("zenoh endpoint", e)
    if connect:
        return settings_config(ZenohSettings(mode="client", connect=connect, listen=()))
    return settings_config(ZenohSettings(mode="peer", connect=(), listen=listen))


def router_config(listen: list[str], config_file: str | None = None):
    """A zenoh.Config for a router listening on ``listen`` (the JSON5 file, if any, beneath:
    TLS certificates, a user/password dictionary, access control), never scouting."""
    if not listen:
        raise ZenohConfigError("zenoh router: give at least one --listen endpoint")
    return settings_config(ZenohSettings(mode="router", connect=(), listen=tuple(listen),
                                         config_file=config_file))
