"""The edge cost of the cover-seeking planner: (6.3) with a sound, non-negative cover term.

Symbols (thesis -> code)
    J_q                 smoothness, int |u|^2 dt (6.8)                       ``j_q``
    rho_T, T            time weight and duration (6.3)                      ``rho_t``
    rho_c, J_c          cover weight and the potential integral (6.9)       ``rho_c``
    U(s), F(d)          potential (6.10)-(6.11): F = F_max (1 - d/d_thr)^k   ``potential``
    d_thr, k, F_max     range, exponent, peak of F                          ``d_thr, k, f_max``
    I, dt               samples per primitive and their spacing (6.12)
    w_seen, lambda      exposure weight and the observers' detection rate (1/s,
                        guidance.visibility; issue 14, not in the thesis)   ``w_seen``

Derivation of the searched cost. MPL (and (6.3) as printed) adds rho_c J_c, which *penalises*
nearness. Section 6.3 negates it to reward cover, giving the tactical objective

    J_tac = J_q + rho_T T - rho_c int_0^T F(d(p(t))) dt .                              (a)

An edge of (a) can be negative, and A* with negative edges is neither optimal nor sure to
stop. Since F_max is a constant, add and subtract rho_c F_max T:

    J_tac = J_q + (rho_T - rho_c F_max) T + rho_c int_0^T (F_max - F(d)) dt .          (b)

(b) equals (a) for every trajectory, so both have the same minimiser, and every term of (b)
is >= 0 when rho_T' = rho_T - rho_c F_max >= 0 (F <= F_max). ``CoverCost`` validates that:
with rho_T' < 0 the search would be paid for every second spent near cover and could loiter
forever. Collisions stay forbidden by the hard clearance check, not by the cost.

Departures. (6.9)/(6.12) integrate U over arc length (|v| dt) while the time term of (6.3) is
over time; the two can only be traded exactly when both are over time, so the cover term
here is the time integral int F dt (a reward per second in cover, which is what "stay in
cover" means; the arc-length form would reward crawling fast past a wall as much as
hovering at it). The integral is sampled as (6.12) with I points at dt = tau / (I - 1), with
trapezoid weights (ends halved) so the weights sum to tau exactly and (b) = (a) holds sample
for sample. F is applied to a distance field value d.

Cover from a wall's sides (issue 14; a departure from (6.11)). The thesis's d is the 3D distance
to the nearest obstacle, so flying over a wall's top earns as much cover as flying beside it:
a reward strong enough to hug a wall 1.3 m away then planned the L-wall cage's hidden goal over
the wall. With ``sides_only`` (the default) F of (6.11) reads d_s, the distance to obstacles in
the vehicle's own altitude slice (guidance/planner/cover_field.py): a point above an obstacle's
top gets no cover from it. Collisions still use the 3D field. d_s >= d everywhere, so
F(d_s) <= F(d): every lower bound of (b) built on d (the heuristic) still bounds it.

Low tops (issue 14, held-out scenes). "In cover" as the study counts it is 3D nearness within 1 m,
and a box top just below the vehicle is that; d_s gives it nothing, so on clutter floors the
cover plan could earn less of it than the shortest path. With ``top_band`` h_b > 0, F of (6.11)
reads d_b: the nearest obstacle of the vehicle's slice or of the slices up to h_b below it, 3D
(cover_field.py). d_s >= d_b >= d: the heuristic's bound holds as above. The shape of F is the
thesis's (6.11) throughout; k < 1 makes it flat near the wall and steep at d_thr (the "held"
level set: k 0.3, d_thr 1-1.3 m, the reward within about the 1 m where cover is counted).

Exposure (issue 14). Hiding from observers adds w_seen int_0^T lambda(p(t)) dt, the expected
number of detections (P(detect) = 1 - exp(-that integral)), sampled at the same I points with
the same weights and clipped at 0:

    J = J_q + rho_T' T + rho_c int (F_max - F(d)) dt + w_seen int max(lambda, 0) dt .    (c)

The term is >= 0, so every lower bound of (b) (the heuristic) still bounds (c): A* stays
optimal. w_seen = 0 (the default) is (b) exactly, bit for bit. rho_c = 0 with w_seen > 0 is
"sight" cover alone; both > 0 keeps the wall-proximity reward too.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from enum import Enum

import numpy as np

from guidance.errors import InvalidInputError
from guidance.validate import check_fields

SHORTEST_RHO_T = 10.0  # the baseline's time weight (CoverCost.baseline)


@dataclass(frozen=True)
class CoverCost:
    """Weights of (6.3) and the potential (6.11). rho_c = 0 is the shortest-time baseline.

    rho_t   weight on time, per s (MPL's default w = 10; here rho_T' = rho_t - rho_c f_max = 1)
    rho_c   weight on cover (per s of F)
    f_max   F_max, peak of the potential (dimensionless)
    d_thr   m, distance beyond which F = 0
    k       exponent of (6.11), > 0
    w_seen  weight on exposure, per expected detection (int lambda dt), >= 0
    sides_only  True: F of (6.11) reads the distance to obstacles in the vehicle's own altitude
            slice (cover_field.py: a wall covers its sides, not its top); False: the thesis's
            3D distance field d
    top_band    m (sides_only): an obstacle's top up to this far below the vehicle covers it
            too, by the 3D distance to it (cover_field.py, D_b); 0: sides only
    """

    # defaults: the cover study's choice on training scenes, refined round its array's row
    # (docs/decisions.md, "Demo scene 2 under 1.3x"; before: 12.25, 9, 1.25, 1.4, "Cover from a
    # wall's sides"); MPL's and the thesis's were 10, 9, 1, 2
    rho_t: float = 13.75
    rho_c: float = 9.0
    f_max: float = 1.25
    d_thr: float = 1.6
    k: float = 1.0
    w_seen: float = 0.0
    sides_only: bool = True
    top_band: float = 0.0

    def __post_init__(self) -> None:
        # weights of (6.3) >= 0; the potential (6.11) needs F_max, d_thr, k > 0
        check_fields(
            self, non_negative=("rho_t", "rho_c", "w_seen", "top_band"),
            positive=("f_max", "d_thr", "k"),
        )
        if not isinstance(self.sides_only, bool):
            raise InvalidInputError(f"sides_only: expected True or False, got {self.sides_only!r}")
        if self.rho_time < -1e-12:
            raise InvalidInputError(
                f"rho_t: must be >= rho_c * f_max = {self.rho_c * self.f_max:g} "
                f"(got {self.rho_t:g}): the cover reward is searched as a non-negative "
                "'far from cover' cost with time weight rho_t - rho_c * f_max, and a negative "
                "time weight would pay the planner to loiter "
                "(negative edge costs: A* neither optimal nor sure to stop)"
            )

    @property
    def rho_time(self) -> float:
        """rho_T' = rho_T - rho_c F_max, the time weight of the searched form (b)."""
        return self.rho_t - self.rho_c * self.f_max

    def potential(self, d) -> np.ndarray:
        """F(d) of (6.10)-(6.11), zero beyond d_thr and clipped to F_max below d = 0."""
        d = np.asarray(d, float)
        x = np.clip(1.0 - d / self.d_thr, 0.0, 1.0)
        return self.f_max * x**self.k

    def far_rate_floor(self, d_min: float) -> float:
        """Lower bound of rho_T' + rho_c (F_max - F(d)) over d >= d_min (cost per second).

        Every collision-free sample has d > d_min (the clearance threshold), so this bounds the
        searched cost per second from below: the heuristic's rate.
        """
        return self.rho_time + self.rho_c * (self.f_max - float(self.potential(d_min)))

    def baseline(self) -> CoverCost:
        """The shortest-time baseline: no cover (rho_c = 0, w_seen = 0) at the thesis's time
        weight (SHORTEST_RHO_T, MPL's w = 10), whatever these weights' rho_t. The cover
        weights' rho_t is fitted with rho_c (the study); a baseline that moved with it would not
        be a fixed reference (at 13.75 the behind goal's shortest path climbs by the wall)."""
        return CoverCost(rho_t=SHORTEST_RHO_T, rho_c=0.0, f_max=self.f_max, d_thr=self.d_thr,
                         k=self.k, sides_only=self.sides_only, top_band=self.top_band)


