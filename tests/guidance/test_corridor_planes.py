"""Centre, scale, samples, tangent and mirrored planes against a hand-worked ellipsoid.

The ellipsoid (x - c)^T diag(1/a^2) (x - c) = 1 written as f = x^T P x + q^T x + r with
P = s diag(1/a^2), q = -2 P c, r = c^T P c - s (any scale s > 0): (5.29) gives c, (5.31)
gives k = s, and the tangent plane at the sample of angles (theta, phi), the point
c + (a1 cos t cos p, a2 cos t sin p, a3 sin t), is n . (x - c) <= 1 with
n = (cos t cos p / a1, cos t sin p / a2, sin t / a3).
"""

import numpy as np
import pytest

from guidance.corridor.ellipsoid import ellipsoid_from_quadratic, sample_angles, sample_boundary
from guidance.corridor.planes import ellipsoid_planes, mirror, soft_rows, tangent_plane
from guidance.corridor.result import Ellipsoid, Failure, FailureReason

AXES = np.array([2.0, 1.0, 0.5])
CENTRE = np.array([1.0, -2.0, -1.5])
SCALE = 3.0


def _hand_ellipsoid() -> Ellipsoid:
    P = SCALE * np.diag(1.0 / AXES**2)
    q = -2.0 * P @ CENTRE
    r = float(CENTRE @ P @ CENTRE - SCALE)
    e = ellipsoid_from_quadratic(P, q, r)
    assert isinstance(e, Ellipsoid)
    return e


def test_centre_and_scale_match_the_hand_values():
    e = _hand_ellipsoid()
    np.testing.assert_allclose(e.centre, CENTRE, atol=1e-12)  # (5.29)
    assert e.k == pytest.approx(SCALE, rel=1e-12)  # (5.31)-(5.32)
    np.testing.assert_allclose(np.sort(e.semi_axes), np.sort(AXES), rtol=1e-12)


def test_samples_lie_on_the_boundary_at_algorithm_2_angles():
    e = _hand_ellipsoid()
    n_theta, n_phi = 4, 7
    x = sample_boundary(e, n_theta, n_phi)
    assert len(x) == 1 + (n_theta - 1) * (n_phi - 1)
    np.testing.assert_allclose(e.f(x), 0.0, atol=1e-10)  # on (5.23)
    theta, phi = sample_angles(n_theta, n_phi)
    expected = CENTRE + AXES * np.stack(
        [np.cos(theta) * np.cos(phi), np.cos(theta) * np.sin(phi), np.sin(theta)], axis=1
    )
    np.testing.assert_allclose(x, expected, atol=1e-12)  # (5.38) for a diagonal P
    assert theta.min() == pytest.approx(-np.pi / 2) and theta.max() == pytest.approx(0.0)
    assert len(np.unique(np.round(x, 9), axis=0)) == len(x)  # no duplicate samples


def test_tangent_planes_are_the_closed_form_ones():
    e = _hand_ellipsoid()
    x = sample_boundary(e, 3, 5)
    A, b = tangent_plane(e, x)
    theta, phi = sample_angles(3, 5)
    n = np.stack(
        [
            np.cos(theta) * np.cos(phi) / AXES[0],
            np.cos(theta) * np.sin(phi) / AXES[1],
            np.sin(theta) / AXES[2],
        ],
        axis=1,
    )
    n_unit = n / np.linalg.norm(n, axis=1, keepdims=True)
    np.testing.assert_allclose(A, n_unit, atol=1e-12)
    np.testing.assert_allclose(b, n_unit @ CENTRE + 1.0 / np.linalg.norm(n, axis=1), atol=1e-12)
    # The pole theta = -pi/2 is the bottom of the third axis: -x3 <= a3 - c3.
    np.testing.assert_allclose(A[0], [0, 0, -1], atol=1e-12)
    assert b[0] == pytest.approx(AXES[2] - CENTRE[2])
    # The ellipsoid lies inside every plane, touching it only at its sample.
    dense = sample_boundary(e, 40, 80)
    assert np.all(dense @ A.T <= b + 1e-12)
    np.testing.assert_allclose(np.einsum("ki,ki->k", A, x), b, atol=1e-12)


def test_mirrors_are_the_antipodal_tangent_planes_and_algorithm_3_counts():
    e = _hand_ellipsoid()
    n_theta, n_phi = 3, 5
    x = sample_boundary(e, n_theta, n_phi)
    A, b = tangent_plane(e, x)
    Am, bm = mirror(e, A, b)
    At, bt = tangent_plane(e, 2.0 * CENTRE - x)  # the tangent planes at the antipodes
    np.testing.assert_allclose(Am, At, atol=1e-12)
    np.testing.assert_allclose(bm, bt, atol=1e-12)
    # Equidistant from the centre (5.48)-(5.49).
    np.testing.assert_allclose(b - A @ CENTRE, bm - Am @ CENTRE, atol=1e-12)
    A_all, _ = ellipsoid_planes(e, x, n_phi)
    assert len(A_all) == 2 * len(x) - (n_phi - 1) == 14  # Fsize of Algorithm 3
    # The mirror of the pole is the top: x3 <= c3 + a3.
    np.testing.assert_allclose(Am[0], [0, 0, 1], atol=1e-12)
    assert bm[0] == pytest.approx(CENTRE[2] + AXES[2])


def test_soft_rows_move_in_by_delta_metres():
    e = _hand_ellipsoid()
    A, b = tangent_plane(e, sample_boundary(e, 3, 5))
    As, bs = soft_rows(A, b, 0.2)
    np.testing.assert_array_equal(As, A)
    np.testing.assert_allclose(b - bs, 0.2)  # (5.47) with unit rows: a distance


def test_not_an_ellipsoid_is_a_typed_failure():
    # f = |x|^2 + 1 > 0 everywhere: k = -1 <= 0, the abort of Algorithm 2.
    out = ellipsoid_from_quadratic(np.eye(3), np.zeros(3), 1.0)
    assert isinstance(out, Failure) and out.code is FailureReason.NOT_AN_ELLIPSOID
    out = ellipsoid_from_quadratic(np.diag([1.0, -1.0, 1.0]), np.zeros(3), -1.0)
    assert isinstance(out, Failure) and "positive definite" in out.text
