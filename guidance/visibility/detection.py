"""The detection model: a hazard rate from line of sight, range and field of view.

Symbols (issue 14; the "glimpse" model of search theory)
    lambda(x)   detection rate at x, 1/s:
                    lambda(x) = lambda_0 sum_k w_k v_k(x) f(r_k) g(theta_k)
    lambda_0    base rate: 1/s for the cookie cutter, m^2/s for 1/(r^2 + c)
    w_k         the observer's weight: its importance, or (in a group) its probability p_k
    v_k(x)      line of sight in [0, 1] (visibility fields, field.py)
    r_k         |x - o_k|, m
    f(r)        range law: COOKIE_CUTTER 1; INVERSE_SQUARE 1 / (r^2 + c) (Gilles and
                Vladimirsky 2019 use c = 0.1 m^2); both 0 beyond the observer's range
    theta_k     angle between x - o_k and the observer's view direction
    g(theta)    1 inside the cone (theta <= half angle), 0 outside; with ``fov_edge`` > 0 a
                logistic of (half angle - theta) / fov_edge instead, smooth for an optimiser
    Lambda_k    int lambda_0 v_k f(r_k) g(theta_k) dt along a flight (observer k's own, w_k = 1)
    P           probability of detection along a flight (``detection_probability``)

A suspected observer (common.world: observers sharing a ``group``) stands at exactly one of its
candidate positions, k with probability p_k (sum_k p_k <= 1; absent otherwise). Observers not in
a group are there for certain; groups and ungrouped observers are independent. Then exactly

    P = 1 - exp(-sum_{j ungrouped} w_j Lambda_j) prod_G [1 - sum_{k in G} p_k (1 - exp(-Lambda_k))]

(a single group alone: P = sum_k p_k (1 - exp(-Lambda_k))). The rate above is the *expected*
rate, lambda = sum_k w_k lambda_k, and the planner and the MPC price its integral E[Lambda] =
sum_k w_k Lambda_k, because only that is additive over edges and stages (the exact P of a
mixture is not: it depends on each candidate's running Lambda_k, a search over K-vectors).
1 - exp(-E[Lambda]) is not the mixture's P: by concavity of 1 - exp(-x) it overstates it
(Jensen), and the metrics (exposure.py) report the exact P above, with E[Lambda] beside it.

"Seen by k" (for the exposure counts) is geometric and independent of lambda_0 and f's shape:
v_k >= ``SEEN`` and r_k within range and theta_k within the half angle.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum

import numpy as np

from common.world import Observer, check_groups
from guidance.errors import InvalidInputError
from guidance.validate import as_array

SEEN = 0.5  # v >= SEEN counts as in line of sight (the sweep's level set)


class RangeLaw(Enum):
    COOKIE_CUTTER = "cookie_cutter"
    INVERSE_SQUARE = "inverse_square"


@dataclass(frozen=True)
class DetectionModel:
    """lambda_0 (1/s, or m^2/s for INVERSE_SQUARE), the range law, c (m^2), fov_edge (rad)."""

    lambda_0: float = 1.0
    law: RangeLaw = RangeLaw.INVERSE_SQUARE
    c: float = 0.1
    fov_edge: float = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.law, RangeLaw):
            raise InvalidInputError(f"law: expected a RangeLaw, got {self.law!r}")
        for name, strict in (("lambda_0", True), ("c", True), ("fov_edge", False)):
            v = getattr(self, name)
            ok = isinstance(v, (int, float)) and np.isfinite(v) and (v > 0 if strict else v >= 0)
            if not ok:
                raise InvalidInputError(
                    f"{name}: must be a finite number {'>' if strict else '>='} 0, got {v!r}"
                )

    def range_factor(self, observer: Observer, r: np.ndarray) -> np.ndarray:
        """f(r) for distances r (m), zero beyond the observer's range."""
        r = np.asarray(r, float)
        f = np.ones_like(r) if self.law is RangeLaw.COOKIE_CUTTER else 1.0 / (r * r + self.c)
        if observer.range is not None:
            f = np.where(r <= observer.range, f, 0.0)
        return f

    def fov_factor(self, observer: Observer, p: np.ndarray) -> np.ndarray:
        """g(theta) at points p (N, 3); 1 everywhere for an observer without a cone."""
        if observer.fov_direction is None:
            return np.ones(len(p))
        theta = view_angle(observer, p)
        if self.fov_edge == 0.0:
            return (theta <= observer.fov_half_angle).astype(float)
        z = np.clip((observer.fov_half_angle - theta) / self.fov_edge, -60.0, 60.0)
        return 1.0 / (1.0 + np.exp(-z))

    def hazards(self, observers: Sequence[Observer], p, v) -> np.ndarray:
        """Per observer and point (K, N), 1/s, unweighted: lambda_0 v_k f(r_k) g(theta_k).
        p (N, 3) NED m; v (K, N) line of sight in [0, 1]."""
        p, v = _points_and_visibility(observers, p, v)
        out = np.empty_like(v)
        for k, ob in enumerate(observers):
            r = np.linalg.norm(p - ob.position, axis=1)
            out[k] = self.lambda_0 * v[k] * self.range_factor(ob, r) * self.fov_factor(ob, p)
        return out

    def rates(self, observers: Sequence[Observer], p, v) -> np.ndarray:
        """Per observer and point (K, N), 1/s: w_k times ``hazards``."""
        h = self.hazards(observers, p, v)  # validates the observers first
        return weights(observers)[:, None] * h

    def rate(self, observers: Sequence[Observer], p, v) -> np.ndarray:
        """lambda(x) at points p (N,), 1/s: the sum of ``rates`` over observers."""
        return self.rates(observers, p, v).sum(0)


