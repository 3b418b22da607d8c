"""Visibility fields: the sweep against the exact traversal, its shadow edges re-cast by the
traversal, the traversal against dense sampling of the segment, the leaping traversal against
the stepping one, the vehicle's ball against scipy's dilation and sampled points of the ball."""

import numpy as np
import pytest
from scipy import ndimage

from common.world import Box, Observer, World, load_world
from guidance.errors import InvalidInputError
from guidance.obstacle_map import ObstacleMap
from guidance.visibility import (
    SEEN,
    Visibility,
    disagreement,
    exact_field,
    raw_field,
    visibility_field,
)
from guidance.visibility.ball import ball_columns, ball_visibility, unpack_bits
from guidance.visibility.exact import (
    clearance,
    exact_visibility,
    points_visible,
    refine_bits,
    segment_clear,
    segment_clear_leaping,
)
from guidance.visibility.field import EDGE_BAND, ball_field


@pytest.fixture(scope="module")
def lwall():
    return ObstacleMap.from_world(load_world("lwall_cage"), vehicle_radius=0.25)


def random_boxes_map(seed: int) -> ObstacleMap:
    rng = np.random.default_rng(seed)
    boxes = []
    for n in range(12):
        lo = rng.uniform([0, 0, -3], [11, 5, -1])
        boxes.append(Box(f"b{n}", lo, np.minimum(lo + rng.uniform(0.2, 1.5, 3), [12, 6, 0])))
    bounds = Box("bounds", np.array([0, 0, -3.0]), np.array([12, 6, 0.0]))
    world = World("clutter", bounds, tuple(boxes))
    return ObstacleMap.from_world(world, vehicle_radius=0.2)


@pytest.mark.parametrize(
    "position", [[2.05, 3.05, -1.05], [6.8, 2.0, -1.0], [10.0, 5.5, -2.5], [7.4, 3.3, -0.4]]
)
def test_sweep_agrees_with_the_exact_traversal_on_the_lwall(lwall, position):
    ob = Observer(position)
    free = ~lwall.occupied
    sweep, exact = raw_field(lwall, ob, band=None), exact_field(lwall, ob)
    assert disagreement(sweep, exact, free) <= 0.02
    # the scene has both shadow and sight, so agreement is not trivial
    assert 0.05 < (exact[free] >= SEEN).mean() < 0.98 or position[2] > -0.5


@pytest.mark.parametrize(
    "position", [[7.1, 4.9, -1.1], [2.05, 3.05, -1.05], [10.0, 5.5, -2.5]]
)
def test_exact_edges_take_the_traversal_where_the_sweep_is_unsure(lwall, position):
    ob = Observer(position)
    free = ~lwall.occupied
    sweep, field = raw_field(lwall, ob, band=None), raw_field(lwall, ob)
    exact = exact_field(lwall, ob)
    lo, hi = EDGE_BAND
    band = free & (sweep > lo) & (sweep < hi)
    assert band.sum() > 100
    np.testing.assert_array_equal(field[band], exact[band])
    np.testing.assert_array_equal(field[~band], (sweep[~band] >= SEEN).astype(np.float32))
    # measured 0.005 % for the sentry (first position) against 1.27 % for the sweep alone
    assert disagreement(field, exact, free) <= min(0.002, 0.3 * disagreement(sweep, exact, free))


def random_occupancy(seed: int, shape, share: float) -> tuple[np.ndarray, np.ndarray]:
    """A random occupancy grid and its distance field (voxel centres to the nearest occupied
    centre, in units of 0.1: what ``ObstacleMap.distance`` holds at 0.1 m)."""
    occ = np.random.default_rng(seed).random(shape) < share
    if not occ.any():
        return occ, np.full(shape, 1e3, np.float32)
    return occ, ndimage.distance_transform_edt(~occ, sampling=0.1).astype(np.float32)


@pytest.mark.parametrize("seed, share", [(0, 0.0), (1, 0.002), (2, 0.01), (3, 0.05)])
def test_leaping_traversal_gives_the_stepping_traversals_answer(seed, share):
    occ, dist = random_occupancy(seed, (40, 31, 23), share)
    rng = np.random.default_rng(10 + seed)
    hi = np.array(occ.shape, float)
    leaped = 0
    for n in range(3000):
        if n % 2:  # from an eye to voxel centres, as the field casts them (ties included)
            a = rng.integers(0, occ.shape, 3) + rng.choice([0.5, 0.0, 0.37])
            b = rng.integers(0, occ.shape, 3) + 0.5
        else:
            a, b = rng.uniform(0, hi), rng.uniform(0, hi)
        a = np.minimum(a, hi - 1e-9)
        want = segment_clear(occ, *a, *b)
        r0 = clearance(occ, dist, 10.0, *a)
        assert segment_clear_leaping(occ, dist, 10.0, r0, *a, *b) == want, (a, b)
        assert segment_clear_leaping(occ, dist, 10.0, 0.0, *a, *b) == want, (a, b)
        leaped += want
    assert leaped > 300  # clear segments, the ones that leap farthest, are among them


