"""The side distance of the cover potential (guidance/planner/cover_field.py, (6.11) read from a
wall's sides) and its banded form D_b (a low top counts): against brute-force distances, their
bounds by the 3D field, and the planner's cover integral recomputed from them."""

import numpy as np
import pytest

from guidance.obstacle_map import ObstacleMap, sample_box_surface
from guidance.planner import CoverCost, Limits, PlannerConfig, plan
from guidance.planner.cover_field import (
    cover_distance,
    cover_distance_at,
    side_cap,
    side_distance,
    side_distance_at,
)
from guidance.planner.kernels import COVER_SAMPLES

LO, HI = np.array([0.0, 0.0, -2.0]), np.array([3.0, 2.0, 0.0])
WALL = (np.array([1.4, 0.0, -1.0]), np.array([1.6, 1.4, 0.0]))  # 1 m high, NED z up to -1


def wall_map(radius=0.2):
    pts = sample_box_surface(*WALL, 0.05)
    return ObstacleMap(pts, LO, HI, resolution=0.1, vehicle_radius=radius)


def test_side_distance_is_the_nearest_occupied_voxel_of_the_same_slice():
    rng = np.random.default_rng(5)
    occ_pts = rng.uniform(LO, HI, (25, 3))
    omap = ObstacleMap(occ_pts, LO, HI, resolution=0.1)
    ds = side_distance(omap)
    g = omap.grid
    occ = omap.occupied
    idx = np.argwhere(np.ones(g.shape, bool))
    for i, j, k in idx[rng.choice(len(idx), 300, replace=False)]:
        mine = np.argwhere(occ[:, :, k])
        if len(mine) == 0:
            assert ds[i, j, k] == side_cap(omap)
            continue
        brute = np.min(np.hypot(mine[:, 0] - i, mine[:, 1] - j)) * g.resolution
        assert ds[i, j, k] == pytest.approx(brute, abs=1e-9)
    assert np.all(ds >= omap.distance - 1e-6)  # D_s >= D: the heuristic's bound stays valid


def test_a_wall_covers_its_sides_not_its_top():
    omap = wall_map()
    beside = np.array([[1.9, 0.7, -0.5]])  # 0.3 m from the face, below the top
    above = np.array([[1.5, 0.7, -1.5]])  # 0.5 m over the top
    assert side_distance_at(omap, beside)[0] == pytest.approx(omap.distance_at(beside)[0],
                                                              abs=0.06)
    assert omap.distance_at(above)[0] < 0.6  # near the wall in 3D ...
    cost = CoverCost(d_thr=2.0)
    assert float(cost.potential(side_distance_at(omap, above)[0])) == 0.0  # ... but no cover
    assert float(cost.potential(side_distance_at(omap, beside)[0])) > 0.8


def test_the_planned_cover_integral_reads_the_side_distance():
    omap = wall_map()
    start, goal = np.array([0.5, 1.7, -0.5]), np.array([2.5, 1.7, -0.5])
    cfg = PlannerConfig(limits=Limits(v_max=1.0, a_max=1.0), tau=0.5, epsilon=1.0,
                        goal_tol_p=0.2, cost=CoverCost(rho_t=10, rho_c=9, f_max=1.0, d_thr=1.0))
    res = plan(omap, start, goal, cfg)
    assert res.ok
    w = cfg.cost
    j_c = j_c3 = 0.0
    for seg in res.trajectory.segments:  # (6.12): the primitive's samples, trapezoid weights
        s = np.linspace(0.0, seg.dt, COVER_SAMPLES)[:, None]
        p = seg.p0 + seg.v0 * s + seg.a0 * s**2 / 2 + seg.j * s**3 / 6
        wt = np.full(COVER_SAMPLES, seg.dt / (COVER_SAMPLES - 1))
        wt[0] = wt[-1] = wt[0] / 2
        j_c += float(wt @ (w.f_max * np.maximum(0.0, 1 - side_distance_at(omap, p) / w.d_thr)))
        j_c3 += float(wt @ (w.f_max * np.maximum(0.0, 1 - omap.distance_at(p) / w.d_thr)))
    assert j_c > 0.0
    assert res.cost.j_c == pytest.approx(j_c, rel=1e-9, abs=1e-12)
    # over the wall's top, the thesis's 3D field would have counted cover the plan does not get
    top = res.trajectory.sample(res.trajectory.times(0.02))[0][:, 2].min()
    if top < WALL[0][2]:
        assert j_c3 > j_c


def test_the_3d_form_is_kept_behind_a_flag():
    omap = wall_map()
    start, goal = np.array([0.5, 1.7, -0.5]), np.array([2.5, 1.7, -0.5])
    base = dict(limits=Limits(v_max=1.0, a_max=1.0), tau=0.5, epsilon=1.0, goal_tol_p=0.2)
    cost = CoverCost(rho_t=10, rho_c=9, f_max=1.0, d_thr=1.0, sides_only=False)
    res = plan(omap, start, goal, PlannerConfig(cost=cost, **base))
    assert res.ok
    j_c = 0.0
    for seg in res.trajectory.segments:
        s = np.linspace(0.0, seg.dt, COVER_SAMPLES)[:, None]
        p = seg.p0 + seg.v0 * s + seg.a0 * s**2 / 2 + seg.j * s**3 / 6
        wt = np.full(COVER_SAMPLES, seg.dt / (COVER_SAMPLES - 1))
        wt[0] = wt[-1] = wt[0] / 2
        j_c += float(wt @ np.maximum(0.0, 1 - omap.distance_at(p) / cost.d_thr))
    assert res.cost.j_c == pytest.approx(j_c, rel=1e-6)


