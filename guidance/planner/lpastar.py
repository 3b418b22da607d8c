"""Lifelong Planning A* (LPA*, section 6.2, Koenig et al. [30]) over the primitive lattice.

Symbols (thesis -> code)
    g(n)        cost of the best path found so far (6.1)
    rhs(n)      one-step look-ahead: 0 at the start, else min over predecessors n' of
                g(n') + k(n', n), with k the edge cost (6.1); n is locally consistent when
                g(n) = rhs(n)
    key(n)      [min(g, rhs) + epsilon h, min(g, rhs)], the queue order
    GOAL        a virtual node: every goal-region node leads to it at zero cost, so the goal
                region acts as one node

When the map changes, only edges that pass through the changed region change cost; the nodes
those edges enter get their rhs recomputed and, where now inconsistent, queued. The next
``compute`` repairs only those, so the replan equals a fresh A* on the new map (same cost) with
far fewer expansions. The changed region is found by diffing distance fields, capped where
neither the collision check nor the potential can see a difference (d >= max(d_thr, d_min)),
grown by one voxel (the interpolation stencil); edges within v_max tau of it are touched.

Departures. Koenig's LPA* assumes a consistent heuristic; the Euclidean bound is, the
obstacle-aware field is only admissible (heuristic.py), with which a replan can in rare cases
come out a rounding above the fresh optimum. With the obstacle-aware field the field is rebuilt
on each map change and the queue re-keyed; nodes whose field reachability flipped are updated
too (the kernel prunes edges into nodes the field marks unreachable).
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Callable

import numpy as np
from scipy import ndimage

from guidance.obstacle_map import ObstacleMap
from guidance.planner.astar import check_epsilon
from guidance.planner.heuristic import HeuristicKind, build_heuristic
from guidance.planner.lattice import START, LatticeGraph
from guidance.planner.result import PlanStatus, SearchResult

GOAL = -3
INF = math.inf


class LPAStar:
    """Incremental planner on one start and goal; ``update_map`` then ``compute`` again."""

    def __init__(self, graph: LatticeGraph, *, epsilon: float = 1.0, max_expansions: int = 200_000):
        self.graph = graph
        self.eps = check_epsilon(epsilon)
        self.max_expansions = int(max_expansions)
        self.g: dict[int, float] = {}
        self.rhs: dict[int, float] = {graph.start_key: 0.0}
        self.bp: dict[int, tuple[int, int]] = {}
        self.hv: dict[int, float] = {GOAL: 0.0}
        self.goal_nodes: set[int] = set()
        self.heap: list = []
        self.queued: dict[int, tuple[float, float, int]] = {}
        self.total_expansions = 0
        if graph.is_goal(graph.start_key):
            self.goal_nodes.add(graph.start_key)
        self._update(graph.start_key)

    # ------------------------------------------------------------------ LPA* primitives
    def _h(self, s: int) -> float:
        h = self.hv.get(s)
        if h is None:
            h = self.hv[s] = self.graph.h(s)
        return h

    def _key(self, s: int) -> tuple[float, float, int]:
        # The third entry sorts GOAL after real nodes of an equal key: a goal-region node with
        # a stale g can tie with GOAL, and must be repaired before the search may stop.
        m = min(self.g.get(s, INF), self.rhs.get(s, INF))
        return (m + self.eps * self._h(s), m, int(s == GOAL))

    def _update(self, s: int) -> None:
        if self.g.get(s, INF) != self.rhs.get(s, INF):
            k = self._key(s)
            self.queued[s] = k
            heapq.heappush(self.heap, (k, s))
        else:
            self.queued.pop(s, None)

    def _top(self):
        while self.heap:
            k, s = self.heap[0]
            if self.queued.get(s) == k:
                return k, s
            heapq.heappop(self.heap)
        return (INF, INF, 2), None

    def _recompute_rhs(self, s: int) -> None:
        if s == self.graph.start_key:
            return
        if s == GOAL:
            best, arg = INF, None
            for n in self.goal_nodes:
                gn = self.g.get(n, INF)
                if gn < best:
                    best, arg = gn, n
            self.rhs[s] = best
            if arg is not None:
                self.bp[s] = (arg, -1)
            return
        best, arg = INF, None
        for pred, c, i in self.graph.predecessors(s):
            v = self.g.get(pred, INF) + c
            if v < best:
                best, arg = v, (pred, i)
        self.rhs[s] = best
        if arg is None:
            self.bp.pop(s, None)
        else:
            self.bp[s] = arg

    # ------------------------------------------------------------------ search
    def compute(self, *, deadline: float | None = None,
                now: Callable[[], float] | None = None) -> SearchResult:
        """Repair g until the goal is consistent and no queued key is below it."""
        t0 = now() if now is not None else None
        expansions = 0

        def done(status, cost=INF, path=None):
            self.total_expansions += expansions
            return SearchResult(status=status, cost=cost, path=path or [], expansions=expansions,
                                elapsed=(now() - t0) if now is not None else None)

        while True:
            k, u = self._top()
            gk = self._key(GOAL)
            if not (k < gk or self.rhs.get(GOAL, INF) != self.g.get(GOAL, INF)):
                break
            if u is None:
                break
            if expansions >= self.max_expansions:
                return done(PlanStatus.EXPANSION_CAP)
            if now is not None and deadline is not None and expansions % 64 == 0 and now() > deadline:
                return done(PlanStatus.TIME_CAP)
            heapq.heappop(self.heap)
            del self.queued[u]
            expansions += 1
            gu, ru = self.g.get(u, INF), self.rhs.get(u, INF)
            if u == GOAL:
                self.g[GOAL] = ru if gu > ru else INF
                if gu <= ru:
                    self._recompute_rhs(GOAL)
                self._update(GOAL)
                continue
            if gu > ru:
                self.g[u] = ru
                for s, c, hs, goal, i in zip(*self.graph.successors(u)):
                    self.hv.setdefault(s, hs)
                    if goal:
                        self.goal_nodes.add(s)
                    if ru + c < self.rhs.get(s, INF):
                        self.rhs[s] = ru + c
                        self.bp[s] = (u, i)
                        self._update(s)
                if u in self.goal_nodes and ru < self.rhs.get(GOAL, INF):
                    self.rhs[GOAL] = ru
                    self.bp[GOAL] = (u, -1)
                    self._update(GOAL)
            else:
                self.g[u] = INF
                for s, _, hs, goal, _ in zip(*self.graph.successors(u)):
                    if goal:
                        self.goal_nodes.add(s)
                    if self.bp.get(s, (None,))[0] == u:
                        self._recompute_rhs(s)
                        self._update(s)
                self._recompute_rhs(u)
                self._update(u)
                if u in self.goal_nodes and self.bp.get(GOAL, (None,))[0] == u:
                    self._recompute_rhs(GOAL)
                    self._update(GOAL)
        cost = self.g.get(GOAL, INF)
        if not math.isfinite(cost):
            return done(PlanStatus.NO_PATH)
        return done(PlanStatus.OK, cost, self.path())

    def path(self) -> list:
        """[(node, input index), ..., (goal node, -1)], greedily back from the goal along
        argmin g(pred) + k(pred, n): g falls strictly at every step, so this cannot cycle."""
        node = self.bp[GOAL][0]
        out = [(node, -1)]
        while node != self.graph.start_key:
            best, arg = INF, None
            for pred, c, i in self.graph.predecessors(node):
                v = self.g.get(pred, INF) + c
                if v < best:
                    best, arg = v, (pred, i)
            if arg is None or len(out) > 100_000:
                raise RuntimeError("LPA*: broken back-pointer chain")  # an internal bug
            node = arg[0]
            out.append(arg)
        out.reverse()
        return out

    # ------------------------------------------------------------------ map changes
    def update_map(self, omap: ObstacleMap) -> int:
        """Switch to a changed map (same grid) and queue the nodes it affects; returns how many."""
        graph = self.graph
        old = graph.omap
        cap = max(graph.cost.d_thr, graph.d_min) + 1e-6
        diff = np.minimum(old.distance, cap) != np.minimum(omap.distance, cap)
        graph.set_map(omap)
        affected: set[int] = set()
        known = set(self.g) | set(self.rhs)
        known.discard(GOAL)
        if graph.heuristic.kind is HeuristicKind.OBSTACLE_AWARE:
            old_field = graph.heuristic.field
            heur = build_heuristic(omap, graph.goal, HeuristicKind.OBSTACLE_AWARE, graph.cost,
                                   graph.prims.limits.v_max)
            graph.set_heuristic(heur)
            flipped = np.isfinite(old_field) != np.isfinite(heur.field)
            self.hv = {GOAL: 0.0}
            if flipped.any():
                affected |= self._nodes_in(known, flipped, 0.0)
        if diff.any():
            diff = ndimage.binary_dilation(diff, structure=np.ones((3, 3, 3), bool))
            affected |= self._nodes_in(known, diff, graph.prims.reach + omap.resolution)
        for s in affected:
            if s != graph.start_key:
                self._recompute_rhs(s)
                self._update(s)
        # re-key the queue (the heuristic may have changed)
        self.heap = [(self._key(s), s) for s in self.queued]
        self.queued = {s: k for k, s in self.heap}
        heapq.heapify(self.heap)
        return len(affected)

    def _nodes_in(self, nodes: set[int], mask: np.ndarray, grow: float) -> set[int]:
        """Nodes whose position lies within ``grow`` m (+ a voxel diagonal) of a voxel of ``mask``."""
        g = self.graph.omap.grid
        near = ndimage.distance_transform_edt(~mask, sampling=g.resolution)
        order = list(nodes)
        if not order:
            return set()
        P = np.array([self.graph.state(s)[0] for s in order])
        idx = np.clip(g.index(P), 0, np.array(g.shape) - 1)
        d = near[idx[:, 0], idx[:, 1], idx[:, 2]]
        hit = d <= grow + 2 * g.half_diagonal
        return {s for s, h in zip(order, hit.tolist()) if h}
