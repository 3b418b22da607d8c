"""D* Lite (Koenig and Likhachev) over the primitive lattice: incremental replanning (6.2).

Symbols (thesis -> code)
    g(n)        cost of the best path found so far from n to the goal region (6.1), i.e. the
                search runs backward, rooted at the goal
    rhs(n)      one-step look-ahead: 0 on the goal region, else min over the primitives out of
                n of k(n, n') + g(n'), k the edge cost (6.1), (6.3) in the searched form of
                cost.py; n is locally consistent when g(n) = rhs(n)
    S           the search's target: the vehicle's node (START when off the lattice)
    h(n)        rate_min |p(n) - p(S)| / v_max, a lower bound on the cost from S to n
    k_m         D* Lite's key modifier: when S moves from S_a to S_b, k_m += h between them
    key(n)      [min(g, rhs) + h(n) + k_m, min(g, rhs)], the queue order

Why backward. The cover potential reaches d_thr (2 m), so one new 0.4 m box changes the cost
of every edge within about d_thr + v_max tau of it. In a search rooted at the start every node
downstream of a changed edge can change g; changes near the vehicle (where a flying vehicle
sees new obstacles) then cost more than planning afresh. Rooted at the goal, g is the cost to
go, and a change near the vehicle changes only the g of nodes whose path to the goal passes
through it: the few between the vehicle and the change. The mirror image holds too: a change
near the goal is the expensive case here (benchmarks/bench_planner.py reports both).

Predecessors come from reversing the primitives in integer keys (primitives.lattice_unstep),
exact on the lattice; every edge is still evaluated forward (kernels.edge), so A* and this
search price the very same graph. An off-lattice start is the target only: its first-step
edges (primitives.start_step) are priced on each map change and enter rhs(START); nothing
leads into it. The goal region's lattice nodes are enumerated once; each is a root (rhs = 0).

The heuristic. A straight-line time bound toward S is consistent (an edge of length <= v_max
tau costs >= rate_min tau) and does not depend on the map, so a map change never re-keys the
queue and never rebuilds a field. (An obstacle-aware field would not stay admissible for
free: a new obstacle adds cover, which makes nearby edges cheaper, so it can lower true costs
as well as raise them.) It is weak (rate_min is about a quarter of the rate in the open), so
the first search expands more than the goal-field A* does; the first plan is paid once.

Map changes (``update_map``). The changed region is found by diffing distance fields, capped
where neither the clearance test nor the potential can see a difference (d >= max(d_thr,
d_min)), as the bounding box of the changed voxels grown by the interpolation stencil. The
nodes with an edge out of them that can sample it (within v_max tau of the box) get a stale
rhs. Lazy repair (a departure from the update-every-changed-vertex step): a touched node is
marked dirty and queued under a lower bound of its key, min(g, min_succ g + c_floor) + h + k_m
with c_floor = rate_min tau; its exact rhs is computed only when it is popped, and a dirty
node whose bound is not below S's key is never recomputed at all. When the change frees space
(capped distances grew), edges that were not flyable may now be, so the lattice predecessors
of known nodes near the box are touched as well (they may never have been generated).

Moving the target (``move_start``). S may move to any lattice node, e.g. the node of the
current plan the vehicle reaches next; the lattice is anchored at the first start, so an
arbitrary off-lattice state would need a new lattice (plan afresh).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable

import numpy as np

from guidance.errors import InvalidInputError, SolverError
from guidance.obstacle_map import ObstacleMap
from guidance.planner import dstar_kernel as DK
from guidance.planner import kernels as K
from guidance.planner.heuristic import GoalRegion, HeuristicKind, build_heuristic
from guidance.planner.lattice import START, LatticeGraph
from guidance.planner.result import PlanStatus, SearchResult

INF = math.inf


def goal_nodes(graph: LatticeGraph) -> np.ndarray:
    """Packed keys of every lattice node in the goal region (position, velocity, acceleration
    within their tolerances), by enumerating the integer box around the goal."""
    pr, goal = graph.prims, graph.goal
    anchor = graph.anchor
    lo = np.floor((goal.p - goal.tol_p - anchor) / pr.dp).astype(np.int64)
    hi = np.ceil((goal.p + goal.tol_p - anchor) / pr.dp).astype(np.int64)
    nv = int(np.floor(goal.tol_v / pr.dv + 1e-9))
    na = int(np.floor(goal.tol_a / pr.da + 1e-9)) if graph.jerk else 0
    vs = range(-nv, nv + 1)
    acc = range(-na, na + 1)
    out = []
    for kp in itertools.product(*(range(a, b + 1) for a, b in zip(lo, hi, strict=True))):
        for kv in itertools.product(vs, vs, vs):
            for ka in itertools.product(acc, acc, acc):
                k = int(K.encode(np.array(kp), np.array(kv), np.array(ka), graph.ip))
                if k >= 0 and graph.is_goal(k):
                    out.append(k)
    return np.array(sorted(set(out)), np.int64)


class DStarLite:
    """Incremental planner rooted at the goal: ``update_map`` / ``move_start``, then ``compute``.

    The loop runs compiled (dstar_kernel.py); this class owns the contract, the clock and the
    map diff. The graph's heuristic field is not used (see the module docstring).
    """

    def __init__(
        self,
        graph: LatticeGraph,
        *,
        heuristic: HeuristicKind = HeuristicKind.OBSTACLE_AWARE,
        coarsen: int = 2,
        max_expansions: int = 500_000,
        chunk: int = 2048,
    ):
        if not isinstance(heuristic, HeuristicKind):
            raise InvalidInputError(f"heuristic: expected a HeuristicKind, got {heuristic!r}")
        self.graph = graph
        self.kind = heuristic
        self.coarsen = int(coarsen)
        self.max_expansions = int(max_expansions)
        self.chunk = int(chunk)
        # the edge kernels run without the goal field (no pruning, no rebuild on map changes)
        self.ip = graph.ip.copy()
        self.ip[K.I_FIELD] = 0
        self.goal_keys = goal_nodes(graph)
        self.g, self.rhs, self.bp, self.queued, self.goal, self.dirty = DK.dstar_init(
            self.goal_keys
        )
        cap = 4096
        self.H = (
            np.zeros(cap),
            np.zeros(cap),
            np.zeros(cap, np.int64),
            np.zeros(cap, np.int64),
            np.zeros(cap, np.int64),
        )
        self.state = np.zeros(2, np.int64)  # heap size, expansions (all calls)
        self.S = int(graph.start_key)
        self.sp = np.asarray(graph.start_p, float).copy()
        self.heuristic_time = 0.0  # s of the last field build (caller's clock; 0 without one)
        self._build_field()
        self.total_expansions = 0
        self._start_edges()
        self._reserve(len(self.goal_keys))
        for k in self.goal_keys:
            self._update(int(k))
        if self.S == START:
            self._recompute_start()

    # ------------------------------------------------------------------ plumbing
    def _start_edges(self) -> None:
        """Costs and end nodes of an off-lattice start's first step, on the current map."""
        gr = self.graph
        if self.S == START:
            valid, keys, cost, *_ = K.expand(
                gr.start_p, gr.start_v, gr.start_a, gr.step.u, gr.fp, self.ip, gr.geo, gr.dist,
                gr.field, gr.tube,
            )  # fmt: skip
            self.start_keys = np.where(valid, keys, -1).astype(np.int64)
            self.start_cost = np.where(valid, cost, np.inf)
        else:
            self.start_keys = np.zeros(0, np.int64)
            self.start_cost = np.zeros(0)

    def _recompute_start(self) -> None:
        """rhs(START) from its first-step edges (one node: done eagerly)."""
        best, arg = INF, None
        for m, (k, c) in enumerate(zip(self.start_keys, self.start_cost, strict=True)):
            v = c + self.g.get(int(k), INF) if k >= 0 else INF
            if v < best:
                best, arg = v, (int(k), m)
        self.rhs[START] = best
        if arg is None:
            self.bp.pop(START, None)
        else:
            self.bp[START] = arg
        self._update(START)

    def _build_field(self, now: Callable[[], float] | None = None) -> None:
        """The heuristic toward S on the current map: W_S rooted at S (heuristic.py)."""
        gr = self.graph
        t0 = now() if now is not None else None
        hp = np.zeros(5)
        hp[DK.H_RATE] = gr.heuristic.rate / gr.prims.limits.v_max
        field = np.zeros((1, 1, 1))
        if self.kind is HeuristicKind.OBSTACLE_AWARE:
            target = GoalRegion(p=self.sp, tol_p=1e-9, tol_v=0.0, tol_a=0.0)
            hz = build_heuristic(
                gr.omap, target, self.kind, gr.cost, gr.prims.limits.v_max, coarsen=self.coarsen
            )
            field = np.ascontiguousarray(hz.field, dtype=np.float64)
            hp[[DK.H_SLACK, DK.H_RATIO, DK.H_RES, DK.H_FIELD]] = [
                hz.slack,
                hz.ratio,
                hz.resolution,
                1.0,
            ]
        self.hz = (self.sp, field, hp)
        if now is not None:
            self.heuristic_time = now() - t0

    def _rekey(self) -> None:
        gr = self.graph
        DK.dstar_rekey(self.queued, self.H, self.state, self.hz, gr.fp, self.ip, gr.geo)

    def _update(self, s: int) -> None:
        gr = self.graph
        DK._update(s, self.g, self.rhs, self.queued, self.H, self.state, self.hz,
                   gr.fp, self.ip, gr.geo)  # fmt: skip

    def _reserve(self, n: int) -> None:
        while len(self.H[0]) < self.state[0] + n + 64:
            self.H = tuple(np.concatenate([x, np.zeros_like(x)]) for x in self.H)

    # ------------------------------------------------------------------ search
    def compute(
        self, *, deadline: float | None = None, now: Callable[[], float] | None = None
    ) -> SearchResult:
        """Repair g until S is consistent and no queued key is below S's key."""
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

        while True:
            n = min(self.chunk, self.max_expansions - (int(self.state[1]) - first))
            code = DK.dstar_run(
                self.S, self.g, self.rhs, self.bp, self.queued, self.goal, self.dirty, self.H,
                self.state, n, self.hz, self.start_keys, self.start_cost, gr.KU, gr.U,
                gr.fp, self.ip, gr.geo, gr.dist, gr.tube,
            )  # fmt: skip
            if code == DK.GROW:
                self._reserve(len(self.H[0]))
                continue
            if code == DK.DONE:
                break
            if int(self.state[1]) - first >= self.max_expansions:
                return done(PlanStatus.EXPANSION_CAP)
            if now is not None and deadline is not None and now() > deadline:
                return done(PlanStatus.TIME_CAP)
        cost = self.g.get(self.S, INF)
        if not math.isfinite(cost):
            return done(PlanStatus.NO_PATH)
        return done(PlanStatus.OK, float(cost), self.path())

    def path(self) -> list:
        """[(node, input index), ..., (goal node, -1)] from S, greedily along argmin
        k(n, n') + g(n'): on a consistent path g falls by at least rate_min tau a step."""
        gr = self.graph
        node, out = self.S, []
        limit = 10 + self.g.get(self.S, INF) / (gr.fp[K.F_HRATE] * gr.prims.tau)
        while node not in self.goal:
            nxt, m, _ = DK.dstar_next(
                node, self.g, self.start_keys, self.start_cost, gr.U, gr.KU, gr.fp, self.ip,
                gr.geo, gr.dist, gr.tube,
            )  # fmt: skip
            if nxt < 0 or len(out) > limit:
                raise SolverError("D* Lite: no successor continues the path (internal error)")
            out.append((int(node), int(m)))
            node = int(nxt)
        out.append((int(node), -1))
        return out

    # ------------------------------------------------------------------ changes
    def move_start(self, key: int) -> None:
        """Move the target to lattice node ``key`` (the vehicle's next node on the plan)."""
        key = int(key)
        if key < 0:
            raise InvalidInputError(f"key: expected a lattice node key (>= 0), got {key}")
        gr = self.graph
        p_new, _, _ = K.key_state(key, gr.fp, self.ip, gr.geo)
        self.sp = np.asarray(p_new, float).copy()
        if self.S == START:  # the off-lattice start is left behind for good
            self.queued.pop(START, None)
            self.g.pop(START, None)
            self.rhs.pop(START, None)
            self.bp.pop(START, None)
        self.S = key
        self._start_edges()
        self._build_field()
        self._rekey()

    def update_map(self, omap: ObstacleMap, *, now: Callable[[], float] | None = None) -> int:
        """Switch to a changed map (same grid) and queue the nodes it affects; returns how many.

        ``omap`` may be a new map or the same one updated in place (``ObstacleMap.add_points``,
        ``remove_points_in_box``): the diff is taken against the graph's own copy of the
        distance field from the last call.
        """
        gr = self.graph
        cap = max(gr.cost.d_thr, gr.d_min) + 1e-6
        new = np.asarray(omap.distance, dtype=np.float64)
        if new.shape != gr.dist.shape:
            raise InvalidInputError(
                f"omap: expected a map on the same grid {gr.dist.shape}, got {new.shape}"
            )
        old_c, new_c = np.minimum(gr.dist, cap), np.minimum(new, cap)
        diff = old_c != new_c
        gr.set_map(omap)
        self._start_edges()
        if self.S == START:
            self._recompute_start()
        idx = np.argwhere(diff)
        if len(idx) == 0:
            return 0
        if self.kind is HeuristicKind.OBSTACLE_AWARE:
            self._build_field(now)
            self._rekey()
        freed = bool(np.any(new_c[diff] > old_c[diff]))
        res, origin = omap.resolution, omap.grid.origin
        lo = origin + (idx.min(axis=0) - 1) * res  # grown by the trilinear stencil
        hi = origin + (idx.max(axis=0) + 2) * res
        self._reserve(2 * (len(self.g) + len(self.rhs)))
        return int(
            DK.dstar_touch(
                lo, hi, gr.prims.reach + 1e-9, freed, self.g, self.rhs, self.bp, self.queued,
                self.goal, self.dirty, self.H, self.state, self.hz, gr.KU, gr.fp,
                self.ip, gr.geo,
            )  # fmt: skip
        )
