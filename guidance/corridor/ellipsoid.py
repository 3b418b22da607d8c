"""The ellipsoid of a quadratic discrimination: centre, scale and boundary samples.

Thesis section 5.2.2 and Algorithm 2.

Symbols (thesis -> code)
    f(x) = x^T P x + q^T x + r   (5.3)           ``P``, ``q``, ``r``
    x_c = -1/2 P^-1 q            (5.29)          ``centre``
    k = c = -r + 1/4 q^T P^-1 q  (5.30)-(5.32)   ``k``; k <= 0: no ellipsoid (Algorithm 2 aborts)
    (x - x_c)^T (P/k) (x - x_c) = 1   (5.33)
    x = (sqrt(P/k))^-1 [cos t cos p, cos t sin p, sin t] + x_c   (5.36)-(5.38)  ``sample_boundary``
    nangles, nopts               Algorithm 2     ``n_theta``, ``n_phi``

Departures from the thesis
    Algorithm 2 tests "c <= 0" after naming the value k; they are the same number (5.32).
    We also refuse an indefinite P (the SDP keeps P >= eps I, but a caller may not).
"""

from __future__ import annotations

import numpy as np

from guidance.corridor.result import Ellipsoid, Failure, FailureReason


def ellipsoid_from_quadratic(P: np.ndarray, q: np.ndarray, r: float) -> Ellipsoid | Failure:
    """(5.29)-(5.32): centre and k of f; a ``Failure`` when f <= 0 is not an ellipsoid."""
    P = 0.5 * (np.asarray(P, float) + np.asarray(P, float).T)
    q = np.asarray(q, float)
    eig = np.linalg.eigvalsh(P)
    if not np.all(np.isfinite(P)) or not np.all(np.isfinite(q)) or not np.isfinite(r):
        return Failure(FailureReason.NOT_AN_ELLIPSOID, "the quadratic has non-finite coefficients")
    if eig[0] <= 0.0:
        return Failure(
            FailureReason.NOT_AN_ELLIPSOID, f"P is not positive definite (eigenvalue {eig[0]:.3g})"
        )
    Pinv_q = np.linalg.solve(P, q)
    centre = -0.5 * Pinv_q  # (5.29)
    k = -float(r) + 0.25 * float(q @ Pinv_q)  # (5.31)
    if k <= 0.0:
        return Failure(
            FailureReason.NOT_AN_ELLIPSOID,
            f"k = {k:.3g} <= 0 (5.31): the vehicle points are not separated from an obstacle point",
        )
    return Ellipsoid(P=P, q=q, r=float(r), centre=centre, k=k)


def root_shape_inverse(e: Ellipsoid) -> np.ndarray:
    """(sqrt(P/k))^-1 of (5.38), via the symmetric eigendecomposition."""
    w, V = np.linalg.eigh(e.shape)
    return (V / np.sqrt(w)) @ V.T


def sample_angles(n_theta: int, n_phi: int) -> tuple[np.ndarray, np.ndarray]:
    """Algorithm 2's angles: the pole theta = -pi/2 once, then rings i = 1..n_theta-1 up to the
    equator theta = 0, each at phi_j = 2 pi j / (n_phi - 1), j = 0..n_phi-2 (the last phi equals
    the first). Returns theta, phi of 1 + (n_theta - 1)(n_phi - 1) samples, ring by ring."""
    if n_theta < 2 or n_phi < 3:
        raise ValueError("n_theta must be >= 2 and n_phi >= 3")
    thetas = np.linspace(-0.5 * np.pi, 0.0, n_theta)
    phis = 2.0 * np.pi * np.arange(n_phi - 1) / (n_phi - 1)
    theta = np.concatenate([[thetas[0]], np.repeat(thetas[1:], n_phi - 1)])
    phi = np.concatenate([[0.0], np.tile(phis, n_theta - 1)])
    return theta, phi


def sample_boundary(e: Ellipsoid, n_theta: int, n_phi: int) -> np.ndarray:
    """(5.38) at Algorithm 2's angles: points (1 + (n_theta-1)(n_phi-1), 3) on the boundary."""
    theta, phi = sample_angles(n_theta, n_phi)
    unit = np.stack(
        [np.cos(theta) * np.cos(phi), np.cos(theta) * np.sin(phi), np.sin(theta)], axis=1
    )
    return unit @ root_shape_inverse(e).T + e.centre
