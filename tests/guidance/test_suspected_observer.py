"""A suspected observer (observers sharing a group: one observer at one of its candidate
positions, or absent) against a direct Monte Carlo draw of where it stands.

The reference never calls the mixture code: each draw picks every group's candidate (or none)
with its probability, then the flight is scored against the observers actually there, one at a
time with weight 1 (``trajectory_exposure`` of a single certain observer is 1 - exp(-Lambda),
the closed-form case of test_visibility_exposure.py), and detection is a Bernoulli draw per
present observer (independent Poisson processes). The tolerance is derived, not tuned: five
standard errors of the Monte Carlo mean, sqrt(P (1 - P) / M) (and the sample standard
deviation / sqrt(M) for the seconds seen): a false failure has probability below 1e-6.
"""

from dataclasses import replace

import numpy as np
import pytest

from common.world import Box, Observer, World
from guidance.errors import InvalidInputError
from guidance.obstacle_map import ObstacleMap
from guidance.visibility import DetectionModel, Visibility, seen_by, trajectory_exposure
from guidance.visibility.detection import detection_probability, seen_probability
from guidance.visibility.exposure import sample_weights

M = 100_000  # Monte Carlo draws


def _room() -> ObstacleMap:
    """12 x 6 x 3 m with a 1.5 m high wall across the middle of the route's south side."""
    wall = Box("wall", np.array([5.0, 2.0, -1.5]), np.array([7.0, 2.4, 0.0]))
    return ObstacleMap.from_world(_world([wall]), resolution=0.1, vehicle_radius=0.2)


def _world(boxes) -> World:
    room = Box("room", np.array([0.0, 0.0, -3.0]), np.array([12.0, 6.0, 0.0]))
    return World(name="room", bounds=room, obstacles=tuple(boxes))


def _route(dt=0.05):
    t = np.arange(0.0, 10.0 + dt / 2, dt)
    return t, np.stack([1.0 + t, 3.5 + 0.1 * np.sin(t), np.full_like(t, -1.0)], 1)


OBSERVERS = (
    Observer([6.0, 1.0, -1.0], weight=0.5, name="behind_wall", group="sentry"),
    Observer([3.0, 5.5, -1.0], weight=0.3, name="north", group="sentry",
             fov_direction=[1.0, 0.0, 0.0], fov_half_angle=np.radians(30)),
    Observer([10.0, 1.0, -2.0], weight=0.15, name="far", group="sentry"),  # absent: p = 0.05
    Observer([8.0, 5.0, -1.0], weight=0.6, name="gate", group="guard"),
    Observer([11.0, 4.0, -1.0], weight=0.2, name="gate2", group="guard"),  # absent: 0.2
    Observer([1.0, 1.0, -1.2], weight=0.3, name="known"),  # certain, weight as importance
)


@pytest.fixture(scope="module")
def scored():
    omap = _room()
    vis = Visibility.of(omap, OBSERVERS)
    t, p = _route()
    model = DetectionModel(lambda_0=0.5)  # P in the middle: the draw discriminates
    whole = trajectory_exposure(vis, model, t, p)
    single = [trajectory_exposure(Visibility.of(omap, [_certain(o)]), model, t, p)
              for o in OBSERVERS]
    return whole, single


def _certain(o: Observer) -> Observer:
    return replace(o, weight=1.0, group=None)


def _draw_present(rng) -> np.ndarray:
    """(M, K) bool: which observers stand where they might, one draw per row."""
    present = np.zeros((M, len(OBSERVERS)), bool)
    for group in ("sentry", "guard"):
        ks = [k for k, o in enumerate(OBSERVERS) if o.group == group]
        p = np.array([OBSERVERS[k].weight for k in ks])
        pick = rng.choice(len(ks) + 1, size=M, p=np.append(p, 1.0 - p.sum()))
        for j, k in enumerate(ks):
            present[:, k] = pick == j
    present[:, [k for k, o in enumerate(OBSERVERS) if o.group is None]] = True
    return present


