"""Turning the library's errors into one-line messages for the command line."""

from __future__ import annotations

import sys


def fail(message: str, code: int = 2) -> int:
    """Print ``tacguide: error: message`` to stderr and return the exit code."""
    print(f"tacguide: error: {message}", file=sys.stderr)
    return code
