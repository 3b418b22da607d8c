"""Structured log lines on stderr: one JSON object a line, machine-readable.

Under systemd (JOURNAL_STREAM set) each line starts with a ``<N>`` syslog priority, which
journald reads as the record's priority (shared/reference: systemd). Secrets never reach a log:
events carry names of files and states, never key material.
"""

from __future__ import annotations

import json
import os
import sys
import time

PRIORITY = {"debug": 7, "info": 6, "warning": 4, "error": 3}
LEVELS = ("debug", "info", "warning", "error")
EVENT_LEVEL = {"figures": "debug", "brake": "warning", "refused": "warning", "stopping": "info",
               "stall": "warning",
               "error": "error"}


class EventLog:
    def __init__(self, level: str = "info", stream=None, journald: bool | None = None):
        self.min = LEVELS.index(level)
        self.stream = stream or sys.stderr
        self.journald = bool(os.environ.get("JOURNAL_STREAM")) if journald is None else journald
        self.counts: dict[str, int] = {}

    def __call__(self, event: dict) -> None:
        if event.get("t") is None:  # from a thread without the loop's clock
            event = {**event, "t": round(time.monotonic(), 4)}
        kind = event.get("event", "")
        level = event.get("level") or EVENT_LEVEL.get(kind, "info")
        if kind == "state" and event.get("to") in ("failsafe",):
            level = "warning"
        self.counts[kind] = self.counts.get(kind, 0) + 1
        if LEVELS.index(level) < self.min:
            return
        line = json.dumps({"level": level, **event}, default=_plain, separators=(",", ":"))
        prefix = f"<{PRIORITY[level]}>" if self.journald else ""
        self.stream.write(prefix + line + "\n")
        self.stream.flush()


def _plain(v):
    if hasattr(v, "tolist"):
        return v.tolist()
    if hasattr(v, "value"):
        return v.value
    return str(v)