def test_leaping_traversal_on_the_lwall_map(lwall):
    ob = Observer([7.1, 4.9, -1.1])
    u = (ob.position - lwall.grid.origin) / lwall.resolution
    scale = 1.0 / lwall.resolution
    r0 = clearance(lwall.occupied, lwall.distance, scale, *u)
    idx = np.argwhere(~lwall.occupied)[::37]
    for c in idx:
        b = c + 0.5
        assert segment_clear_leaping(
            lwall.occupied, lwall.distance, scale, r0, *u, *b
        ) == segment_clear(lwall.occupied, *u, *b)


def test_leaping_traversal_refuses_a_segment_leaving_the_grid():
    occ, dist = random_occupancy(4, (6, 5, 4), 0.05)
    with pytest.raises(InvalidInputError, match="outside the grid"):
        segment_clear_leaping(occ, dist, 10.0, 0.0, 0.5, 0.5, 0.5, 6.5, 2.5, 2.5)
    with pytest.raises(InvalidInputError, match="outside the grid"):
        segment_clear_leaping(occ, dist, 10.0, 0.0, -0.1, 0.5, 0.5, 2.5, 2.5, 2.5)


@pytest.mark.parametrize("seed, share", [(1, 0.002), (2, 0.01), (3, 0.05)])
def test_clearance_is_the_distance_to_the_nearest_occupied_cube(seed, share):
    occ, dist = random_occupancy(seed, (40, 31, 23), share)
    lo = np.argwhere(occ).astype(float)  # cubes [lo, lo + 1]
    rng = np.random.default_rng(seed)
    for a in rng.uniform(0, np.array(occ.shape), (200, 3)):
        gap = np.maximum(np.maximum(lo - a, 0.0), a - lo - 1.0)
        exact = np.sqrt((gap**2).sum(1)).min()
        got = clearance(occ, dist, 10.0, *a)
        if exact <= 8.0 - np.sqrt(3):
            assert got == pytest.approx(exact, abs=1e-9)
        else:  # beyond the scan the distance field's bound, never more than the truth
            assert got <= exact + 1e-9


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_sweep_agrees_with_the_exact_traversal_in_clutter(seed):
    omap = random_boxes_map(seed)
    free = ~omap.occupied
    rng = np.random.default_rng(100 + seed)
    for _ in range(2):
        while True:
            p = rng.uniform([0.5, 0.5, -2.5], [11.5, 5.5, -0.5])
            if omap.clearance(p)[0] > 0:
                break
        ob = Observer(p)
        exact = exact_field(omap, ob)
        assert (exact[free] < SEEN).mean() > 0.05  # some shadow to get right
        # the sweep smears shadows with distance; thin shadows of small boxes far away suffer
        # most: measured 1.6-3.0 % here (0.2-1.3 % on the L-wall), so this scene gets 4 %
        assert disagreement(raw_field(omap, ob, band=None), exact, free) <= 0.04


def test_sweep_sees_everything_in_an_empty_room():
    omap = ObstacleMap(np.zeros((0, 3)), [0, 0, -2], [4, 3, 0])
    V = raw_field(omap, Observer([1.0, 2.9, -0.3]))
    np.testing.assert_allclose(V, 1.0, atol=1e-5)


def test_observer_outside_the_grid_is_refused(lwall):
    with pytest.raises(InvalidInputError, match="outside the map grid"):
        raw_field(lwall, Observer([20.0, 3.0, -1.0]))


def test_traversal_matches_dense_sampling_of_the_segment():
    rng = np.random.default_rng(7)
    occ = rng.random((20, 16, 12)) < 0.08
    hi = np.array(occ.shape, float)
    for _ in range(150):
        a, b = rng.uniform(0, hi), rng.uniform(0, hi)
        s = np.linspace(0, 1, int(np.linalg.norm(b - a) / 1e-3) + 2)[:, None]
        cells = np.floor(a + s * (b - a)).astype(int)
        cells = np.minimum(cells, np.array(occ.shape) - 1)
        own, end = np.floor(a).astype(int), np.floor(b).astype(int)
        between = ~np.all(cells == own, 1) & ~np.all(cells == end, 1)
        blocked = occ[cells[between, 0], cells[between, 1], cells[between, 2]].any()
        assert segment_clear(occ, *a, *b) == (not blocked)


