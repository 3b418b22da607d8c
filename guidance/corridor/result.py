"""Typed results of the corridor generator: a region (hard and soft half-spaces) or a failure.

Failures are values: ``generate_region`` never raises for bad data it is given at run time
(an empty cloud, an obstacle point inside the vehicle, a solver failure, NaN points);
it returns ``RegionResult(ok=False, reason=Failure(...))`` and the caller keeps its last
good region (``RegionKeeper``). Wrong shapes or unknown options are programming errors and
raise ``guidance.errors.InvalidInputError``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

import numpy as np


class Method(Enum):
    """How the region is made: thesis chapter 5 (SDP ellipsoid + planes) or plane-only greedy."""

    SDP = "sdp"
    GREEDY = "greedy"


class FailureReason(Enum):
    INVALID_INPUT = "invalid_input"  # non-finite obstacle points or position
    EMPTY_CLOUD = "empty_cloud"  # no obstacle point near enough to matter: A, b = the local box
    # a point within the vehicle radius (5.3): a collision or a false positive
    OBSTACLE_IN_VEHICLE = "obstacle_in_vehicle"
    OUTSIDE_BOUNDS = (
        "outside_bounds"  # the position is not inside the flight volume shrunk by the radius
    )
    SOLVER_FAILED = "solver_failed"  # Clarabel and the SCS fallback both failed
    NOT_AN_ELLIPSOID = "not_an_ellipsoid"  # k <= 0 in (5.31) (Algorithm 2's abort)


@dataclass(frozen=True)
class Failure:
    code: FailureReason
    text: str

    def __str__(self) -> str:
        return f"{self.code.value}: {self.text}"


@dataclass(frozen=True)
class Ellipsoid:
    """{x : (x - centre)^T shape (x - centre) <= 1}, NED metres; shape = P / k of (5.33).

    P, q, r are the quadratic f(x) = x^T P x + q^T x + r of (5.3), in NED metres.
    """

    P: np.ndarray
    q: np.ndarray
    r: float
    centre: np.ndarray
    k: float

    @property
    def shape(self) -> np.ndarray:
        return self.P / self.k

    @property
    def semi_axes(self) -> np.ndarray:
        """Semi-axis lengths, metres, ascending."""
        return 1.0 / np.sqrt(np.linalg.eigvalsh(self.shape)[::-1])

    def f(self, x: np.ndarray) -> np.ndarray:
        """(5.3) at points x (K, 3): < 0 inside, 0 on the boundary (5.23), > 0 outside."""
        x = np.atleast_2d(x)
        return np.einsum("ki,ij,kj->k", x, self.P, x) + x @ self.q + self.r


@dataclass
class RegionResult:
    """A convex region for the vehicle's centre: ``A p <= b`` (unit rows, NED metres).

    Every obstacle point inflated by the vehicle radius lies outside the region (some row
    has a_i . y - b_i >= radius), and the position is strictly inside. ``A_soft p <= b_soft``
    are the soft rows (5.45)-(5.47): the obstacle rows moved inward by ``delta``, and the
    box faces cut by the flight volume's bounds; the local box's own faces have no soft
    partner (the box is not an obstacle). The first 6 hard rows are always the box's.
    ``timing`` holds seconds per phase (profiling only; it never changes the region).
    """

    ok: bool
    method: Method
    A: np.ndarray
    b: np.ndarray
    A_soft: np.ndarray
    b_soft: np.ndarray
    position: np.ndarray
    box_half: float
    vehicle_radius: float
    ellipsoid: Ellipsoid | None = None
    reason: Failure | None = None
    timing: dict[str, float] = field(default_factory=dict)
    n_points: int = 0  # obstacle points in the local crop
    n_cuts: int = 0  # SDP re-solves with violated points added (0: the first solve separated all)
    n_repair: int = 0  # separating planes added because a point was inside

    @property
    def n_planes(self) -> int:
        return len(self.b)

    def contains(self, p: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Per point p (K, 3): inside the hard region shrunk by ``margin`` metres."""
        p = np.atleast_2d(p)
        return np.all(p @ self.A.T <= self.b - margin, axis=1)
