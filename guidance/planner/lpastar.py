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

Lazy repair (a departure from Koenig's update-every-changed-vertex step): a touched node is
marked dirty and queued under a lower bound of its key, min(g, min_pred g + c_floor) + h with
c_floor = rate_min tau (no edge costs less); its exact rhs is computed only when it is popped,
and a dirty node whose bound is not below the goal's key is never recomputed at all. rhs
recomputation evaluates only edges from predecessors with a finite g that could still win.

Other departures. Koenig's LPA* assumes a consistent heuristic; the Euclidean bound is, the
obstacle-aware field is only admissible (heuristic.py), with which a replan could in rare cases
come out a rounding above the fresh optimum (the tests check both against fresh A*). With the
obstacle-aware field the field is rebuilt on each map change and the queue re-keyed; nodes
whose field reachability flipped are updated too (the kernel prunes edges into nodes the
field marks unreachable).

What it buys (benchmarks/bench_planner.py). The cover potential reaches d_thr (2 m) from every
obstacle, so one new 0.4 m box changes the cost of every edge within about d_thr + v_max tau
of it, and every node downstream of a changed edge can change g. A change near the goal end of
the plan is repaired in about half the time of a fresh plan; one near the start (where a
flying vehicle sees new obstacles) costs more than planning afresh, because LPA* searches from
the start. A backward search (goal to vehicle, D* Lite) would make those cheap; not done here.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from scipy import ndimage

from guidance.errors import InvalidInputError, SolverError
from guidance.obstacle_map import ObstacleMap
from guidance.planner import lpastar_kernel as LK
from guidance.planner.astar import check_epsilon
from guidance.planner.heuristic import HeuristicKind, build_heuristic
from guidance.planner.lattice import START, LatticeGraph
from guidance.planner.result import PlanStatus, SearchResult

GOAL = LK.GOAL
INF = math.inf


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
    ):
        self.graph = graph
        self.eps = check_epsilon(epsilon)
        self.max_expansions = int(max_expansions)
        self.chunk = int(chunk)
        self.g, self.rhs, self.bp, self.queued, self.goal, self.dirty = LK.lpa_init(graph.start_key)
        cap = 4096
        self.H = (
            np.zeros(cap),
            np.zeros(cap),
            np.zeros(cap, np.int64),
            np.zeros(cap, np.int64),
            np.zeros(cap, np.int64),
        )
        self.state = np.zeros(2, np.int64)  # heap size, expansions (all calls)
        self.total_expansions = 0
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

    def _grow(self) -> None:
        self.H = tuple(np.concatenate([x, np.zeros_like(x)]) for x in self.H)

    # ------------------------------------------------------------------ search
    def compute(
        self, *, deadline: float | None = None, now: Callable[[], float] | None = None
    ) -> SearchResult:
        """Repair g until the goal is consistent and no queued key is below it."""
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
        while True:
            n = min(self.chunk, self.max_expansions - (int(self.state[1]) - first))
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
                gr.field,
                gr.tube,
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
    def update_map(self, omap: ObstacleMap) -> int:
        """Switch to a changed map (same grid) and queue the nodes it affects; returns how many.

        ``omap`` may be a new map or the same one updated in place (``ObstacleMap.add_points``,
        ``remove_points_in_box``): the diff is taken against the graph's own copy of the
        distance field from the last call.
        """
        graph = self.graph
        cap = max(graph.cost.d_thr, graph.d_min) + 1e-6
        new = np.asarray(omap.distance, dtype=np.float64)
        if new.shape != graph.dist.shape:
            raise InvalidInputError(
                f"omap: expected a map on the same grid {graph.dist.shape}, got {new.shape}"
            )
        diff = np.minimum(graph.dist, cap) != np.minimum(new, cap)
        graph.set_map(omap)
        self._start_edges()
        res = omap.resolution
        hd = omap.grid.half_diagonal
        touched = []
        if graph.heuristic.kind is HeuristicKind.OBSTACLE_AWARE:
            old_field = graph.heuristic.field
            heur = build_heuristic(
                omap, graph.goal, HeuristicKind.OBSTACLE_AWARE, graph.cost, graph.prims.limits.v_max
            )
            graph.set_heuristic(heur)
            flipped = np.isfinite(old_field) != np.isfinite(heur.field)
            if flipped.any():
                near = ndimage.distance_transform_edt(~flipped, sampling=res)
                touched.append(
                    LK.lpa_known_near(
                        self.g, self.rhs, near, 2 * hd, self._sp, graph.fp, graph.ip, graph.geo
                    )
                )
        if diff.any():
            diff = ndimage.binary_dilation(diff, structure=np.ones((3, 3, 3), bool))
            near = ndimage.distance_transform_edt(~diff, sampling=res)
            touched.append(
                LK.lpa_known_near(
                    self.g,
                    self.rhs,
                    near,
                    graph.prims.reach + 2 * hd,
                    self._sp,
                    graph.fp,
                    graph.ip,
                    graph.geo,
                )
            )
        nodes = np.unique(np.concatenate(touched)) if touched else np.zeros(0, np.int64)
        if len(self.H[0]) < 2 * (len(self.queued) + len(nodes)) + 64:
            while len(self.H[0]) < 2 * (len(self.queued) + len(nodes)) + 64:
                self._grow()
        # re-key first (the heuristic may have changed), then queue the touched nodes
        LK.lpa_rekey(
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
        LK.lpa_touch(
            nodes,
            graph.start_key,
            self.g,
            self.rhs,
            self.bp,
            self.queued,
            self.goal,
            self.dirty,
            self.H,
            self.state,
            self.eps,
            self.start_keys,
            self.start_cost,
            self._sp,
            graph.KU,
            graph.fp,
            graph.ip,
            graph.geo,
            graph.field,
        )
        return int(len(nodes))
