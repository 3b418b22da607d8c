"""The search graph: lattice nodes, their successors and predecessors, on one obstacle map.

A node is a packed int64 of integer lattice keys (k_p, k_v, k_a) (primitives.py, kernels.encode),
or ``START`` (-2) for a start off the lattice. Edges are the primitives; their cost, validity,
goal flag and the end node's heuristic come from the kernels. The graph is implicit: nothing is
stored but the map arrays, so A*, LPA* and brute-force Dijkstra all search the very same graph.
With an exposure cost (cost.w_seen > 0) the map arrays include the observers' detection-rate
field (guidance.visibility.rate_field), rebuilt with every new map, and (ACC) the heuristic
also holds the effort tables' bound (effort.py; ``effort``, kept off without the exposure
term so that those plans stay what they were).
"""

from __future__ import annotations

import math

import numpy as np

from common.structs import record
from guidance.errors import InvalidInputError
from guidance.obstacle_map import ObstacleMap
from guidance.planner import kernels as K
from guidance.planner.cost import CoverCost
from guidance.planner.cover_field import cover_distance
from guidance.planner.effort import effort_tables
from guidance.planner.heuristic import GoalRegion, Heuristic, HeuristicKind
from guidance.planner.primitives import ControlSpace, PrimitiveSet, start_step
from guidance.planner.relaxed_lattice import graph_lattice_term, lattice_params
from guidance.visibility import DetectionModel, Observer, rate_field

START = -2


def _bits(max_abs: float) -> int:
    """Bits of an offset-binary field holding integers in [-max_abs, max_abs]."""
    return int(np.ceil(np.log2(2 * (int(np.ceil(max_abs)) + 1)))) + 1


