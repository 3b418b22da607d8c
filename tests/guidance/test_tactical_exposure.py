"""The MPC's exposure term: the blurred rate field's gradient, the Gauss-Newton quadratic, and a
closed loop that is seen less with it.

References: central finite differences of the interpolated blurred field (the gradient); the
stage cost's own value and gradient, evaluated from the TacticalTerms it builds, against
w_e lambda_b and w_e grad at the linearisation point (the model (e) of tactical.py); the flown
track's exposure from trajectory_exposure, apart from the guidance (the closed loop).
"""

import numpy as np
import pytest

from common.world import load_world
from guidance.errors import InvalidInputError
from guidance.fmpc.tactical import TacticalCost, TacticalWeights
from guidance.model import N_STATE, POS
from guidance.obstacle_map import ObstacleMap
from guidance.planner import CoverMode
from guidance.scenarios.watched import fly_watched
from guidance.stack.settings import StackSettings, tracking_weights
from guidance.visibility import DetectionModel, SmoothRate, smooth_rate


@pytest.fixture(scope="module")
def scene():
    world = load_world("lwall_watched")
    omap = ObstacleMap.from_world(world)
    return world, omap, smooth_rate(omap, world.observers, DetectionModel(), 0.3)


def _points_inside_cells(omap, rng, n):
    """Random points whose coordinates lie well inside a cell of voxel centres (so that a
    finite-difference step does not cross a face, where the trilinear gradient jumps)."""
    g = omap.grid
    cell = rng.integers(0, np.array(g.shape) - 1, size=(n, 3))
    frac = rng.uniform(0.1, 0.9, size=(n, 3))
    return g.origin + (cell + 0.5 + frac) * g.resolution


def test_the_gradient_is_the_derivative_of_the_blurred_field(scene):
    world, omap, smooth = scene
    rng = np.random.default_rng(4)
    p = _points_inside_cells(omap, rng, 400)
    lam, grad = smooth.at(p)
    assert np.all(lam >= 0.0) and lam.max() > 0.05
    h = 1e-5
    fd = np.empty_like(grad)
    for a in range(3):
        e = np.zeros(3)
        e[a] = h
        fd[:, a] = (smooth.at(p + e)[0] - smooth.at(p - e)[0]) / (2 * h)
    np.testing.assert_allclose(grad, fd, rtol=1e-6, atol=1e-8 * np.abs(fd).max())
    # the blur spreads the shadow edges: the gradient is non-zero in a band, not at one voxel
    assert np.mean(np.linalg.norm(grad, axis=1) > 1e-3) > 0.3
    # at voxel centres the interpolant is the blurred field itself
    idx = rng.integers(0, np.array(omap.grid.shape), size=(50, 3))
    v, _ = smooth.at(omap.grid.centres(idx))
    np.testing.assert_allclose(v, smooth.values[idx[:, 0], idx[:, 1], idx[:, 2]], rtol=1e-12)


def test_the_stage_quadratic_matches_the_exposure_at_the_plan(scene):
    world, omap, smooth = scene
    s = StackSettings()
    Q, Qf, _ = tracking_weights(s)
    w_e = 7.0
    with_e = TacticalCost(Q, Qf, TacticalWeights(w_exposure=w_e, gamma=1.0), exposure=smooth)
    without = TacticalCost(Q, Qf, TacticalWeights(gamma=1.0))
    T = 12
    rng = np.random.default_rng(1)
    plan = world.observers[0].position + rng.uniform(-1.5, 1.5, size=(T, 3))
    plan[:, 2] = -1.0
    prev = np.zeros((T, N_STATE))
    prev[:, POS] = plan
    x0 = np.zeros(N_STATE)
    goal = np.array([9.0, 5.3, -1.0])
    a, b = (c.terms(x0, goal, T, prev) for c in (with_e, without))
    plan = a.plan_pos_ned  # the previous plan shifted one stage: where the terms linearise
    lam, grad = smooth.at(plan)
    np.testing.assert_allclose(a.exposure_rate, lam)
    on = lam > 1e-6
    assert on.sum() >= T // 2

    def stage(terms, t, x):
        W, c = terms.stage_weight(t), terms.x_ref[t]
        return (x - c) @ W @ (x - c), 2 * W @ (x - c)

    for t in np.flatnonzero(on):
        x = np.zeros(N_STATE)
        x[POS] = plan[t]
        fa, ga = stage(a, t, x)
        fb, gb = stage(b, t, x)
        # gradient exact at the plan: w_e grad lambda_b; the Hessian is the Gauss-Newton one
        np.testing.assert_allclose((ga - gb)[POS], w_e * grad[t], rtol=1e-7, atol=1e-9)
        H = a.stage_weight(t)[POS, POS] - b.stage_weight(t)[POS, POS]
        g = grad[t]
        np.testing.assert_allclose(2 * H, w_e * np.outer(g, g) / (2 * lam[t]), atol=1e-10)
        # the model is convex and its value rises along the slope as lambda_b does, to first order
        assert np.linalg.eigvalsh(H).min() > -1e-12
        step = 1e-4 * g / max(np.linalg.norm(g), 1e-12)
        xs = x.copy()
        xs[POS] += step
        df = (stage(a, t, xs)[0] - stage(b, t, xs)[0]) - (fa - fb)
        dl = w_e * (smooth.at((plan[t] + step)[None])[0][0] - lam[t])
        assert df == pytest.approx(dl, rel=1e-2, abs=1e-12)


def test_bad_exposure_input_is_named(scene):
    _, _, smooth = scene
    Q = np.eye(N_STATE)
    with pytest.raises(InvalidInputError, match="w_exposure"):
        TacticalWeights(w_exposure=-1.0)
    with pytest.raises(InvalidInputError, match="exposure"):
        TacticalCost(Q, Q, TacticalWeights(), exposure=smooth.values)
    with pytest.raises(InvalidInputError, match="sigma"):
        smooth_rate(scene[1], scene[0].observers, DetectionModel(), -0.1)
    assert isinstance(smooth, SmoothRate)


def test_the_closed_loop_with_the_term_is_seen_less():
    off = fly_watched(CoverMode.SIGHT, w_exposure=0.0)
    on = fly_watched(CoverMode.SIGHT)  # the default weight
    assert on.run.reached and off.run.reached
    # measured (linear model, 0.1 s ticks): Lambda 0.78 -> 0.60, seen 2.85 s -> 2.15 s
    assert on.exposure.integrated_rate < 0.9 * off.exposure.integrated_rate
    assert on.exposure.time_visible < off.exposure.time_visible
    assert on.run.time_to_goal <= 1.1 * off.run.time_to_goal
    assert on.run.min_clearance > 0.0
