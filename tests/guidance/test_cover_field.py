"""The side distance of the cover potential (guidance/planner/cover_field.py, (6.11) read from a
wall's sides): against a brute-force per-slice distance, its bound by the 3D field, and the
planner's cover integral recomputed from it."""

import numpy as np
import pytest

from guidance.obstacle_map import ObstacleMap, sample_box_surface
from guidance.planner import CoverCost, Limits, PlannerConfig, plan
from guidance.planner.cover_field import side_cap, side_distance, side_distance_at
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
