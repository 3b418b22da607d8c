"""The small site of the scale-out tests: 30 m square, 2 x 2 blocks, 200k points (built once
per process; a SiteMap is made fresh per caller, since scans change it)."""

from functools import lru_cache

import numpy as np

from guidance.scale.site_map import SiteMap
from guidance.scenarios.site import Site, generate_site

SEED = 4
N_POINTS = 200_000


@lru_cache(maxsize=1)
def small_site() -> Site:
    return generate_site(SEED, 30.0, block=14.0, street=6.0, border=4.0)


@lru_cache(maxsize=1)
def small_points() -> np.ndarray:
    points = small_site().sample(N_POINTS, SEED)
    points.flags.writeable = False
    return points


def small_map() -> SiteMap:
    return SiteMap(small_points(), *small_site().bounds)
