"""Brute-force references for the planner tests: Dijkstra over the lattice, no heuristic."""

import heapq
import math


def dijkstra(graph):
    """Cheapest cost to a goal node of ``graph`` and the number of nodes settled.

    Uses only ``successors`` and ``is_goal``: no heuristic, so it is exact whatever the
    heuristic under test does; the first goal popped is the cheapest.
    """
    g = {graph.start_key: 0.0}
    heap = [(0.0, graph.start_key)]
    done = set()
    while heap:
        gk, key = heapq.heappop(heap)
        if key in done:
            continue
        done.add(key)
        if graph.is_goal(key):
            return gk, len(done)
        for s, c, _, _, _ in zip(*graph.successors(key), strict=True):
            if gk + c < g.get(s, math.inf):
                g[s] = gk + c
                heapq.heappush(heap, (gk + c, s))
    return math.inf, len(done)