def _brute_banded(omap, i, j, k, nb):
    """min over occupied voxels of slice k and of the slices k+1..k+nb below it (NED z down) that
    are not occupied throughout, of the 3D centre-to-centre distance; None: there is none."""
    occ = omap.occupied
    best = None
    for kk in range(k, min(k + nb, occ.shape[2] - 1) + 1):
        if kk > k and occ[:, :, kk].all():
            continue
        pts = np.argwhere(occ[:, :, kk])
        if len(pts):
            d = np.sqrt(np.min((pts[:, 0] - i) ** 2 + (pts[:, 1] - j) ** 2 + (kk - k) ** 2))
            best = d if best is None else min(best, d)
    return None if best is None else best * omap.resolution


@pytest.mark.parametrize("with_floor", [False, True])
def test_banded_distance_is_the_nearest_occupied_voxel_at_or_below_within_the_band(with_floor):
    rng = np.random.default_rng(7)
    pts = rng.uniform(LO, HI, (25, 3))
    if with_floor:  # a walled world's floor: every voxel of the bottom slice, no cover
        xy = np.stack(np.meshgrid(np.arange(0.05, 3.0, 0.1), np.arange(0.05, 2.0, 0.1)), -1)
        pts = np.concatenate([pts, np.c_[xy.reshape(-1, 2), np.full(xy[..., 0].size, -0.02)]])
    omap = ObstacleMap(pts, LO, HI, resolution=0.1)
    assert omap.occupied[:, :, -1].all() == with_floor
    nb = 4
    db, ds = cover_distance(omap, 0.4), side_distance(omap)
    idx = np.argwhere(np.ones(omap.grid.shape, bool))
    for i, j, k in idx[rng.choice(len(idx), 300, replace=False)]:
        want = _brute_banded(omap, i, j, k, nb)
        if want is None:
            assert db[i, j, k] == ds[i, j, k] == side_cap(omap)
        else:
            assert db[i, j, k] == pytest.approx(want, abs=1e-9)
    # D <= D_b <= D_s: the heuristic's bound on D holds for D_b
    assert np.all(db >= omap.distance - 1e-6) and np.all(db <= ds)
    assert cover_distance(omap, 0.0) is ds  # no band: the side distance itself


def test_a_low_top_covers_within_the_band_and_nothing_above_does():
    omap = wall_map()
    top = WALL[0][2]  # -1.0: the top face
    over = np.array([[1.5, 0.7, top - 0.35]])  # 0.35 m over the top
    high = np.array([[1.5, 0.7, top - 0.75]])  # 0.75 m over it
    assert cover_distance_at(omap, over, 0.5)[0] == pytest.approx(
        omap.distance_at(over)[0], abs=0.06)  # the 3D distance to the top
    assert side_distance_at(omap, over)[0] > 1.0  # the side distance sees no wall there
    assert cover_distance_at(omap, high, 0.5)[0] > 1.0  # deeper than the band: not cover
    # an overhang (the wall seen from below its top's level is its side; from under a roof,
    # nothing above counts): a slab at z -1.6..-1.5 over open floor
    slab = sample_box_surface(np.array([0.2, 0.2, -1.6]), np.array([1.0, 1.0, -1.5]), 0.05)
    om2 = ObstacleMap(slab, LO, HI, resolution=0.1)
    below = np.array([[0.6, 0.6, -1.2]])  # 0.3 m under the slab
    assert om2.distance_at(below)[0] < 0.4
    assert cover_distance_at(om2, below, 0.5)[0] > 1.0


def test_the_planned_cover_integral_reads_the_banded_distance():
    omap = wall_map()
    start, goal = np.array([0.5, 0.7, -1.4]), np.array([2.5, 0.7, -1.4])  # over the wall
    cost = CoverCost(rho_t=10, rho_c=9, f_max=1.0, d_thr=1.0, k=0.3, top_band=0.5)
    cfg = PlannerConfig(limits=Limits(v_max=1.0, a_max=1.0), tau=0.5, epsilon=1.0,
                        goal_tol_p=0.2, cost=cost)
    res = plan(omap, start, goal, cfg)
    assert res.ok
    j_c = j_s = 0.0
    for seg in res.trajectory.segments:  # (6.12) with F of (6.11) at k = 0.3
        s = np.linspace(0.0, seg.dt, COVER_SAMPLES)[:, None]
        p = seg.p0 + seg.v0 * s + seg.a0 * s**2 / 2 + seg.j * s**3 / 6
        wt = np.full(COVER_SAMPLES, seg.dt / (COVER_SAMPLES - 1))
        wt[0] = wt[-1] = wt[0] / 2
        j_c += float(wt @ cost.potential(cover_distance_at(omap, p, cost.top_band)))
        j_s += float(wt @ cost.potential(side_distance_at(omap, p)))
    assert res.cost.j_c == pytest.approx(j_c, rel=1e-9, abs=1e-12)
    assert j_c > j_s  # the top below counted: the side distance alone would not
