"""The floor of a world: z = the bounds' max (NED, m), 0 without a world.

Apart from ``sitl.environment`` (which re-exports it) because that module compiles numba
kernels: the simulator's link half uses this before any kernel is loaded.
"""

from __future__ import annotations


def floor_height(world) -> float:
    """The floor's z (NED, m): the world's bounds' max z, or 0 without a world."""
    return 0.0 if world is None else float(world.bounds.max[2])
