"""Lifelong Planning A* (LPA*, section 6.2, Koenig et al. [30]) over the primitive lattice.

Symbols (thesis -> code)
    g(n)        cost of the best path found so far (6.1)
    rhs(n)      one-step look-ahead: 0 at the start, else min over predecessors n' of
                g(n') + k(n', n), with k the edge cost (6.1); n is locally consistent when
                g(n) = rhs(n)
    key(n)      [min(g, rhs) + epsilon h, min(g, rhs)], the queue order
    GOAL        a virtual node: every goal-region node leads to it at zero cost, so the goal
                region acts as one node

Map changes (``update_map``, lpastar_update.py): the nodes whose incoming edges a change can
move are queued again under lower bounds of their keys (lazily: their exact rhs is computed
when popped), the goal field is repaired rather than rebuilt, and the next ``compute`` repairs
only what the change reached, so the replan equals a fresh A* on the new map.

Bounded replans (``compute(bound=b)``): the repair stops as soon as the path the back pointers
give, priced edge by edge on the new map, costs at most b times the least live key (a lower
bound on the optimum at epsilon 1 with an admissible h, proof in ``compute``). It returns the
same guarantee as a weighted A* at epsilon b without repairing every node whose g moved.

Edge cache. The kernel output of every expanded node (end keys, costs, goal flags) is kept
(``lpastar_kernel.cache_init``) and reused by re-expansions and rhs recomputations; a map
change drops the rows of the nodes near it (their edges may sample it), and a change in the
field's reachability drops them all (the kernel's pruning is in the rows). ~0.5 kB a node.

The heuristic. Koenig's LPA* assumes a consistent heuristic; the Euclidean bound is, the
obstacle-aware field is only admissible (heuristic.py), with which a replan could in rare cases
come out a rounding above the fresh optimum (the tests check both against fresh A*).

What it buys (benchmarks/bench_planner.py: a 0.4 m box appears 0.9 m beside the plan at 30 /
60 / 90 % of it, or at 12 random free places; L-wall cage, 27 primitives). The cover
potential reaches d_thr (2 m) from every obstacle (at 1 m the open-goal plan no longer leaves
the straight line: measured), so one new box changes the cost of every edge within about
d_thr + v_max tau of it, and every node downstream of a changed edge changes g. Any exact
incremental search must re-expand at least the nodes whose g changed and whose key is below
the goal's: for a box beside the plan at 30 / 60 / 90 % they are 0.8-1.0 / 0.1-0.55 /
0.02-0.35 of what a fresh A* expands; at random places 0 for five of twelve, 0.4-1.0 for the
rest. Exact replan / fresh exact plan, medians: random 0.69, beside the plan 1.2 (0.26 at
90 %, where the floor is low) -- not 30 %, whatever the algorithm, for changes that move the
start's neighbourhood. A goal-rooted search (D* Lite) mirrors the problem and was worse here
(the goal regions are in cover, where time is cheap: the backward front was 5-7x larger than
A*'s; git f64fba1). The bounded replan at b = 2 against a fresh weighted A* at epsilon 2 (the
same guarantee; the planner's default): medians 0.18 (random) and 0.22 (beside the plan),
paths within 1.000 / 1.007 of the optimum (max 1.099) where the weighted A* found the
optimum. At b = 1.25 the ratio is ~0.8: the proof waits for the least key to climb, and the
loose cover heuristic makes it climb slowly (the final path is found after ~15 % of the
exact repair's work, proved at 1.1 x after ~60 %).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from common.structs import build
from guidance.errors import InvalidInputError, SolverError
from guidance.planner import lpastar_kernel as LK
from guidance.planner.astar import check_epsilon
from guidance.planner.heuristic import HeuristicKind
from guidance.planner.lattice import START, LatticeGraph
from guidance.planner.lpastar_deferred import deferred_empty, deferred_next
from guidance.planner.lpastar_update import coarse_rates, update_map
from guidance.planner.result import PlanStatus, SearchResult

GOAL = LK.GOAL
INF = math.inf


class ExposureReplanError(InvalidInputError):
    """``update_map`` was asked to repair a search whose cost has an exposure term."""


class LPAStar:
    """Incremental planner on one start and goal; ``update_map`` then ``compute`` again.

    The loop runs compiled (lpastar_kernel.py); this class owns the contract, the clock and
    the map diff.
    """

    def __init__(
        self,
        graph: LatticeGraph,
        *,
        epsilon: float = 1.0,
        max_expansions: int = 200_000,
        chunk: int = 1024,
        cache_rows: int = 4096,
    ):
        if int(cache_rows) < 16:
            raise InvalidInputError(f"cache_rows: expected an integer >= 16, got {cache_rows!r}")
        self.graph = graph
        self.eps = check_epsilon(epsilon)
        self.max_expansions = int(max_expansions)
        self.chunk = int(chunk)
        self.g, self.rhs, self.bp, self.queued, self.goal, self.dirty = LK.lpa_init(graph.start_key)
        cap = 4096
        self.H = build(LK.Heap, {"f": np.zeros(cap), "g": np.zeros(cap),
                                 "tie": np.zeros(cap, np.int64), "node": np.zeros(cap, np.int64),
                                 "goal": np.zeros(cap, np.int64)})
        self.state = np.zeros(3, np.int64)  # heap size, expansions, dirty settled (all calls)
        self.D = deferred_empty()  # bounds of the last map change not yet pushed
        self.total_expansions = 0
        self._rows = int(cache_rows)
        self.C = LK.cache_init(self._rows, len(graph.U))  # edges of expanded nodes (kernel)
        self._trav_c = self._rate_c = None  # the goal field's blocks, kept for repairs
        self._co = max(int(round(graph.heuristic.resolution / graph.omap.resolution)), 1)
        if graph.heuristic.kind is HeuristicKind.OBSTACLE_AWARE:
            self._trav_c, self._rate_c = coarse_rates(self, graph.dist)
            self._trav_c &= np.isfinite(graph.heuristic.field)
        self._start_edges()
        if graph.is_goal(graph.start_key):
            self.goal[graph.start_key] = 1
        LK._update(
            graph.start_key,
            self.g,
            self.rhs,
            self.queued,
            self.H,
            self.state,
            self.eps,
            self._sp,
            graph.fp,
            graph.ip,
            graph.geo,
            graph.field,
        )

    # ------------------------------------------------------------------ plumbing
    def _start_edges(self) -> None:
        """Costs and end nodes of an off-lattice start's first step, on the current map."""
        gr = self.graph
        self._sp = np.asarray(gr.start_p, float)
        if gr.start_key == START:
            valid, keys, cost, *_ = gr.expand(START)
            self.start_keys = np.where(valid, keys, -1).astype(np.int64)
            self.start_cost = np.where(valid, cost, np.inf)
        else:
            self.start_keys = np.zeros(0, np.int64)
            self.start_cost = np.zeros(0)

    def _grow(self, need: int = 0) -> None:
        """Grow the heap arrays (doubling, or to hold ``need`` entries), and the edge cache's
        when it is nearly full."""
        cap = len(self.H.f)
        new_cap = cap if need > 0 else 2 * cap
        while new_cap < need:
            new_cap *= 2
        if new_cap > cap:
            self.H = build(LK.Heap, {k: np.concatenate([x, np.zeros(new_cap - cap, x.dtype)])
                                     for k, x in self.H._asdict().items()})
        C = self.C
        if C.used[0] + 2 > len(C.keys):
            self.C = build(LK.EdgeCache, {
                "rows": C.rows, "keys": np.concatenate([C.keys, np.full_like(C.keys, -1)]),
                "cost": np.concatenate([C.cost, np.zeros_like(C.cost)]),
                "goal": np.concatenate([C.goal, np.zeros_like(C.goal)]), "used": C.used})

    # ------------------------------------------------------------------ search
    def compute(
        self,
        *,
        bound: float = 1.0,
        deadline: float | None = None,
        now: Callable[[], float] | None = None,
    ) -> SearchResult:
        """Repair g until the goal is consistent and no queued key is below it (``bound`` 1:
        the optimum), or, with ``bound`` > 1, until the back-pointer path is proved within
        ``bound`` of the optimum on the current map: its cost (evaluated edge by edge on the
        current map) <= bound x LB, LB = min(least live key, rhs(GOAL)). LB bounds the optimum
        from below whenever h is admissible and keys are unweighted: on an optimal path, the
        first queued node s follows consistent nodes whose g is at most optimal, so its key
        <= g*(s) + h(s) <= C*; with none queued, rhs(GOAL) <= C*. Hence epsilon must be 1
        for a bound. The state stays a valid LPA* state, so a later call can go on to the
        optimum; the path returned is the one whose cost was checked."""
        bound = float(bound)
        if not (math.isfinite(bound) and bound >= 1.0):
            raise InvalidInputError(f"bound: expected a finite number >= 1, got {bound!r}")
        if bound > 1.0 and self.eps != 1.0:
            raise InvalidInputError(
                f"bound: a bound > 1 needs an LPA* built with epsilon 1 (got {self.eps}): the"
                " inflated keys of weighted LPA* are not lower bounds on the optimum"
            )
        gr = self.graph
        t0 = now() if now is not None else None
        first = int(self.state[1])

        def done(status, cost=INF, path=None):
            n = int(self.state[1]) - first
            self.total_expansions += n
            return SearchResult(
                status=status,
                cost=cost,
                path=path or [],
                expansions=n,
                elapsed=(now() - t0) if now is not None else None,
            )

        su = np.ascontiguousarray(gr.step.u, float)
        # a bound is checked between chunks: small ones first (a replan is often proved after
        # a few dozen expansions), doubling so that the checks stay a small share of the work
        chunk = self.chunk if bound == 1.0 else min(self.chunk, 16)
        while True:
            if bound > 1.0:
                proved = self._bounded_path(bound)
                if proved is not None:
                    return done(PlanStatus.OK, *proved)
            n = min(chunk, self.max_expansions - (int(self.state[1]) - first))
            chunk = min(2 * chunk, self.chunk)
            code = LK.lpa_run(
                gr.start_key,
                self.g,
                self.rhs,
                self.bp,
                self.queued,
                self.goal,
                self.dirty,
                self.H,
                self.state,
                n,
                self.eps,
                self.start_keys,
                self.start_cost,
                self._sp,
                np.asarray(gr.start_v, float),
                np.asarray(gr.start_a, float),
                su,
                gr.KU,
                gr.U,
                gr.fp,
                gr.ip,
                gr.geo,
                gr.dist,
                gr.cover,
                gr.rate,
                gr.field,
                gr.tube,
                gr.effort,
                self.C,
                self.D,
            )
            if code == LK.GROW:
                self._grow()
                continue
            if code == LK.DONE:
                break
            if int(self.state[1]) - first >= self.max_expansions:
                return done(PlanStatus.EXPANSION_CAP)
            if now is not None and deadline is not None and now() > deadline:
                return done(PlanStatus.TIME_CAP)
        cost = self.g.get(GOAL, INF)
        if not math.isfinite(cost):
            return done(PlanStatus.NO_PATH)
        return done(PlanStatus.OK, float(cost), self.path())

    def _bounded_path(self, bound: float) -> tuple[float, list] | None:
        """(cost, path) of the back-pointer path when its cost on the current map is within
        ``bound`` of the lower bound LB (``compute``), else None."""
        gr = self.graph
        lb = min(
            LK.lpa_live_top(self.queued, self.H, self.state),
            deferred_next(self.D),
            self.rhs.get(GOAL, INF),
        )
        if not math.isfinite(lb):
            return None
        ub, steps = LK.lpa_chain_cost(
            gr.start_key, self.bp, self.start_cost, gr.U, gr.fp, gr.ip, gr.geo, gr.dist,
            gr.cover, gr.rate, gr.tube, self.C, 100_000,
        )  # fmt: skip
        if not ub <= bound * lb:
            return None
        node = int(self.bp[GOAL][0])
        out = [(node, -1)]
        while node != gr.start_key:
            pred, m = self.bp[node]
            node = int(pred)
            out.append((node, int(m)))
        out.reverse()
        return float(ub), out

    def path(self) -> list:
        """[(node, input index), ..., (goal node, -1)], greedily back from the goal along
        argmin g(pred) + k(pred, n): g falls strictly at every step, so this cannot cycle."""
        node = int(self.bp[GOAL][0])
        out = [(node, -1)]
        while node != self.graph.start_key:
            best, arg = INF, None
            for pred, c, i in self.graph.predecessors(node):
                v = self.g.get(pred, INF) + c
                if v < best:
                    best, arg = v, (pred, i)
            if arg is None or len(out) > 100_000:
                raise SolverError("LPA*: no predecessor continues the path (internal error)")
            node = arg[0]
            out.append(arg)
        out.reverse()
        return out

    # ------------------------------------------------------------------ map changes
    def update_map(self, omap) -> int:
        """Switch to a changed map (same grid) and queue the nodes it affects; returns how many
        known nodes it touched (lpastar_update.update_map). ``omap`` may be a new map or the
        same one updated in place (``ObstacleMap.add_points``, ``remove_points_in_box``).

        With an exposure cost (w_seen > 0) it refuses (``ExposureReplanError``): a map change
        moves shadows anywhere in the observers' view, so no local change box bounds the edges
        it reprices; a fresh plan is the simple correct answer."""
        if self.graph.fp[0]["w_seen"] > 0.0:  # weighted and someone to hide from
            raise ExposureReplanError(
                "update_map: LPA* cannot repair a plan with an exposure cost (w_seen > 0): a map "
                "change moves the observers' shadows anywhere; plan fresh (plan() or a new "
                "LPAStar on a graph of the new map)"
            )
        return update_map(self, omap)
