"""Coarse far away, fine near the vehicle: the coarse route against a brute-force Dijkstra and the
site's true geometry, the window's fine plan against the route and the truth, and the cage
untouched (guidance/scale/route.py, hierarchy.py)."""

import itertools
import subprocess
import sys

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from guidance.planner.plan import PlannerConfig, plan
from guidance.scale.hierarchy import FarConfig, plan_far, sample_polyline
from guidance.scale.route import RouteConfig, RouteStatus, cell_rates, coarse_route
from guidance.scale.window import LocalWindow
from tests.guidance.scale_site import N_POINTS, small_map, small_site

START, GOAL = np.array([2.5, 2.5, -2.5]), np.array([27.5, 27.5, -3.5])


@pytest.fixture(scope="module")
def site():
    return small_site()


@pytest.fixture(scope="module")
def smap():
    return small_map()


def _brute_force_cost(free, rate, res, s, t):
    """Dijkstra of scipy over the same 26-connected graph of free cells."""
    shape = free.shape
    flat = np.arange(free.size).reshape(shape)
    rows, cols, w = [], [], []
    for d in itertools.product((-1, 0, 1), repeat=3):
        if d == (0, 0, 0):
            continue
        a = tuple(slice(max(-x, 0), n - max(x, 0)) for x, n in zip(d, shape, strict=True))
        b = tuple(slice(max(x, 0), n + min(x, 0)) for x, n in zip(d, shape, strict=True))
        ok = free[a] & free[b]
        rows.append(flat[a][ok])
        cols.append(flat[b][ok])
        w.append(res * np.linalg.norm(d) * np.minimum(rate[a], rate[b])[ok])
    g = coo_matrix((np.concatenate(w), (np.concatenate(rows), np.concatenate(cols))),
                   shape=(free.size, free.size)).tocsr()
    return dijkstra(g, indices=int(np.ravel_multi_index(s, shape)))[
        int(np.ravel_multi_index(t, shape))]


def test_route_is_optimal_at_epsilon_one_and_bounded_above_it(smap):
    exact = RouteConfig(epsilon=1.0)
    r1 = coarse_route(smap.coarse, START, GOAL, exact)
    assert r1.ok, r1.message
    free, rate = cell_rates(smap.coarse, exact)
    want = _brute_force_cost(free, rate, 1.0, r1.cells[0], r1.cells[-1])
    assert r1.cost == pytest.approx(want, rel=1e-9)
    r2 = coarse_route(smap.coarse, START, GOAL, RouteConfig(epsilon=2.0))
    assert want - 1e-9 <= r2.cost <= 2.0 * want
    assert r2.expansions < r1.expansions
    # the cells form a 26-connected chain of free cells
    steps = np.abs(np.diff(r2.cells, axis=0))
    assert np.all(steps.max(1) == 1) and np.all(free[tuple(r2.cells.T)])


def test_route_is_collision_free_against_the_true_geometry(site, smap):
    config = RouteConfig()
    route = coarse_route(smap.coarse, START, GOAL, config)
    along = sample_polyline(route.points, 0.05)
    assert site.distance(along).min() > config.vehicle_radius + config.margin
    heights = -along[1:-1, 2]
    assert heights.min() >= config.alt_min - 0.5 and heights.max() <= config.alt_max + 0.5


def test_route_refuses_bad_ends(site, smap):
    assert coarse_route(smap.coarse, [-5.0, 1, -2], GOAL).status is RouteStatus.OUT_OF_BOUNDS
    lo, hi = site.boxes[site.kinds.index("building")]
    on_wall = np.array([lo[0], (lo[1] + hi[1]) / 2, max(lo[2], -5.0)])
    free_start = smap.coarse.grid.centres(coarse_route(smap.coarse, START, GOAL).cells[:1])[0]
    status = coarse_route(smap.coarse, free_start, on_wall, RouteConfig(snap=0)).status
    assert status is RouteStatus.GOAL_BLOCKED
    # the default snap joins an end whose own cell is not free (START is 0.3 m from a wall's
    # coarse cell) to the nearest free cell
    assert coarse_route(smap.coarse, START, GOAL, RouteConfig(snap=0)).status is \
        RouteStatus.START_BLOCKED


