"""Tangent planes, mirrored planes and soft offsets from boundary samples.

Thesis (5.39)-(5.49) and Algorithm 3.

Symbols (thesis -> code)
    grad f(x) = 2 P x + q                  (5.39)       ``g``
    grad f^T x_s (tangent plane offset)    (5.40)-(5.41)
    F_x, f_x sign fixed by x_c             (5.43)-(5.44) ``A``, ``b``
    F~ = F, f~ = f - delta                 (5.45)-(5.47) ``soft_rows``
    d = g^T x_c, eps = g^T x_s - d;  F_m = -F, f_m = -(f - 2 eps)   (5.48)-(5.49)  ``mirror``
    Algorithm 3: every sample but the last ring (the equator) is mirrored, so there are
    2 * numPoints - (nopts - 1) planes.

Departures from the thesis
    Rows are scaled to unit normals, so b and delta are metres (the thesis keeps the raw
    gradient, so its delta is in units of f). (5.49) as printed, -(f - 2 eps), is the
    mirror only after the sign fix of (5.43) has made eps <= 0; we write the mirror as the
    tangent plane at the antipodal sample 2 x_c - x_s, which is what (5.48)-(5.49) describe.
"""

from __future__ import annotations

import numpy as np

from guidance.corridor.result import Ellipsoid


def tangent_plane(e: Ellipsoid, x_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(5.39)-(5.44) for samples x_s (K, 3): unit rows A (K, 3), b (K,) with A x_c < b."""
    x_s = np.atleast_2d(x_s)
    g = 2.0 * x_s @ e.P + e.q  # (5.39), P symmetric
    offset = np.einsum("ki,ki->k", g, x_s)  # (5.40)
    centre_side = g @ e.centre
    flip = centre_side > offset  # (5.43)-(5.44): x_c must satisfy the constraint
    g[flip], offset[flip] = -g[flip], -offset[flip]
    norm = np.linalg.norm(g, axis=1)
    return g / norm[:, None], offset / norm


def mirror(e: Ellipsoid, A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(5.48)-(5.49): each plane reflected through the centre (the parallel plane equally far)."""
    d = A @ e.centre
    eps = b - d  # distance from the centre (unit rows)
    return -A, -(b - 2.0 * eps)


def ellipsoid_planes(e: Ellipsoid, x_s: np.ndarray, n_phi: int) -> tuple[np.ndarray, np.ndarray]:
    """Algorithm 3: tangent planes at every sample and mirrors of all but the last ring."""
    A, b = tangent_plane(e, x_s)
    n_mirrored = len(x_s) - (n_phi - 1)
    Am, bm = mirror(e, A[:n_mirrored], b[:n_mirrored])
    return np.concatenate([A, Am]), np.concatenate([b, bm])


def soft_rows(A: np.ndarray, b: np.ndarray, delta: float) -> tuple[np.ndarray, np.ndarray]:
    """(5.46)-(5.47): the same rows moved inward by delta metres."""
    return A.copy(), b - delta