class LatticeGraph:
    """Successors / predecessors of lattice nodes on ``omap`` (see the module docstring).

    box_min, box_max: optional flight box (NED m) tighter than the map bounds, e.g. an
    altitude cap (z >= box_min[2] keeps the vehicle below -box_min[2] m of height).
    observers, detection: who the exposure term (cost.w_seen) hides from, and the rate model.
    """

    def __init__(
        self,
        omap: ObstacleMap,
        prims: PrimitiveSet,
        cost: CoverCost,
        goal: GoalRegion,
        heuristic: Heuristic,
        start_p,
        start_v,
        start_a=None,
        box_min=None,
        box_max=None,
        observers: tuple[Observer, ...] = (),
        detection: DetectionModel | None = None,
    ):
        self.prims, self.cost, self.goal = prims, cost, goal
        self.observers = tuple(observers)
        self.detection = DetectionModel() if detection is None else detection
        self.step = start_step(prims, start_p, start_v, start_a)
        self.start_p = np.asarray(start_p, float)
        self.start_v = np.asarray(start_v, float)
        self.start_a = np.zeros(3) if start_a is None else np.asarray(start_a, float)
        self.anchor = self.step.anchor
        self.jerk = prims.control is ControlSpace.JRK
        lim = prims.limits
        extent = float(np.max(omap.bounds_max - omap.bounds_min))
        bp = _bits(extent / prims.dp + 2)
        bv = _bits(lim.v_max / prims.dv + 1)
        ba = _bits(lim.a_max / prims.da + 1) if self.jerk else 1
        if 3 * (bp + bv + ba) > 63:
            raise InvalidInputError(
                f"tau: the lattice is too fine to key ({bp}+{bv}+{ba} bits per axis > 21); "
                "use a longer tau or a coarser input set"
            )
        self._bits = (bp, bv, ba)
        self.U = np.ascontiguousarray(prims.u, float)
        self.KU = np.ascontiguousarray(prims.k_u, np.int64)
        self._box = (box_min, box_max)
        self._bounds = (omap.bounds_min, omap.bounds_max)
        self._effort = None
        if cost.w_seen > 0.0 and len(self.observers) > 0:
            self._effort = effort_tables(
                prims, self.anchor, goal.p, goal.tol_p, goal.tol_v,
                omap.bounds_min if box_min is None else box_min,
                omap.bounds_max if box_max is None else box_max,
            )  # fmt: skip
        self.set_tube(None)
        self.set_heuristic(heuristic)
        self.set_map(omap)
        if self.step.on_lattice:
            kv0 = np.round(self.start_v / prims.dv).astype(np.int64)
            ka0 = (
                np.round(self.start_a / prims.da).astype(np.int64)
                if self.jerk
                else np.zeros(3, np.int64)
            )
            self.start_key = int(K.encode(np.zeros(3, np.int64), kv0, ka0, self.ip))
        else:
            self.start_key = START
        self._start_succ: dict[int, int] | None = None

    # ------------------------------------------------------------------ map and heuristic
    def flight_box(self) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi), NED m: the flight box within the map's bounds, where every sample of a
        searched edge lies (the lattice term's box, relaxed_lattice.py)."""
        (bmin, bmax), (lo, hi) = self._box, self._bounds
        return (np.maximum(lo, lo if bmin is None else bmin),
                np.minimum(hi, hi if bmax is None else bmax))

    def set_map(self, omap: ObstacleMap) -> None:
        """Use a new map (same grid); edge costs are re-evaluated on demand from now on."""
        self.omap = omap
        self.d_min = omap.vehicle_radius + omap.grid.half_diagonal
        self.dist = np.ascontiguousarray(omap.distance, dtype=np.float64)
        # the potential's distance: from obstacles' sides and low tops (cover_field.py), or D
        self._sides = self.cost.sides_only and self.cost.rho_c > 0.0
        self.cover = cover_distance(omap, self.cost.top_band) if self._sides else self.dist
        self._sight = self.cost.w_seen > 0.0 and len(self.observers) > 0
        self.rate = (
            rate_field(omap, self.observers, self.detection) if self._sight else np.zeros((1, 1, 1))
        )
        self._pack()

    def _pack(self) -> None:
        """The kernels' parameters ``fp``, ``ip``, ``geo`` (kernels.EDGE_PARAMS, LATTICE_BITS,
        GEOMETRY) from the map, primitives, cost, goal, heuristic and tube: the one place they
        are built."""
        omap, hz, (bp, bv, ba) = self.omap, self.heuristic, self._bits
        box_min, box_max = self._box
        c, pr, lim, goal = self.cost, self.prims, self.prims.limits, self.goal
        self.geo = record(K.GEOMETRY, {
            "origin": omap.grid.origin, "lo": omap.bounds_min, "hi": omap.bounds_max,
            "box_lo": omap.bounds_min if box_min is None else box_min,
            "box_hi": omap.bounds_max if box_max is None else box_max,
            "anchor": self.anchor, "goal": goal.p})
        self.fp = record(K.EDGE_PARAMS, {
            "tau": pr.tau, "res": omap.resolution, "d_min": self.d_min, "v_max": lim.v_max,
            "a_max": lim.a_max, "f_max": c.f_max, "d_thr": c.d_thr, "k": c.k, "rho_c": c.rho_c,
            "rho_time": c.rho_time, "w_seen": c.w_seen if self._sight else 0.0, "dp": pr.dp,
            "dv": pr.dv, "da": pr.da if self.jerk else 1.0,
            "tol_p": goal.tol_p, "tol_v": goal.tol_v, "tol_a": goal.tol_a, "slack": hz.slack,
            "ratio": hz.ratio, "h_rate": hz.rate, "h_res": hz.resolution,
            "x_slack": hz.excess_slack,
            **lattice_params(self._lattice, self.start_p)})
        eff = self._effort
        self.ip = record(K.LATTICE_BITS, {
            "jerk": int(self.jerk), "bp": bp, "bv": bv, "ba": ba,
            "field": int(hz.kind is HeuristicKind.OBSTACLE_AWARE), "tube": int(self._tubed),
            "effort": int(eff is not None), "eff_kv": 0 if eff is None else eff.kv_max,
            "eff_lo": np.zeros(3) if eff is None else eff.lo,
            "eff_n": np.zeros(3) if eff is None else eff.n_kp,
            "excess": int(eff is not None and hz.excess is not None),
            "sides": int(self._sides), "lattice": int(self._lattice is not None)})

    def set_tube(self, tube: np.ndarray | None) -> None:
        """Restrict every sample to voxels set in ``tube`` (grid-shaped bool), or lift it (None)."""
        self.tube = (
            np.ones((1, 1, 1), np.bool_) if tube is None else np.ascontiguousarray(tube, np.bool_)
        )
        self._tubed = tube is not None
        if hasattr(self, "omap"):
            self._pack()

    def set_heuristic(self, heuristic: Heuristic) -> None:
        self.heuristic = heuristic
        self.field = np.ascontiguousarray(heuristic.field, dtype=np.float64)
        none = np.zeros((1, 1, 1))
        self._lattice = graph_lattice_term(self, heuristic)  # (L, F, rate, reach), or None
        self.effort = (  # kernels.effort_bound: (the effort tables, the excess field W_x, L)
            none if self._effort is None else self._effort.table,
            none if heuristic.excess is None else np.ascontiguousarray(heuristic.excess, float),
            none if self._lattice is None else self._lattice[0])
        if hasattr(self, "omap"):
            self._pack()

    # ------------------------------------------------------------------ nodes
    def state(self, key: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(p, v, a) of a node, NED m, m/s, m/s^2."""
        if key == START:
            return self.start_p, self.start_v, self.start_a
        return K.key_state(key, self.fp, self.ip, self.geo)

    def inputs(self, key: int) -> np.ndarray:
        """The held inputs of the edges out of ``key`` (M, 3)."""
        return self.step.u if key == START else self.U

    def is_goal(self, key: int) -> bool:
        p, v, a = self.state(key)
        return bool(K.in_goal(p, v, a, self.fp, self.geo))

    def h(self, key: int) -> float:
        """h of a node: the kernels' (``expand``'s h of the edges into it)."""
        p, _, _ = self.state(key)
        h = float(K.heuristic_at(np.asarray(p, float), self.fp, self.ip, self.geo, self.field))
        if key != START and self._effort is not None and math.isfinite(h):
            kp, kv, _ = K.decode(key, self.ip)
            h = max(h, float(K.effort_bound(kp, kv, p, self.fp, self.ip, self.geo, self.effort)))
        return h

    # ------------------------------------------------------------------ edges
    def expand(self, key: int):
        """Kernel output for every input out of ``key``:
        (valid, keys, cost, j_q, far, h, goal, seen)."""
        if key == START:
            return K.expand(
                self.start_p,
                self.start_v,
                self.start_a,
                self.step.u,
                self.fp,
                self.ip,
                self.geo,
                self.dist,
                self.cover,
                self.rate,
                self.field,
                self.tube,
                self.effort,
            )
        return K.expand_key(
            key, self.U, self.fp, self.ip, self.geo, self.dist, self.cover, self.rate, self.field,
            self.tube, self.effort,
        )  # fmt: skip

    def successors(self, key: int):
        """(keys, costs, h, goal flags, input indices) of the valid edges out of ``key``."""
        valid, keys, cost, _, _, h, goal, _ = self.expand(key)
        idx = np.flatnonzero(valid)
        return (
            keys[idx].tolist(),
            cost[idx].tolist(),
            h[idx].tolist(),
            goal[idx].tolist(),
            idx.tolist(),
        )

    def predecessors(self, key: int) -> list[tuple[int, float, int]]:
        """(predecessor, edge cost, input index) of every valid edge into ``key``."""
        if key == START:
            return []  # nothing leads back into an off-lattice start
        valid, pk, cost = K.predecessors(
            key, self.KU, self.U, self.fp, self.ip, self.geo, self.dist, self.cover, self.rate,
            self.field,
            self.tube,
        )  # fmt: skip
        idx = np.flatnonzero(valid)
        out = list(zip(pk[idx].tolist(), cost[idx].tolist(), idx.tolist(), strict=True))
        if self.start_key == START:
            j = self.start_successors().get(key)
            if j is not None:
                c = self.edge_cost(START, j)
                if math.isfinite(c):
                    out.append((START, c, j))
        return out

    def start_successors(self) -> dict[int, int]:
        """Lattice node -> index of the first-step input reaching it (off-lattice start)."""
        if self._start_succ is None:
            self._start_succ = {}
            for i in range(len(self.step.u)):
                k = int(K.encode(self.step.k_p[i], self.step.k_v[i], self.step.k_a[i], self.ip))
                self._start_succ[k] = i
        return self._start_succ

    def edge_cost(self, key: int, u_index: int) -> float:
        valid, _, cost, *_ = self.expand(key)
        return float(cost[u_index]) if valid[u_index] else math.inf
