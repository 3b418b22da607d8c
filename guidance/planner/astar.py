"""A* and weighted A* over the primitive lattice (section 6.2, 6.3).

Symbols
    g(n)      cost from the start (6.1)
    h(n)      admissible lower bound on the cost to the goal region (heuristic.py)
    epsilon   heuristic inflation: f = g + epsilon h; epsilon = 1 is optimal, epsilon > 1 returns
              a path within epsilon times the optimum, with far fewer expansions

Nodes are re-opened when a cheaper g is found after their expansion, so an admissible but not
exactly consistent h (the obstacle-aware one) keeps A* optimal at epsilon = 1. The goal test
is applied when a node is popped. Ties in f go to the larger g (deeper nodes first).

Caps: ``max_expansions``; and ``deadline`` (s, on the caller's clock ``now``), checked every
64 expansions. The search never reads a clock of its own.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Callable
from itertools import count

from guidance.errors import InvalidInputError
from guidance.planner.lattice import LatticeGraph
from guidance.planner.result import PlanStatus, SearchResult


def check_epsilon(epsilon: float) -> float:
    try:
        e = float(epsilon)
    except (TypeError, ValueError):
        raise InvalidInputError(f"epsilon: expected a number >= 1, got {epsilon!r}") from None
    if not math.isfinite(e) or e < 1.0:
        raise InvalidInputError(f"epsilon: must be a finite number >= 1 (heuristic inflation), got {epsilon!r}")
    return e


def astar(graph: LatticeGraph, *, epsilon: float = 1.0, max_expansions: int = 200_000,
          deadline: float | None = None, now: Callable[[], float] | None = None) -> SearchResult:
    """Search ``graph`` from its start to its goal region."""
    eps = check_epsilon(epsilon)
    t0 = now() if now is not None else None
    start = graph.start_key
    g: dict = {start: 0.0}
    parent: dict = {}
    tie = count()
    h0 = graph.h(start)
    heap = [(eps * h0, 0.0, next(tie), start, graph.is_goal(start))]
    expansions = generated = 0

    def done(status: PlanStatus, cost=math.inf, path=None) -> SearchResult:
        elapsed = now() - t0 if now is not None else None
        return SearchResult(status=status, cost=cost, path=path or [], expansions=expansions,
                            generated=generated, elapsed=elapsed)

    while heap:
        _, neg_g, _, key, is_goal = heapq.heappop(heap)
        gk = g[key]
        if -neg_g > gk:
            continue  # stale entry
        if is_goal:
            return done(PlanStatus.OK, gk, _path(parent, key))
        if expansions >= max_expansions:
            return done(PlanStatus.EXPANSION_CAP)
        if now is not None and deadline is not None and expansions % 64 == 0 and now() > deadline:
            return done(PlanStatus.TIME_CAP)
        expansions += 1
        for s, c, hs, gs, i in zip(*graph.successors(key)):
            ng = gk + c
            if ng < g.get(s, math.inf):
                g[s] = ng
                parent[s] = (key, i)
                generated += 1
                heapq.heappush(heap, (ng + eps * hs, -ng, next(tie), s, gs))
    return done(PlanStatus.NO_PATH)


def _path(parent: dict, goal) -> list:
    out = [(goal, -1)]
    key = goal
    while key in parent:
        key, i = parent[key]
        out.append((key, i))
    out.reverse()
    return out
