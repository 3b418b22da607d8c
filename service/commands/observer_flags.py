"""The ``--observer`` and ``--cover`` flags that ``tacguide plan`` and ``tacguide run`` share
(issue 14): who the vehicle hides from, and what cover means.

    add_observer_flags(parser)        --observer N,E,D[,RANGE] (repeatable), --cover MODE
    parse_observer("7,1,-1.5,8")      an Observer (NED m; range m)
    observers_and_cover(args, fallback_observers)
                                      (observers, CoverMode): the flags' observers, else the
                                      fallback (the world's or the configuration's); cover
                                      defaults to sight with observers, else wall
A bad flag is a ValueError naming it (the command prints one line and exits 2).
"""

from __future__ import annotations

import math

COVER_CHOICES = ("wall", "sight", "both", "none")


def add_observer_flags(p) -> None:
    p.add_argument("--observer", action="append", default=[], metavar="N,E,D[,RANGE]",
                   help="an observer at N,E,D (NED m) with an optional detection range (m); "
                   "repeatable; replaces the world's (and the configuration's) observers")
    p.add_argument("--cover", choices=COVER_CHOICES,
                   help="cover from walls, from the observers' sight, both or none "
                   "(default: sight with observers, else wall)")


def parse_observer(text: str):
    """``N,E,D[,RANGE]`` -> an Observer (NED m, range m)."""
    import numpy as np

    from common.world import Observer, ObserverError

    try:
        vals = [float(x) for x in text.split(",")]
    except ValueError:
        vals = []
    if len(vals) not in (3, 4) or not all(math.isfinite(v) for v in vals):
        raise ValueError(f"--observer: expected N,E,D or N,E,D,RANGE (NED metres), got {text!r}")
    try:
        return Observer(np.array(vals[:3]), range=vals[3] if len(vals) == 4 else None,
                        name=f"observer{text}")
    except ObserverError as exc:
        raise ValueError(f"--observer {text!r}: {exc}") from None


def observers_and_cover(args, fallback=()):
    """(observers, CoverMode) of the flags; a sight cover with nobody to hide from is refused."""
    from guidance.planner import CoverMode

    observers = tuple(parse_observer(x) for x in args.observer) or tuple(fallback)
    mode = CoverMode(args.cover or ("sight" if observers else "wall"))
    if mode in (CoverMode.SIGHT, CoverMode.BOTH) and not observers:
        raise ValueError(f"--cover {mode.value}: no observers to hide from; give --observer "
                         "N,E,D or a world that lists observers")
    return observers, mode
