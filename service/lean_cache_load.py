"""Loading numba's cached kernels without numba's compiler set-up, for one-shot commands.

    with lean_cache_loads():       # inside: a cache hit links the stored object code only
        run the kernels            # a cache miss compiles as always (numba's compiler sets up
                                   # everything it needs itself)

Why: numba's ``Cache.load_overload`` first calls ``target_context.refresh()``, which imports
and installs every lowering and typing registry (numba.cpython.*, numba.np.*, cffi, random,
polynomial, ...) that only a compilation uses; on the first cached kernel of a process this
costs ~0.13 s of CPU of a ~1.1 s ``tacguide plan`` (docs/decisions.md, "One-shot start-up,
second pass"). A stored kernel needs only the runtime (NRT) initialised, which the
replacement does; numba's own compile path (``CompilerBase.__init__``) still refreshes both
contexts, so a miss inside the block compiles as before.

This replaces a private method of numba (``numba.core.caching.Cache``) for the length of the
block, and only when numba still has the pieces it calls (``_load_overload``,
``_guard_against_spurious_io_errors``); otherwise the block leaves numba alone.
tests/service/test_lean_cache_load.py checks the same results with and without it, a compile
inside it, and that it is in effect on the installed numba.
"""

from __future__ import annotations

from contextlib import contextmanager


def available() -> bool:
    """True when the installed numba has what the lean load calls."""
    from numba.core import caching

    return all(
        hasattr(caching.Cache, name)
        for name in ("load_overload", "_load_overload", "_guard_against_spurious_io_errors")
    )


@contextmanager
def lean_cache_loads():
    """Cache hits inside the block skip numba's registry refresh (module docstring)."""
    from numba.core import caching

    if not available():
        yield
        return
    from numba.core.runtime import rtsys

    def load_overload(self, sig, target_context):
        rtsys.initialize(target_context)  # what a stored kernel needs of the refresh
        with self._guard_against_spurious_io_errors():
            return self._load_overload(sig, target_context)

    original = caching.Cache.load_overload
    caching.Cache.load_overload = load_overload
    try:
        yield
    finally:
        caching.Cache.load_overload = original
