"""The lattice term's backward search (relaxed_lattice.relaxed_dijkstra) and its numbering
(bound_kernels.state_index) against plain references.

References: a heapq Dijkstra written from the module docstring's definition of the relaxed
graph (edges into (k_p, k_v) from (k_p - 2 w - u, w), w = k_v - u; cost |u|^2 tau plus the
trapezoid sum of the cell rates at the five cover samples p + v t + u t^2 / 2; no sample
outside the flight box), on keys (not on the kernel's compact index), and a direct
enumeration of the key box for the numbering.
"""

import heapq
import itertools
import math

import numpy as np
import pytest

from guidance.planner import make_graph
from guidance.planner.bound_kernels import in_key_box, state_index
from guidance.planner.kernels import COVER_SAMPLES
from guidance.planner.relaxed_lattice import graph_lattice_term, relaxed_dijkstra
from tests.guidance.test_planner_exposure import SOUTH, sight
from tests.guidance.test_planner_search import GOAL, START, config, small_map


def test_state_index_numbers_one_parity_class_of_the_key_box_without_gaps():
    lo, n_kp, kv_max = np.array([-2, 1, 0]), np.array([4, 3, 2]), 2
    nv = 2 * kv_max + 1
    seen = {}
    for k in itertools.product(*(range(a - 1, a + n + 1) for a, n in zip(lo, n_kp, strict=True))):
        for v in itertools.product(range(-kv_max - 1, kv_max + 2), repeat=3):
            inside = all(lo[i] <= k[i] < lo[i] + n_kp[i] and abs(v[i]) <= kv_max
                         for i in range(3))
            assert in_key_box(*k, *v, lo, n_kp, kv_max) == inside
            s = state_index(*k, *v, lo, n_kp, kv_max)
            assert (s >= 0) == inside
            if inside:  # the parity class: of a = (k_p - lo) nv + k_v + kv_max per axis
                cls = tuple(((k[i] - lo[i]) * nv + v[i] + kv_max) % 2 for i in range(3))
                seen.setdefault(cls, []).append(s)
    m = np.prod((n_kp * nv + 1) // 2)
    for idx in seen.values():  # one-to-one within a class, and inside the array
        assert len(set(idx)) == len(idx) and 0 <= min(idx) and max(idx) < m
    assert len(seen[(0, 0, 0)]) == m  # the class of the even a fills it


def reference_L(graph, cap):
    """L(s) <= cap of every state, by Dijkstra over keys (module docstring)."""
    h, pr, eff = graph.heuristic, graph.prims, graph._effort
    rate, o, res = h.cell_rate, h.origin, h.cell_res
    box_lo, box_hi = graph.flight_box()
    kv_max, lo, n_kp = eff.kv_max, eff.lo, eff.n_kp
    unit = pr.limits.a_max / int(np.abs(pr.k_u).max())
    v_max, tau, dp, dv = pr.limits.v_max, pr.tau, pr.dp, pr.dv
    ts = np.linspace(0.0, tau, COVER_SAMPLES)
    wts = np.full(COVER_SAMPLES, tau / (COVER_SAMPLES - 1))
    wts[0] = wts[-1] = wts[0] / 2
    g = graph.goal

    U = np.asarray(pr.k_u, np.int64)
    eff_u = unit ** 2 * np.sum(U * U, axis=1) * tau
    t1, t2 = ts[None, :, None], ts[None, :, None] ** 2 / 2

    def edges_into(kp, kv):
        """(predecessor keys, costs) of the edges into (kp, kv), all inputs at once."""
        w = np.asarray(kv)[None, :] - U
        kp0 = np.asarray(kp)[None, :] - 2 * w - U
        ok = ((np.abs(w).max(axis=1) <= kv_max)
              & (dv * dv * np.sum(w * w, axis=1) <= v_max * v_max * (1 + 1e-9))
              & np.all(kp0 >= lo, axis=1) & np.all(kp0 < lo + n_kp, axis=1))
        w, kp0, u, e = w[ok], kp0[ok], U[ok], eff_u[ok]
        x = (graph.anchor + dp * kp0)[:, None, :] + dv * w[:, None, :] * t1 \
            + unit * u[:, None, :] * t2
        inside = np.all((x >= box_lo - 1e-9) & (x <= box_hi + 1e-9), axis=(1, 2))
        c = np.clip(np.floor((x - o) / res).astype(int), 0, np.array(rate.shape) - 1)
        r = rate[c[..., 0], c[..., 1], c[..., 2]] * v_max  # rate per second
        cost = np.where(inside, e + np.sum(wts[None, :] * r, axis=1), math.inf)
        return kp0, w, cost

    start = graph.start_v  # at rest: the start's parity class is that of (0, 0)
    assert not np.any(start)
    nv = 2 * kv_max + 1
    par = tuple((-lo[i] * nv + kv_max) % 2 for i in range(3))
    best, heap = {}, []
    for k in itertools.product(*(range(a, a + n) for a, n in zip(lo, n_kp, strict=True))):
        if np.linalg.norm(graph.anchor + dp * np.array(k) - g.p) > g.tol_p:
            continue
        key = (k, (0, 0, 0))
        if tuple(((k[i] - lo[i]) * nv + kv_max) % 2 for i in range(3)) == par:
            best[key] = 0.0
            heap.append((0.0, key))
    heapq.heapify(heap)
    done = {}
    while heap:
        d, key = heapq.heappop(heap)
        if key in done or d > cap:
            if d > cap:
                break
            continue
        done[key] = d
        kp0, w, cost = edges_into(*key)
        for a, b, c in zip(kp0.tolist(), w.tolist(), cost.tolist(), strict=True):
            q, nd = (tuple(a), tuple(b)), d + c
            if nd < best.get(q, math.inf) and q not in done:
                best[q] = nd
                heapq.heappush(heap, (nd, q))
    return done


# the lattice anchored off the map's voxel faces: no cover sample on a cell boundary, where
# the kernel's and the reference's rounding may pick either cell (both valid lower bounds)
OFF_FACES = np.array([0.013, 0.017, 0.011])


@pytest.mark.parametrize("rho_c", [0.0, 9.0])
def test_the_backward_search_equals_a_plain_dijkstra_on_the_relaxed_graph(rho_c):
    graph = make_graph(small_map(), START + OFF_FACES, GOAL,
                       config(cost=sight(w_seen=60.0, rho_c=rho_c), observers=(SOUTH,)))
    h, eff, pr = graph.heuristic, graph._effort, graph.prims
    assert h.cell_rate.shape == graph.omap.grid.shape and h.cell_res == graph.omap.resolution
    L, F, rate, reach = graph_lattice_term(graph, h)
    L = L[:, 0, 0]
    ref = reference_L(graph, F)
    closed = 0
    for (kp, kv), lr in ref.items():
        s = state_index(*kp, *kv, eff.lo, eff.n_kp, eff.kv_max)
        x = graph.anchor + pr.dp * np.array(kp) - graph.start_p
        hb = rate * max(float(np.linalg.norm(x)) - reach, 0.0)
        if math.isfinite(L[s]):  # closed: exact
            closed += 1
            assert L[s] == pytest.approx(lr, rel=1e-12, abs=1e-12)
        else:  # left open: the reading F - h_b is a lower bound
            assert F - hb <= lr + 1e-9
    assert closed > 100
    # every state the kernel closed has L <= F, so the reference found it too
    assert np.sum(np.isfinite(L)) == closed
    # and without h_b, capped, it is Dijkstra itself: the same states closed
    args = graph_lattice_args(graph)
    L0, B0 = relaxed_dijkstra(*args(cap=F / 3, hb_rate=0.0))
    ref0 = {k: v for k, v in ref.items() if v <= F / 3}
    assert np.sum(np.isfinite(L0)) == len(ref0)
    for (kp, kv), lr in ref0.items():
        s = state_index(*kp, *kv, eff.lo, eff.n_kp, eff.kv_max)
        assert L0[s] == pytest.approx(lr, rel=1e-12, abs=1e-12)


def graph_lattice_args(graph):
    """relaxed_dijkstra's arguments for a graph started at rest (as graph_lattice_term)."""
    h, eff, pr = graph.heuristic, graph._effort, graph.prims
    box_lo, box_hi = graph.flight_box()
    k = np.ascontiguousarray(pr.k_u, np.int64)
    g = graph.goal

    def args(cap, hb_rate):
        return (np.ascontiguousarray(h.cell_rate, float), np.asarray(h.origin, float),
                float(h.cell_res), float(pr.limits.v_max), np.asarray(graph.anchor, float),
                float(pr.dp), float(pr.dv), float(pr.tau), k,
                float(pr.limits.a_max) / int(np.abs(k).max()), np.asarray(eff.lo, np.int64),
                np.asarray(eff.n_kp, np.int64), int(eff.kv_max), np.asarray(g.p, float),
                float(g.tol_p), float(g.tol_v), box_lo, box_hi, np.zeros((1, 6), np.int64),
                float(cap), float(hb_rate), np.asarray(graph.start_p, float), 0.0)
    return args


def test_the_cell_rates_in_float32_stay_lower_bounds():
    from guidance.planner.heuristic import _below32

    a = np.concatenate([np.random.default_rng(3).uniform(0.0, 50.0, 10_000), [0.0, np.inf]])
    b = _below32(a)
    assert b.dtype == np.float32 and np.all(b.astype(float) <= a)
    fin = np.isfinite(a)
    up = np.nextafter(b[fin], np.float32(np.inf)).astype(float)
    assert np.all(up > a[fin])  # the largest float32 at or below each value
    assert b[-1] == np.inf and b[-2] == 0.0


@pytest.mark.parametrize("rho_c", [0.0, 9.0])
@pytest.mark.parametrize("start_v", [None, (0.3, 0.1, 0.0)])  # at rest; off the lattice
def test_a_closed_label_bounds_the_effort_tables_so_the_kernel_reads_it_alone(rho_c, start_v):
    """bound_kernels.effort_bound returns a closed L without D: every relaxed path is one of
    D's (its samples cost >= rate_min tau an edge, its effort per axis >= G_x), so L >= D; and
    the reading is then L itself, where an open state reads max(D, F - h_b)."""
    from guidance.planner.bound_kernels import effort_bound, table_bound

    graph = make_graph(small_map(), START, GOAL,
                       config(cost=sight(w_seen=60.0, rho_c=rho_c), observers=(SOUTH,)),
                       start_v=None if start_v is None else np.array(start_v))
    eff, pr, g = graph._effort, graph.prims, graph.goal
    L = graph.effort[2][:, 0, 0]
    nv = 2 * eff.kv_max + 1
    step, per_s = pr.limits.v_max * pr.tau, graph.heuristic.rate * pr.tau
    if graph.step.on_lattice:  # the states' parity class: the first target's (the kernel's)
        k0 = np.concatenate([np.zeros(3, int), np.round(graph.start_v / pr.dv).astype(int)])
    else:
        k0 = np.concatenate([graph.step.k_p[0], graph.step.k_v[0]])
    par = [((k0[i] - eff.lo[i]) * nv + k0[3 + i] + eff.kv_max) % 2 for i in range(3)]
    checked = opened = 0
    for k in itertools.product(*(range(a, a + n) for a, n in zip(eff.lo, eff.n_kp, strict=True))):
        p = graph.anchor + pr.dp * np.array(k)
        gap = float(np.linalg.norm(p - g.p)) - g.tol_p
        for v in itertools.product(range(-eff.kv_max, eff.kv_max + 1), repeat=3):
            s = state_index(*k, *v, eff.lo, eff.n_kp, eff.kv_max)
            if s < 0 or any(((k[i] - eff.lo[i]) * nv + v[i] + eff.kv_max) % 2 != par[i]
                            for i in range(3)):
                continue  # another parity class: no state of this problem
            D = table_bound(eff.table, *k, *v, gap, step, per_s, eff.lo, eff.n_kp, eff.kv_max)
            h = effort_bound(np.array(k), np.array(v), p, graph.fp, graph.ip, graph.geo,
                             graph.effort)
            if math.isfinite(L[s]):
                checked += 1
                assert D <= L[s] + 1e-9 * max(1.0, L[s])
                assert h == L[s]
            else:
                opened += 1
                assert h >= D
    assert checked > 100 and opened > 100


def test_the_least_cell_rate_is_kept_with_the_rates():
    """Heuristic.cell_rate_min, which the kernel takes in place of its own scan, is the least
    finite cell rate (0 when none is finite), as np.min finds it."""
    from guidance.planner.relaxed_lattice import finite_min

    graph = make_graph(small_map(), START, GOAL,
                       config(cost=sight(w_seen=60.0, rho_c=9.0), observers=(SOUTH,)))
    r = graph.heuristic.cell_rate
    assert graph.heuristic.cell_rate_min == float(np.min(r[np.isfinite(r)])) > 0.0
    assert finite_min(np.array([[[np.inf, 3.5], [2.25, np.inf]]], np.float32)) == 2.25
    assert finite_min(np.full((1, 1, 2), np.inf)) == 0.0
