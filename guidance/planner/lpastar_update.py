"""LPA*'s map changes (lpastar.LPAStar.update_map): which known nodes a new map affects, and
how each is queued again.

When the map changes, only edges that pass through the changed region change cost; the nodes
those edges enter get their rhs recomputed and, where now inconsistent, queued. The next
``compute`` repairs only those, so the replan equals a fresh A* on the new map (same cost) with
far fewer expansions. The changed region is found by diffing distance fields, capped where
neither the collision check nor the potential can see a difference (d >= max(d_thr, d_min)
+ sqrt3 res: a trilinear sample mixes voxels up to sqrt3 res apart; capping at max(d_thr,
d_min) alone, as first written, missed edges whose stencil straddles the cap), grown by one
voxel (the interpolation stencil); known nodes within v_max tau of it are touched.
Every transform runs on the sub-block around the change, not the whole map.

Lazy repair (a departure from Koenig's update-every-changed-vertex step): a touched node is
dirty and queued under a lower bound of its key; its exact rhs is computed only when it is
popped, and a dirty node whose bound is not below the goal's key is never recomputed. The
bound: when obstacles were only added, no edge became flyable and an edge's cost fell by at
most rho_c tau min(F_max, L_F max Delta d) (``fall_bound``), so rhs >= rhs_old - that, and
nodes whose edges saw no fall are not touched at all; otherwise (space freed) min over
predecessors g + c_floor, c_floor = rate_min tau. rhs recomputation evaluates only edges from
predecessors with a finite g that could still win. In the first case the bounds are not even
pushed: one pass over the known nodes (``lpa_scan``) collects them sorted by key (the
"deferred" bounds, lpastar_deferred.py), and the search pushes each when the queue reaches
its key; a map change costs a scan of the known nodes, not a heap push and three dict writes
for each of the 10-25 thousand nodes a cover change reaches (update 15-32 ms on the
benchmark's changes, from 38-69 ms).

The heuristic's field is not rebuilt on a map change (27 ms) but repaired (``repair_field``): a
new obstacle adds cover, which lowers nearby rates (an added obstacle can make edges cheaper,
so the old field is not admissible as it stands), and the blocks it touches are merged as min
rate / union of traversable blocks and only the decreases propagated. The queue is then
re-keyed; nodes whose field reachability flipped are touched too (the kernel prunes edges
into nodes the field marks unreachable).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numba import njit
from scipy import ndimage

from common.structs import build
from guidance.errors import InvalidInputError
from guidance.obstacle_map import ObstacleMap
from guidance.planner import lpastar_kernel as LK
from guidance.planner.grid_dijkstra import grid_dijkstra_decrease
from guidance.planner.heuristic import HeuristicKind, _coarsen
from guidance.planner.kernels import (
    decode,
    encode,
    heuristic_at,
    key_position,
)
from guidance.planner.lpastar_deferred import Deferred, deferred_empty
from guidance.planner.lpastar_kernel import (
    GOAL,
    START,
    _push_bound,
    _push_key,
    _unstep,
    _update,
    heapify,
)


def _near_block(mask: np.ndarray, vox: float, grow: float, stencil: bool = False, coarsen: int = 1):
    """Distances (m) to the set voxels of ``mask`` on the sub-block that can lie within
    ``grow`` of them: (near, block start index, voxel size, grow, grid shape), or None.
    Local, so a small change costs a small transform whatever the map's size.

    ``stencil``: also count the voxels one step around the set (the trilinear stencil: a
    changed voxel moves the field one voxel around it), done by widening ``grow`` by that
    step's length sqrt3 vox. ``coarsen`` c > 1: the transform runs on blocks of c^3 voxels
    (a block is set when any of its voxels is) and ``grow`` widens by the two blocks' half
    diagonals, sqrt3 c vox: a superset of the nodes within ``grow``, for 1/c^3 of the work."""
    c = int(coarsen)
    grow = grow + (np.sqrt(3) * vox if stencil else 0.0)
    if c > 1:
        mask = _coarsen(mask, c, False, np.any)
        vox, grow = vox * c, grow + np.sqrt(3) * vox * c
    idx = np.argwhere(mask)
    if len(idx) == 0:
        return None
    m = int(np.ceil(grow / vox)) + 2
    lo = np.maximum(idx.min(axis=0) - m, 0)
    hi = np.minimum(idx.max(axis=0) + m + 1, mask.shape)
    sub = mask[lo[0] : hi[0], lo[1] : hi[1], lo[2] : hi[2]]
    near = ndimage.distance_transform_edt(~sub, sampling=vox)
    return near, lo.astype(np.int64), float(vox), float(grow), np.array(mask.shape, np.int64)


def change_cap(graph) -> float:
    """The distance (m) at and beyond which no change of the field is seen by an edge:
    max(d_thr, d_min) + sqrt3 res (``update_map``'s comment)."""
    return max(graph.cost.d_thr, graph.d_min) + 1e-6 + np.sqrt(3) * graph.omap.resolution


def update_map(lpa, omap: ObstacleMap) -> int:
    """Switch to a changed map (same grid) and queue the nodes it affects; returns how many
    known nodes it touched.

    ``omap`` may be a new map or the same one updated in place (``ObstacleMap.add_points``,
    ``remove_points_in_box``): the diff is taken against the graph's own copy of the
    distance field from the last call.
    """
    graph = lpa.graph
    new = np.asarray(omap.distance, dtype=np.float64)
    if new.shape != graph.dist.shape:
        raise InvalidInputError(
            f"omap: expected a map on the same grid {graph.dist.shape}, got {new.shape}"
        )
    old, old_c, sides = graph.dist, graph.cover, graph.cover is not graph.dist
    # Capped at max(d_thr, d_min) + sqrt3 res: a trilinear sample mixes voxels up to
    # sqrt3 res apart, so voxels equal once capped there give samples that are equal or
    # all >= the cap (F = 0, clear) on both maps (the field is 1-Lipschitz); the goal
    # field's rates see d up to d_thr + sqrt3 res too (heuristic.py).
    cap_h = change_cap(graph)
    lo, hi = capped_change_box(old, new, cap_h)
    graph.set_map(omap)
    cover = (old_c, graph.cover) if sides else None
    if sides:  # the potential reads the side distance (cover_field.py): its changes too
        lo_s, hi_s = capped_change_box(old_c, graph.cover, cap_h)
        if np.all(hi_s > lo_s):
            lo, hi = (lo_s, hi_s) if np.any(hi <= lo) else (np.minimum(lo, lo_s),
                                                             np.maximum(hi, hi_s))
    box = None if np.any(hi <= lo) else tuple(slice(a, b) for a, b in zip(lo, hi, strict=True))
    lpa._start_edges()
    res = omap.resolution
    hd = omap.grid.half_diagonal
    off = (np.ones((1, 1, 1)), np.zeros(3, np.int64), 1.0, -1.0, np.ones(3, np.int64))
    dmax, dlo, dscale, dcap = fall_bound(lpa, old, new, box, cap_h, cover)
    if dscale > 0:  # only added: dmax > 0 around every changed voxel (see fall_bound)
        a = (np.where(dmax > 0, 0.0, 1.0), dlo, res, 0.5, np.array(new.shape, np.int64))
    elif box is not None:
        changed = np.zeros(new.shape, bool)
        changed[box] = np.minimum(old[box], cap_h) != np.minimum(new[box], cap_h)
        if cover is not None:
            changed[box] |= np.minimum(old_c[box], cap_h) != np.minimum(cover[1][box], cap_h)
        a = _near_block(changed, res, graph.prims.reach + 2 * hd, stencil=True) or off
    else:
        a = off
    b = off
    old_field = graph.field
    if graph.heuristic.kind is HeuristicKind.OBSTACLE_AWARE and box is not None:
        heur = repair_field(lpa, old, new, box, cap_h)
        graph.set_heuristic(heur)
        flipped = np.isfinite(old_field) != np.isfinite(heur.field)
        b = _near_block(flipped, heur.resolution, 2 * hd + heur.resolution) or off
    gr = graph
    # leftovers of a bounded compute: plainly dirty before D is replaced
    lpa._grow(int(lpa.state[0]) + len(lpa.D.k1) + 64)
    lpa_flush_deferred(lpa.D, lpa.dirty, lpa.queued, lpa.H, lpa.state, lpa.eps,
                          lpa._sp, gr.fp, gr.ip, gr.geo, gr.field)  # fmt: skip
    lpa.D = deferred_empty()
    drop = b is off
    if not drop:  # pruning flipped somewhere: cached edge sets may be stale
        lpa.C = LK.cache_init(lpa._rows, len(graph.U))
    if int(lpa.state[0]) > 2 * len(lpa.queued) + 1024:  # mostly stale entries
        LK.lpa_compact(lpa.queued, lpa.H, lpa.state)
    lpa._grow(int(lpa.state[0]) + len(lpa.queued) + 64)
    fchanged = old_field != gr.field if gr.field is not old_field else np.zeros((1, 1, 1), bool)
    nodes, dk1, dlb, dn, touched = lpa_scan(
        lpa.g, lpa.rhs, lpa.queued, lpa.dirty, lpa.H, lpa.state, lpa.eps,
        gr.start_key, lpa._sp, gr.fp, gr.ip, gr.geo, gr.field, *a, *b, fchanged,
        lpa.C, drop, dmax, dlo, dscale, dcap,
    )  # fmt: skip
    if len(dn):
        order = np.lexsort((dlb, dk1))
        dk1, dlb, dn = dk1[order], dlb[order], dn[order]
        by_node = np.argsort(dn, kind="stable")
        lpa.D = build(Deferred, {
            "k1": dk1, "bound": dlb, "node": dn, "by_node": dn[by_node], "position": by_node,
            "settled": np.zeros(len(dn), bool), "cursor": np.zeros(1, np.int64)})
    lpa._grow(int(lpa.state[0]) + 2 * len(nodes) + 2 * len(graph.U) + 64)
    lpa_touch(nodes, gr.start_key, lpa.g, lpa.rhs, lpa.bp, lpa.queued, lpa.dirty,
                 lpa.H, lpa.state, lpa.eps, lpa.start_keys, lpa.start_cost, lpa._sp,
                 gr.KU, gr.fp, gr.ip, gr.geo, gr.field)  # fmt: skip
    return int(touched)


def coarse_rates(lpa, dist: np.ndarray):
    """(traversable, rate) of the field's blocks over ``dist`` (a block-aligned part of
    the map), as heuristic.build_heuristic computes them, without its goal-connectivity
    filter (a superset: the field stays a relaxation)."""
    gr, c = lpa.graph, lpa.graph.cost
    omap = gr.omap
    res = omap.resolution
    trav = dist > omap.vehicle_radius - omap.grid.half_diagonal - 1e-6
    d_low = np.maximum(dist - np.sqrt(3) * res, gr.d_min)
    rate = (c.rho_time + c.rho_c * (c.f_max - c.potential(d_low))) / gr.prims.limits.v_max
    rate = np.where(trav, rate, np.inf)
    return _coarsen(trav, lpa._co, False, np.any), _coarsen(rate, lpa._co, np.inf, np.min)


def repair_field(lpa, old: np.ndarray, new: np.ndarray, box: tuple, cap_h: float):
    """The goal field after a map change, repaired in place of a rebuild (27 ms).

    The blocks whose rate or traversability can differ (around the voxels in the slices
    ``box``) are
    recomputed and merged with the stored ones as the min of rates and, where space was
    freed, the union of traversable blocks: a relaxation of both maps, so only decreases
    have to be propagated (grid_dijkstra.grid_dijkstra_decrease, cost ~ the blocks whose W
    falls). The stored blocks start as those the field reached (its goal-connectivity
    filter keeps enclosed pockets out). The field stays admissible on every map seen; it
    only weakens as changes pile up (a fresh ``LPAStar`` starts from a rebuilt one)."""
    gr = lpa.graph
    heur = gr.heuristic
    co = lpa._co
    lo_c = np.array([sl.start for sl in box]) // co
    hi_c = np.minimum((np.array([sl.stop for sl in box]) - 1) // co + 1, lpa._trav_c.shape)
    lo_f, hi_f = lo_c * co, np.minimum(hi_c * co, new.shape)
    fine = tuple(slice(a, b) for a, b in zip(lo_f, hi_f, strict=True))
    t, r = coarse_rates(lpa, new[fine])
    freed = np.minimum(new[fine], cap_h) > np.minimum(old[fine], cap_h)
    blk = tuple(slice(a, b) for a, b in zip(lo_c, hi_c, strict=True))
    lpa._trav_c[blk] |= t & _coarsen(freed, co, False, np.any)
    np.minimum(lpa._rate_c[blk], r, out=lpa._rate_c[blk])
    W = np.array(heur.field, dtype=np.float64, copy=True)
    grid_dijkstra_decrease(W, lpa._trav_c, lpa._rate_c, lo_c, hi_c, heur.resolution)
    return dataclasses.replace(heur, field=W)


def fall_bound(lpa, old: np.ndarray, new: np.ndarray, box: tuple | None, cap_h: float,
               cover: tuple[np.ndarray, np.ndarray] | None = None):
    """How much any edge's cost can have fallen, per voxel of the edge's end node, when
    obstacles were only added: (dmax, block start, scale, cap) for ``lpa_scan`` /
    ``lpa_touch``; scale 0 (use the predecessor bound) when space was freed or F is not
    Lipschitz (k < 1).

    An edge's searched cost changes only through its far term rho_c sum_i w_i (F_max -
    F(d_i)) (cost.py), sum_i w_i = tau, so it falls by at most rho_c tau max_i
    (F(d_new,i) - F(d_old,i)) <= rho_c tau min(F_max, L_F max_i (d_old,i - d_new,i)) with
    L_F = k F_max / d_thr. Only voxels whose distance changed below ``cap_h`` can move a
    sample's cost or clearance (``update_map``), so Delta d counts those (a fall above
    d_thr + sqrt3 res moves no cost: counting it only loosens the bound, and keeps dmax
    > 0 wherever an edge may have been blocked); its max is taken over a cube covering
    every stencil of every sample of every edge into or out of the voxel's nodes (reach +
    half diagonal + sqrt3 res), so dmax > 0 marks every node whose edges may have
    changed. ``box``: the slices holding every changed voxel (None: none). ``cover``: (old,
    new) side distance when the potential reads it (cover_field.py): Delta d is then the
    larger of the two fields' falls (F reads the side distance, the clearance D)."""
    gr = lpa.graph
    c = gr.cost
    none = (np.zeros((1, 1, 1)), np.zeros(3, np.int64), 0.0, 0.0)
    if box is None or c.k < 1.0:
        return none
    o, n = old[box], new[box]
    if np.any(np.minimum(n, cap_h) > np.minimum(o, cap_h)):
        return none  # edges may have become flyable
    res = gr.omap.resolution
    w = int(np.ceil((gr.prims.reach + gr.omap.grid.half_diagonal) / res + np.sqrt(3))) + 1
    fall = np.where(n < cap_h, np.maximum(o - n, 0.0), 0.0)
    if cover is not None:
        cs_o, cs_n = cover[0][box], cover[1][box]
        fall = np.maximum(fall, np.where(cs_n < cap_h, np.maximum(cs_o - cs_n, 0.0), 0.0))
    start = np.array([sl.start for sl in box])
    lo = np.maximum(start - w, 0)
    hi = np.minimum(np.array([sl.stop for sl in box]) + w, new.shape)
    sub = np.zeros(tuple(hi - lo))
    inner = tuple(slice(a - b, a - b + m) for a, b, m in zip(start, lo, fall.shape, strict=True))
    sub[inner] = fall
    dmax = ndimage.maximum_filter(sub, size=2 * w + 1, mode="constant", cval=0.0)
    tau = gr.prims.tau
    return (
        np.ascontiguousarray(dmax),
        lo.astype(np.int64),
        float(c.rho_c * tau * c.k * c.f_max / c.d_thr),
        float(c.rho_c * tau * c.f_max),
    )


@njit(cache=True, nogil=True)
def _fall_delta(p, o, res, dmax, dlo, dscale, dcap):
    """How much the rhs of a node at p can have fallen when obstacles were only added: an
    edge's cost fell by at most min(dcap, dscale max Delta d), Delta d the fall of the
    distance field around it (``dmax``: its max over the edges into or out of each voxel,
    block from voxel ``dlo``; LPAStar._fall_bound)."""
    ix = int(np.floor((p[0] - o[0]) / res)) - dlo[0]
    iy = int(np.floor((p[1] - o[1]) / res)) - dlo[1]
    iz = int(np.floor((p[2] - o[2]) / res)) - dlo[2]
    mx, my, mz = dmax.shape
    if 0 <= ix < mx and 0 <= iy < my and 0 <= iz < mz:
        return min(dcap, dscale * dmax[ix, iy, iz])
    return dcap


@njit(cache=True, nogil=True)
def lpa_touch(
    nodes, start_key, g, rhs, bp, queued, dirty, H, state, eps, start_keys,
    start_cost, start_p, KU, fp, ip, geo, field,
):  # fmt: skip
    """After a map change, for the nodes ``lpa_scan`` could not defer (space freed, or the
    field's reachability flipped near them): mark them dirty (their rhs is stale) and queue
    each under a lower bound of its key, min over predecessors g(p) + c_floor, c_floor =
    rate_min tau (every edge costs at least that); the exact rhs is computed only when a
    node is popped."""
    c_floor = fp[0].h_rate * fp[0].tau
    kp0 = np.empty(3, np.int64)
    kv0 = np.empty(3, np.int64)
    ka0 = np.empty(3, np.int64)
    for i in range(nodes.shape[0]):
        s = nodes[i]
        if s == start_key or s == START:
            continue
        dirty[s] = 1
        lb = np.inf
        kp, kv, ka = decode(s, ip)
        for m in range(KU.shape[0]):
            _unstep(kp, kv, ka, KU[m], ip, kp0, kv0, ka0)
            k0 = encode(kp0, kv0, ka0, ip)
            if k0 >= 0:
                lb = min(lb, g.get(k0, np.inf) + c_floor)
        for m in range(start_keys.shape[0]):
            if start_keys[m] == s:
                lb = min(lb, g.get(START, np.inf) + c_floor)
        lb = min(lb, g.get(s, np.inf))
        if np.isfinite(lb):
            _push_bound(s, lb, queued, H, state, eps, start_p, fp, ip, geo, field, False)
        else:  # no predecessor has a path: its exact rhs is inf, settle it now
            del dirty[s]
            rhs[s] = np.inf
            if s in bp:
                del bp[s]
            _update(s, g, rhs, queued, H, state, eps, start_p, fp, ip, geo, field)
    heapify(H, state)  # the bounds above were appended unsorted


@njit(cache=True, nogil=True)
def _near(p, o, dims, near, lo, vox, grow):
    """True when p's voxel of ``near`` (a sub-block starting at voxel ``lo`` of a grid of
    ``dims`` voxels of size ``vox`` from origin ``o``; points on the map's faces clamp to
    it) is within ``grow`` of the changed voxels; voxels outside the sub-block are farther
    than ``grow`` by construction."""
    ix = min(max(int(np.floor((p[0] - o[0]) / vox)), 0), dims[0] - 1) - lo[0]
    iy = min(max(int(np.floor((p[1] - o[1]) / vox)), 0), dims[1] - 1) - lo[1]
    iz = min(max(int(np.floor((p[2] - o[2]) / vox)), 0), dims[2] - 1) - lo[2]
    nx, ny, nz = near.shape
    if ix < 0 or iy < 0 or iz < 0 or ix >= nx or iy >= ny or iz >= nz:
        return False
    return near[ix, iy, iz] <= grow


@njit(cache=True, nogil=True)
def capped_change_box(old, new, cap):
    """[lo, hi) voxel bounds of every voxel where min(old, cap) != min(new, cap), in one pass
    without temporaries (hi <= lo on some axis when none changed)."""
    nx, ny, nz = old.shape
    lo = np.array([nx, ny, nz], np.int64)
    hi = np.zeros(3, np.int64)
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                if min(old[i, j, k], cap) != min(new[i, j, k], cap):
                    lo[0] = min(lo[0], i)
                    lo[1] = min(lo[1], j)
                    lo[2] = min(lo[2], k)
                    hi[0] = max(hi[0], i + 1)
                    hi[1] = max(hi[1], j + 1)
                    hi[2] = max(hi[2], k + 1)
    return lo, hi


@njit(cache=True, nogil=True)
def lpa_flush_deferred(D, dirty, queued, H, state, eps, start_p, fp, ip, geo, field):
    """Make every unsettled deferred node plainly dirty, pushing the bounds not yet pushed
    (before D is replaced). The caller makes room for len(D) entries."""
    k1, lb, nodes, done, cur = D.k1, D.bound, D.node, D.settled, D.cursor
    for j in range(k1.shape[0]):
        if done[j]:
            continue
        s = nodes[j]
        dirty[s] = 1
        if j >= cur[0]:
            _push_bound(s, lb[j], queued, H, state, eps, start_p, fp, ip, geo, field)
        done[j] = True
    cur[0] = k1.shape[0]


@njit(cache=True, nogil=True)
def lpa_scan(
    g, rhs, queued, dirty, H, state, eps, start_key, start_p, fp, ip, geo, field,
    near_a, lo_a, vox_a, grow_a, dims_a, near_b, lo_b, vox_b, grow_b, dims_b,
    fchanged, C, drop, dmax, dlo, dscale, dcap,
):  # fmt: skip
    """One pass over the known nodes after a map change (set a: near the changed voxels; set
    b: near where the field's reachability flipped; ``grow`` < 0 switches a set off):

    * queued nodes where the heuristic's field moved (``fchanged``, its grid) get a fresh
      first key from their second, pushed (the old entries go stale);
    * nodes of set a forget their cached edges (``drop``);
    * nodes of set a alone, when obstacles were only added (``dscale`` > 0; the bound
      delta: ``_fall_delta``), are deferred: their bound min(g, rhs - delta) and
      its key are returned, to be pushed only when the search reaches that key (``lpa_run``)
      and recomputed only when popped; a node whose delta is 0, or whose rhs is inf, keeps
      its state;
    * the others are returned for ``lpa_touch`` (the predecessor bound).

    Returns (eager nodes, deferred first keys, bounds, nodes, nodes in a or b)."""
    n_all = len(rhs) + len(g)
    dk1 = np.empty(n_all)
    dlb = np.empty(n_all)
    dn = np.empty(n_all, np.int64)
    en = np.empty(n_all, np.int64)
    nd = 0
    ne = 0
    touched = 0
    crow = C.rows
    o, res, hres = geo[0].origin, fp[0].res, fp[0].h_res
    fx, fy, fz = fchanged.shape
    rekey = fx * fy * fz > 1
    pushed = False
    for pass_ in range(2):
        d = rhs if pass_ == 0 else g
        for s in d:
            if s == GOAL or (pass_ == 1 and s in rhs):
                continue
            if s == START:
                p = (start_p[0], start_p[1], start_p[2])
            else:
                p = key_position(s, fp, ip, geo)
            if rekey:
                ix = min(max(int(np.floor((p[0] - o[0]) / hres)), 0), fx - 1)
                iy = min(max(int(np.floor((p[1] - o[1]) / hres)), 0), fy - 1)
                iz = min(max(int(np.floor((p[2] - o[2]) / hres)), 0), fz - 1)
                if fchanged[ix, iy, iz] and s in queued:
                    k0 = queued[s]
                    k = (k0[1] + eps * heuristic_at(p, fp, ip, geo, field), k0[1], k0[2])
                    if k != k0:
                        _push_key(s, k, queued, H, state, False)
                        pushed = True
            f = 0
            if grow_a >= 0 and _near(p, o, dims_a, near_a, lo_a, vox_a, grow_a):
                f |= 1
            if grow_b >= 0 and _near(p, o, dims_b, near_b, lo_b, vox_b, grow_b):
                f |= 2
            if f == 0:
                continue
            touched += 1
            if drop and f & 1 and s in crow:
                del crow[s]
            if s == start_key or s == START:
                continue
            if dscale > 0 and f == 1 and s not in dirty:
                delta = _fall_delta(p, o, res, dmax, dlo, dscale, dcap)
                r = rhs.get(s, np.inf)
                if delta <= 0.0 or not np.isfinite(r):
                    continue
                lb = min(g.get(s, np.inf), r - delta)
                dk1[nd] = lb + eps * heuristic_at(p, fp, ip, geo, field)
                dlb[nd] = lb
                dn[nd] = s
                nd += 1
            else:
                en[ne] = s
                ne += 1
    if pushed:
        heapify(H, state)
    return en[:ne], dk1[:nd], dlb[:nd], dn[:nd], touched