def test_traversal_treats_voxels_as_closed_cubes():
    occ = np.zeros((3, 3, 1), bool)
    through_edge = (0.5, 0.5, 0.5, 1.5, 1.5, 0.5)  # crosses the edge x = y = 1 exactly
    assert segment_clear(occ, *through_edge)
    occ[1, 0, 0] = True  # one voxel touching the edge blocks
    assert not segment_clear(occ, *through_edge)
    occ[1, 0, 0], occ[0, 1, 0] = False, True
    assert not segment_clear(occ, *through_edge)


def footprint(radius: float, resolution: float) -> np.ndarray:
    """The ball's footprint as a boolean array, from its z-columns."""
    cols = ball_columns(radius, resolution)
    n = int(np.abs(cols[:, :2]).max())
    h = int(cols[:, 2].max())
    foot = np.zeros((2 * n + 1, 2 * n + 1, 2 * h + 1), bool)
    for dx, dy, hh in cols:
        foot[dx + n, dy + n, h - hh : h + hh + 1] = True
    return foot


def test_ball_footprint_is_the_ball_of_radius_plus_half_a_diagonal():
    foot = footprint(0.25, 0.1)
    off = np.argwhere(foot) - np.array(foot.shape) // 2
    reach = 2.5 + 0.5 * np.sqrt(3)
    assert np.all(np.linalg.norm(off, axis=1) <= reach + 1e-9)
    g = np.arange(-4, 5)
    all_off = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    assert len(off) == int((np.linalg.norm(all_off, axis=1) <= reach).sum())


@pytest.mark.parametrize(
    "shape, radius", [((17, 13, 11), 0.25), ((20, 15, 64), 0.25), ((19, 14, 130), 0.4),
                      ((12, 12, 5), 0.1)]
)  # fmt: skip
def test_ball_equals_scipys_dilation_of_the_seen_set(shape, radius):
    rng = np.random.default_rng(3)
    foot = footprint(radius, 0.1)
    for share in (0.01, 0.1, 0.5):
        V = (rng.random(shape) < share).astype(np.float32)
        grey = ndimage.grey_dilation(V, footprint=foot, mode="constant", cval=0.0)
        np.testing.assert_array_equal(ball_visibility(V, radius, 0.1), grey)
    # on a soft field: the grey dilation's "seen"
    W = rng.random(shape).astype(np.float32) ** 4
    grey = ndimage.grey_dilation(W, footprint=foot, mode="constant", cval=0.0)
    np.testing.assert_array_equal(ball_visibility(W, radius, 0.1), grey >= SEEN)
    np.testing.assert_array_equal(ball_visibility(W, 0.0, 0.1), W >= SEEN)


@pytest.mark.parametrize("position", [[7.1, 4.9, -1.1], [2.05, 1.05, -1.05], [10.3, 0.7, -2.6]])
def test_ball_field_is_scipys_dilation_of_the_exact_edged_field(lwall, position):
    # ball_field goes from the exact edges to the ball on bits, never unpacking between
    ob = Observer(position)
    grey = ndimage.grey_dilation(
        raw_field(lwall, ob), footprint=footprint(0.25, 0.1), mode="constant", cval=0.0
    )
    np.testing.assert_array_equal(ball_field(lwall, ob), grey)


@pytest.mark.parametrize("seed", [0, 1])
def test_exact_edges_as_bits_over_two_words_of_height(seed):
    # a soft field over a random grid 70 voxels tall: every voxel strictly inside the band
    # and free gets the stepping traversal's answer, every other one V >= level
    occ, dist = random_occupancy(seed, (14, 11, 70), 0.03)
    rng = np.random.default_rng(seed)
    V = np.where(occ, 0.0, rng.random(occ.shape)).astype(np.float32)
    o = np.array([6.3, 4.6, 33.2]) + rng.uniform(-2, 2, 3)
    bits, cast = refine_bits(V, occ, dist, 10.0, *o, 0.3, 0.7, np.float32(SEEN))
    band = (V > 0.3) & (V < 0.7) & ~occ
    want = V >= SEEN
    for c in np.argwhere(band):
        want[tuple(c)] = segment_clear(occ, *o, *(c + 0.5))
    assert cast == band.sum() > 1000
    np.testing.assert_array_equal(unpack_bits(bits, occ.shape[2]), want.astype(np.float32))


