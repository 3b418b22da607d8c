"""A* and weighted A* over the primitive lattice (section 6.2, 6.3).

Symbols
    g(n)      cost from the start (6.1)
    h(n)      admissible lower bound on the cost to the goal region (heuristic.py)
    epsilon   heuristic inflation: f = g + epsilon h; epsilon = 1 is optimal, epsilon > 1 returns
              a path within epsilon times the optimum, with far fewer expansions

Nodes are re-opened when a cheaper g is found after their expansion, so an admissible but not
exactly consistent h (the obstacle-aware one) keeps A* optimal at epsilon = 1. The goal test
is applied when a node is popped. Ties in f go to the larger g (deeper nodes first).

With the effort tables (effort.py; the exposure cost in force) h is much tighter, and
f = g + h + (epsilon' - 1) h_field (search_kernel.py) with epsilon' = min(epsilon,
EFFORT_EPSILON): at epsilon 2 the tight h made the search greedy enough to trade the exposure
for time (crossfire, sight: 7.5 s seen against 2.9 s), at 1.25 every measured plan is as good
as the weak heuristic's at 2 (docs/decisions.md, "Plan time with both cover costs"). The
result stays within epsilon' <= epsilon of the optimum. With the lattice term in h as well
(relaxed_lattice.py) the search is exact (LATTICE_EPSILON = 1): the term makes h tight enough
that A* at 1 costs 1.0-1.6x the expansions of 1.1, and inflation picks among near ties of very
different exposure: in `suspected` at the stack's 0.35 m radius the west-gap plan costs 112.89
(P(detect) 0.02) and others 113.12 (P 0.18) and 115.19 (P 0.30); at 1.02 the search returned
the second, at 1.1 the third (docs/decisions.md, "An exact search with the lattice term").

Caps: ``max_expansions``; and ``deadline`` (s, on the caller's clock ``now``), checked between
chunks of ``chunk`` expansions. The search never reads a clock of its own. The loop itself is
compiled (search_kernel.py); this module owns the contract and the result.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from guidance.errors import InvalidInputError
from guidance.planner import search_kernel as SK
from guidance.planner.lattice import LatticeGraph
from guidance.planner.result import PlanStatus, SearchResult

EFFORT_EPSILON = 1.25  # the most the field's h is inflated by with the effort tables (above)
LATTICE_EPSILON = 1.0  # with the lattice term too: exact (relaxed_lattice.py; above)


def check_epsilon(epsilon: float) -> float:
    try:
        e = float(epsilon)
    except (TypeError, ValueError):
        raise InvalidInputError(f"epsilon: expected a number >= 1, got {epsilon!r}") from None
    if not math.isfinite(e) or e < 1.0:
        raise InvalidInputError(
            f"epsilon: must be a finite number >= 1 (heuristic inflation), got {epsilon!r}"
        )
    return e


def astar(
    graph: LatticeGraph,
    *,
    epsilon: float = 1.0,
    max_expansions: int = 200_000,
    deadline: float | None = None,
    now: Callable[[], float] | None = None,
    chunk: int = 256,
) -> SearchResult:
    """Search ``graph`` from its start to its goal region (loop: search_kernel.astar_run)."""
    eps = check_epsilon(epsilon)
    if graph.ip[0]["effort"]:
        eps = min(eps, LATTICE_EPSILON if graph.ip[0]["lattice"] else EFFORT_EPSILON)
    t0 = now() if now is not None else None
    start = graph.start_key
    g, parent = SK.astar_init(start)
    cap = 4096
    hf, hg = np.zeros(cap), np.zeros(cap)
    ht, hk, hq = (np.zeros(cap, np.int64) for _ in range(3))
    state = np.zeros(4, np.int64)  # heap size, expansions, generated, tie
    state[0] = SK.heap_push(
        hf, hg, ht, hk, hq, 0, eps * graph.h(start), -0.0, 0, start, int(graph.is_goal(start))
    )
    out = np.zeros(1, np.int64)
    sp, sv, sa = (np.asarray(x, float) for x in (graph.start_p, graph.start_v, graph.start_a))
    su = np.ascontiguousarray(graph.step.u, float)

    def done(status: PlanStatus, cost=math.inf, path=None) -> SearchResult:
        elapsed = now() - t0 if now is not None else None
        return SearchResult(
            status=status,
            cost=cost,
            path=path or [],
            expansions=int(state[1]),
            generated=int(state[2]),
            elapsed=elapsed,
        )

    while True:
        n = min(int(chunk), int(max_expansions) - int(state[1]))
        code = SK.astar_run(
            g,
            parent,
            hf,
            hg,
            ht,
            hk,
            hq,
            state,
            out,
            n,
            eps,
            sp,
            sv,
            sa,
            su,
            graph.U,
            graph.fp,
            graph.ip,
            graph.geo,
            graph.dist,
            graph.cover,
            graph.rate,
            graph.field,
            graph.tube,
            graph.effort,
        )
        if code == SK.GROW:
            hf, hg, ht, hk, hq = (
                np.concatenate([x, np.zeros_like(x)]) for x in (hf, hg, ht, hk, hq)
            )
            continue
        if code == SK.FOUND:
            cost, nodes, idx = SK.astar_path(g, parent, out[0], start)
            path = [(int(k), int(i)) for k, i in zip(nodes, idx, strict=True)]
            return done(PlanStatus.OK, float(cost), path)
        if code == SK.EMPTY:
            return done(PlanStatus.NO_PATH)
        if state[1] >= max_expansions:
            return done(PlanStatus.EXPANSION_CAP)
        if now is not None and deadline is not None and now() > deadline:
            return done(PlanStatus.TIME_CAP)