@pytest.fixture(scope="module")
def far(site, smap):
    win = LocalWindow(smap.store, site.bounds)
    win.place(START)
    return win, plan_far(smap, win, START, GOAL, FarConfig())


def _fine_samples(far_plan):
    tr = far_plan.fine.trajectory
    return tr.sample(tr.times(0.05))[0]


def test_fine_plan_reaches_the_local_goal_and_clears_the_truth(site, far):
    win, fp = far
    assert fp.ok, (fp.route.message, fp.fine and fp.fine.message)
    assert not fp.final and np.all(win.contains(fp.local_goal, 1.0 - 1e-9))
    x = _fine_samples(fp)
    assert np.linalg.norm(x[-1] - fp.local_goal) <= PlannerConfig().goal_tol_p + 1e-9
    # the plan clears the sampled points by the radius; a true surface point lies within
    # max_gap of a sample, so the truth is cleared by radius - max_gap at least
    assert site.distance(x).min() > 0.25 - site.max_gap(N_POINTS)


def test_fine_plan_stays_in_the_routes_corridor(far):
    _, fp = far
    x = _fine_samples(fp)
    r = sample_polyline(fp.route.points, 0.05)
    deviation = np.min(np.linalg.norm(x[:, None] - r[None], axis=2), axis=1)
    assert deviation.max() <= 3.0  # the corridor: the route's 1 m cells +- 2.5 m


def test_coarse_cost_bounds_the_fine_cost_on_the_fine_path(smap, far):
    """The route's cost functional (rates from the coarse lower bound, full speed) evaluated on
    the fine trajectory is at most what the fine planner paid for it (time and cover terms)."""
    _, fp = far
    config = FarConfig()
    x = _fine_samples(fp)
    seg = np.linalg.norm(np.diff(x, axis=0), axis=1)
    c = config.route.cost
    lb = smap.coarse.lower_bound(x) - 0.1 * np.sqrt(3) / 2  # voxel-centre distances vs points
    rate = (c.rho_time + c.rho_c * (c.f_max - c.potential(np.maximum(lb, 0)))) / \
        config.route.v_max
    coarse = float(np.sum(seg * np.minimum(rate[:-1], rate[1:])))
    terms = fp.fine.cost
    fine = c.rho_time * terms.time + c.rho_c * terms.j_far
    assert 0 < coarse <= fine * (1 + 1e-9)


def test_window_plan_is_the_plan_on_a_direct_map(site, smap, far):
    """The window adds nothing to the planner's view: the same points, the same plan, bit for
    bit, as an ObstacleMap built directly."""
    from guidance.obstacle_map import ObstacleMap

    win = LocalWindow(smap.store, site.bounds)
    omap = win.place(START)
    pts = smap.store.in_box(omap.bounds_min, omap.bounds_max)
    direct = ObstacleMap(pts, omap.bounds_min, omap.bounds_max)
    goal = far[1].local_goal
    a, b = plan(omap, START, goal), plan(direct, START, goal)
    assert a.ok and b.ok
    ta, tb = a.trajectory, b.trajectory
    assert np.array_equal(ta.sample(ta.times(0.05))[0], tb.sample(tb.times(0.05))[0])


def test_the_cage_plan_does_not_touch_the_scale_package():
    code = (
        "import sys; from common.world import load_world; "
        "from guidance.obstacle_map import ObstacleMap; from guidance.planner import plan; "
        "w = load_world('lwall_cage'); m = ObstacleMap.from_world(w); "
        "r = plan(m, w.start, w.goal('hidden')); assert r.ok, r.message; "
        "bad = [k for k in sys.modules if k.startswith(('guidance.scale', "
        "'guidance.scenarios.site'))]; print(bad)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300, check=True)
    assert out.stdout.strip() == "[]"