def test_p_detect_is_the_mixture_of_a_monte_carlo_draw_of_positions(scored):
    whole, single = scored
    rng = np.random.default_rng(14)
    present = _draw_present(rng)
    # a certain observer of weight w detects with 1 - exp(-w Lambda); a candidate with its own
    lam = np.array([s.integrated_rate for s in single])
    w = np.array([1.0 if o.group else o.weight for o in OBSERVERS])
    detects = rng.random((M, len(OBSERVERS))) < -np.expm1(-w * lam)
    mc = float((present & detects).any(1).mean())
    tol = 5 * np.sqrt(mc * (1 - mc) / M)
    assert abs(whole.p_detect - mc) <= tol, (whole.p_detect, mc, tol)
    assert 0.1 < mc < 0.9  # the test discriminates: the flight is neither safe nor caught
    naive = -np.expm1(-whole.integrated_rate)  # 1 - exp(-E[Lambda]): not the mixture's P
    assert abs(naive - mc) > 3 * tol, (naive, mc)


def test_expected_seconds_seen_against_the_draw(scored):
    whole, _ = scored
    omap, (t, p) = _room(), _route()
    vis = Visibility.of(omap, OBSERVERS)
    seen = seen_by(OBSERVERS, p, vis.at(p))  # (K, N), geometric
    wt, _ = sample_weights(t, p)
    present = _draw_present(np.random.default_rng(7))
    patterns, which = np.unique(present, axis=0, return_inverse=True)  # a dozen line-ups
    per_pattern = [float(wt @ seen[row].any(0)) for row in patterns]
    per_draw = np.array(per_pattern)[which.ravel()]  # s seen by whoever is there, each draw
    tol = 5 * per_draw.std() / np.sqrt(M)
    assert abs(whole.expected_seen - per_draw.mean()) <= tol
    assert whole.expected_seen < whole.time_visible  # any candidate's view overstates it


def test_the_expected_integral_is_what_the_planner_prices_and_overstates_p(scored):
    whole, single = scored
    lam = np.array([s.integrated_rate for s in single])
    w = np.array([o.weight for o in OBSERVERS])
    assert whole.integrated_rate == pytest.approx(w @ lam, rel=1e-9)
    # Jensen: 1 - exp(-E[Lambda]) > the mixture's P whenever a group is uncertain
    assert -np.expm1(-whole.integrated_rate) > whole.p_detect + 0.01


def test_closed_forms_of_the_mixture():
    a = Observer([0.0, 0.0, 0.0], weight=0.3, group="g")
    b = Observer([1.0, 0.0, 0.0], weight=0.5, group="g")
    c = Observer([2.0, 0.0, 0.0], weight=2.0)
    lam = np.array([1.0, 0.2, 0.1])
    one_group = 0.3 * -np.expm1(-1.0) + 0.5 * -np.expm1(-0.2)
    assert detection_probability((a, b), lam[:2]) == pytest.approx(one_group, rel=1e-12)
    both = 1 - np.exp(-2.0 * 0.1) * (1 - one_group)
    assert detection_probability((a, b, c), lam) == pytest.approx(both, rel=1e-12)
    # no groups: the old 1 - exp(-sum w Lambda), bit for bit the certain observers' formula
    assert detection_probability((c,), [0.1]) == pytest.approx(-np.expm1(-0.2), rel=1e-15)
    # a sure sentry (p summing to 1) seen by both candidates for ever: caught for sure
    sure = (Observer([0, 0, 0], weight=0.4, group="s"), Observer([1, 0, 0], weight=0.6, group="s"))
    assert detection_probability(sure, [800.0, 800.0]) == 1.0
    seen = np.array([[True, False, False], [True, True, False], [False, False, True]])
    np.testing.assert_allclose(seen_probability((a, b, c), seen), [0.8, 0.5, 1.0])
    with pytest.raises(InvalidInputError, match="negative"):
        detection_probability((a,), [-1.0])
    with pytest.raises(InvalidInputError, match="seen"):
        seen_probability((a, b), np.zeros((3, 2), bool))
