"""A progress line while numba compiles, so that no one-shot command is silent on a cold cache.

    with compile_notice("plan"):      # prints once, to stderr, when both hold:
        run the kernels               #   numba started compiling (a cache miss) inside the block
                                      #   and ``after`` seconds passed since the block began;
                                      # then a "working" line every ``every`` s until
                                      # the block ends (issue 15: never silent over a second)

A warm run (every kernel loaded from numba's disk cache) prints nothing, however long it takes:
the line only says what is true. The watcher is a daemon thread listening to numba's
``numba:compile`` event, which fires on cache misses only (a cache load does not compile).
"""

from __future__ import annotations

import sys
import threading
import time
from contextlib import contextmanager

MESSAGE = "compiling kernels (first run; cached afterwards)..."


@contextmanager
def compile_notice(command: str, after: float = 0.25, stream=None, every: float = 1.0):
    """Print ``tacguide COMMAND: compiling kernels ...`` once if numba compiles inside the block
    and the block has run for ``after`` seconds (s, wall clock), then how far it has got every
    ``every`` s while the block runs."""
    from numba.core import event

    class Listener(event.Listener):
        def on_start(self, ev) -> None:
            started.set()

        def on_end(self, ev) -> None:
            compiled[0] += 1

    out = sys.stderr if stream is None else stream
    started, done = threading.Event(), threading.Event()
    compiled = [0]  # kernels compiled so far (numba's compile-end events)
    t0 = time.monotonic()

    def watch() -> None:
        while not done.is_set():
            if started.wait(0.05):
                if not done.wait(max(0.0, t0 + after - time.monotonic())):
                    print(f"tacguide {command}: {MESSAGE}", file=out, flush=True)
                    while not done.wait(every):
                        print(f"tacguide {command}: working, {compiled[0]} kernels compiled "
                              f"({time.monotonic() - t0:.0f} s)", file=out, flush=True)
                return

    thread = threading.Thread(target=watch, name="compile-notice", daemon=True)
    thread.start()
    try:
        with event.install_listener("numba:compile", Listener()):
            yield
    finally:
        done.set()
        thread.join(timeout=1.0)