def weights(observers: Sequence[Observer]) -> np.ndarray:
    """w_k (K,): importances, or a suspected observer's probabilities."""
    return np.array([ob.weight for ob in observers], float)


def detection_probability(observers: Sequence[Observer], integrated) -> float:
    """P of a flight (the module doc) from each observer's own Lambda_k (K,) (``hazards``
    integrated over the flight, w_k = 1)."""
    lam = as_array("integrated", integrated, (len(observers),))
    if np.any(lam < 0):
        raise InvalidInputError("integrated: an integrated rate cannot be negative")
    # + 0.0: never seen gives -expm1(0) = -0.0, which prints as '-0.000'
    return float(-np.expm1(_log_miss(observers, lambda k: np.exp(-lam[k])))) + 0.0


def seen_probability(observers: Sequence[Observer], seen) -> np.ndarray:
    """(N,) probability that an observer actually there sees point n, from ``seen_by`` (K, N):
    1 if an ungrouped one sees it, else 1 - prod_G (1 - sum of the seeing candidates' p_k)."""
    seen = np.asarray(seen, bool)
    if seen.ndim != 2 or len(seen) != len(observers):
        raise InvalidInputError(f"seen: expected ({len(observers)}, N), got {seen.shape}")
    miss = _log_miss(observers, lambda k: ~seen[k])
    return -np.expm1(np.broadcast_to(miss, seen.shape[1:]))


def _log_miss(observers, miss_k) -> np.ndarray | float:
    """log P(missed by every observer there), from miss_k(k), observer k's miss probability at
    w_k = 1: w_j log miss_j per ungrouped j (exp(-Lambda)^w = exp(-w Lambda); 0^w = 0), plus
    log(1 - sum_k p_k (1 - miss_k)) per group."""
    check_groups(((ob.group, ob.weight) for ob in observers), "observers")
    out: np.ndarray | float = 0.0
    groups: dict[str, np.ndarray | float] = {}
    with np.errstate(divide="ignore"):
        for k, ob in enumerate(observers):
            if ob.group is None:
                out = out + np.log(miss_k(k)) * ob.weight
            else:
                groups[ob.group] = groups.get(ob.group, 0.0) + ob.weight * (1.0 - miss_k(k))
        for caught in groups.values():
            out = out + np.log(np.maximum(1.0 - caught, 0.0))
    return out


def view_angle(observer: Observer, p: np.ndarray) -> np.ndarray:
    """theta (rad) between p - o and the view direction; 0 at the observer itself."""
    d = np.atleast_2d(p) - observer.position
    n = np.linalg.norm(d, axis=1)
    cos = np.divide(d @ observer.fov_direction, n, out=np.ones(len(d)), where=n > 0)
    return np.arccos(np.clip(cos, -1.0, 1.0))


def seen_by(observers: Sequence[Observer], p, v) -> np.ndarray:
    """(K, N) bool: point n is in observer k's line of sight, range and cone."""
    p, v = _points_and_visibility(observers, p, v)
    out = v >= SEEN
    for k, ob in enumerate(observers):
        if ob.range is not None:
            out[k] &= np.linalg.norm(p - ob.position, axis=1) <= ob.range
        if ob.fov_direction is not None:
            out[k] &= view_angle(ob, p) <= ob.fov_half_angle
    return out


def _points_and_visibility(observers, p, v) -> tuple[np.ndarray, np.ndarray]:
    for ob in observers:
        if not isinstance(ob, Observer):
            raise InvalidInputError(f"observers: expected Observer instances, got {ob!r}")
    p = as_array("p", p, (None, 3))
    v = as_array("v", v, (len(observers), len(p)))
    if np.any(v < 0) or np.any(v > 1):
        raise InvalidInputError("v: line-of-sight values must lie in [0, 1]")
    return p, v
