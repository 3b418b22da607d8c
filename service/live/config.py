"""The ``[live]`` section of the daemon's configuration (proposal: the lead adds it to
``DaemonConfig`` as ``live: LiveSection = field(default_factory=LiveSection)``).

Off by default; when on, the Foxglove WebSocket server binds to loopback unless the file says
otherwise (watch a companion computer through an SSH tunnel, docs/live_view.md). The flag
``--live HOST:PORT`` turns it on and sets both (``parse_live_flag``).
"""

from __future__ import annotations

from dataclasses import replace

from service.daemon.config import ConfigError, LiveSection

LIVE_FLAG_HELP = ("serve a live 3D view (Foxglove WebSocket protocol) on HOST:PORT, e.g. "
                  "127.0.0.1:8765; loopback only unless you mean it (watch from a laptop "
                  "through an SSH tunnel)")


LIVE_FLAG_HELP = ("serve a live 3D view (Foxglove WebSocket protocol) on HOST:PORT, e.g. "
                  "127.0.0.1:8765; loopback only unless you mean it (watch from a laptop "
                  "through an SSH tunnel)")


def parse_live_flag(text: str, section: LiveSection | None = None) -> LiveSection:
    """``--live HOST:PORT`` -> the section with the view on; ConfigError names the flag."""
    section = section or LiveSection()
    host, sep, port = text.rpartition(":")
    if not sep or not host:
        raise ConfigError(f"--live: expected HOST:PORT (e.g. 127.0.0.1:8765), got {text!r}")
    try:
        p = int(port)
    except ValueError:
        raise ConfigError(f"--live: port must be an integer 0..65535, got {port!r}") from None
    if not 0 <= p <= 65535:
        raise ConfigError(f"--live: port must be an integer 0..65535, got {p}")
    return replace(section, enabled=True, host=host.strip("[]"), port=p)