class CoverMode(Enum):
    """What "cover" means to a plan (``tacguide plan --cover``)."""

    WALL = "wall"  # near walls: the thesis's distance-field reward (rho_c)
    SIGHT = "sight"  # out of the observers' sight: the exposure term (w_seen) alone
    BOTH = "both"
    NONE = "none"  # the shortest-time baseline


W_SEEN = 30.0  # per expected detection: docs/decisions.md "Exposure in the planner", "W_SEEN 30"
# Sight cover's own time weight: the one W_SEEN was weighed against (the suspected scene's hedge
# holds at 13.75, not at 15: docs/decisions.md "Demo scene 2 under 1.3x"). The wall weights'
# rho_t is fitted with rho_c (the study) and need not be it; exposure traded against time must.
SIGHT_RHO_T = 13.75


def cover_cost(mode: CoverMode, w_seen: float | None = None,
               base: CoverCost | None = None) -> CoverCost:
    """The ``CoverCost`` of a cover mode: ``base`` (default weights) with rho_c and w_seen kept
    or zeroed as the mode says; ``w_seen`` None: the base's own when it has one, else W_SEEN.

    SIGHT plans at SIGHT_RHO_T whatever the base's rho_t, and BOTH prices exposure at
    w_seen rho_t / SIGHT_RHO_T: an expected detection weighs as many seconds of flight in every
    mode (w_seen / rho_t, the trade W_SEEN was tuned as), while the wall weights keep their own
    scale (the study's; at the default scale both are the base's as they were)."""
    if not isinstance(mode, CoverMode):
        raise InvalidInputError(f"mode: expected a CoverMode, got {mode!r}")
    base = base or CoverCost()
    if w_seen is None:
        w_seen = base.w_seen if base.w_seen > 0 else W_SEEN
    if mode is CoverMode.NONE:
        return base.baseline()
    if mode is CoverMode.SIGHT:
        return replace(base, rho_c=0.0, rho_t=SIGHT_RHO_T, w_seen=w_seen)
    if mode is CoverMode.BOTH:
        return replace(base, w_seen=w_seen * base.rho_t / SIGHT_RHO_T)
    return replace(base, w_seen=0.0)