def test_a_ball_of_64_voxels_is_refused():
    with pytest.raises(InvalidInputError, match="64 voxels"):
        ball_visibility(np.zeros((3, 3, 3), np.float32), 6.5, 0.1)


def sphere_points(n: int) -> np.ndarray:
    """n points spread on the unit sphere (Fibonacci lattice)."""
    i = np.arange(n) + 0.5
    z = 1 - 2 * i / n
    phi = np.pi * (1 + 5**0.5) * i
    rho = np.sqrt(1 - z * z)
    return np.stack([rho * np.cos(phi), rho * np.sin(phi), z], 1)


def test_a_ball_is_hidden_only_if_all_of_it_is(lwall):
    ob = Observer([2.05, 1.05, -1.05])
    ball, centre = visibility_field(lwall, ob), raw_field(lwall, ob)
    rng = np.random.default_rng(5)
    idx = np.argwhere(lwall.distance > lwall.vehicle_radius + 0.1)
    idx = idx[rng.choice(len(idx), 3000, replace=False)]
    pts = np.concatenate([sphere_points(64), np.zeros((1, 3))]) * lwall.vehicle_radius
    u_obs = (ob.position - lwall.grid.origin) / lwall.resolution
    truth = np.empty(len(idx), bool)
    for n, c in enumerate(idx):
        u = (c + 0.5) + pts / lwall.resolution
        truth[n] = points_visible(lwall.occupied, *u_obs, u).any()
    called_hidden = ball[idx[:, 0], idx[:, 1], idx[:, 2]] < SEEN
    centre_hidden = centre[idx[:, 0], idx[:, 1], idx[:, 2]] < SEEN
    # the centre alone calls many partly seen balls hidden: the test has teeth
    assert (centre_hidden & truth).sum() > 20
    # the ball field calls (almost) no partly seen ball hidden
    assert (called_hidden & truth).sum() <= 0.01 * called_hidden.sum()
    # and stays useful: most truly hidden balls are still called hidden
    assert (called_hidden & ~truth).sum() >= 0.8 * (~truth).sum()


def test_fields_are_memoised_until_the_map_changes():
    omap = ObstacleMap(np.zeros((0, 3)), [0, 0, -2], [4, 3, 0])
    ob = Observer([1.0, 1.0, -1.0])
    a = Visibility.of(omap, [ob]).fields[0]
    assert visibility_field(omap, ob) is visibility_field(omap, ob)
    wall = [[2.0, y, z] for y in np.arange(0, 3, 0.05) for z in np.arange(-2, 0, 0.05)]
    omap.add_points(np.array(wall))
    b = Visibility.of(omap, [ob]).fields[0]
    assert a.min() == 1.0 and b[-1].max() < SEEN  # behind the new wall, hidden
    # the exact edges leap over free space by the map's distance field, updated in place by
    # add_points: every voxel cast (a band holding all values) gives the traversal's answer
    u = (ob.position - omap.grid.origin) / omap.resolution
    everything = raw_field(omap, ob, band=(-1.0, 2.0))
    np.testing.assert_array_equal(everything, exact_visibility(omap.occupied, *u))


def test_the_lwall_watched_start_is_hidden_as_its_whole_ball_is():
    # the sweep's smear once had this start "seen" (docs/decisions.md "Exact shadow edges")
    world = load_world("lwall_watched")
    omap = ObstacleMap.from_world(world, vehicle_radius=0.25)
    ob = world.observers[0]
    u = (ob.position - omap.grid.origin) / omap.resolution
    start = np.asarray(world.start, float)
    for r in (0.0, 0.1, 0.25):  # the ball's surface and inside, by the exact traversal
        pts = start + r * np.concatenate([sphere_points(400), np.zeros((1, 3))])
        pts_vox = (pts - omap.grid.origin) / omap.resolution
        assert not points_visible(omap.occupied, *u, pts_vox).any()
    field = Visibility.of(omap, [ob]).at(start[None])[0, 0]
    sweep = ball_visibility(raw_field(omap, ob, band=None), 0.25, 0.1)
    alone = Visibility(omap.grid, (ob,), sweep[None]).at(start[None])[0, 0]
    assert field < SEEN <= alone  # the exact edges hide it; the sweep alone would not
