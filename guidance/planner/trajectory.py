"""The planner's output: a time-parameterised piecewise-polynomial trajectory Phi (section 6.3).

Segment n holds a constant jerk j_n (zero for ACC primitives) for dt_n from (p_n, v_n, a_n):
    p(t) = p_n + v_n s + a_n s^2/2 + j_n s^3/6,   s = t - t_n in [0, dt_n]
Sampling is exact (no integration). Cost terms (6.3) are carried beside it:
    j_q   int |u|^2 dt (6.8)          time  T (s)
    j_c   int F(d) dt (6.9)-(6.12), time form (cost.py), the cover the plan earns
    j_far int (F_max - F(d)) dt = F_max T - j_c, the searched non-negative form
    j_seen int lambda dt, the expected detections the exposure cost (cost.py (c)) sampled
           (0 when the cost has no exposure term)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from guidance.errors import InvalidInputError


@dataclass(frozen=True)
class Segment:
    """One primitive: start state (NED m, m/s, m/s^2), held jerk (m/s^3), duration (s)."""

    t0: float
    dt: float
    p0: np.ndarray
    v0: np.ndarray
    a0: np.ndarray
    j: np.ndarray


@dataclass(frozen=True)
class CostTerms:
    """The terms of (6.3) for a whole plan; ``total`` is the searched (non-negative) cost."""

    j_q: float
    time: float
    j_c: float
    j_far: float
    total: float
    tactical: float  # J_q + rho_T T - rho_c J_c (+ w_seen j_seen), the negated form; = ``total``
    j_seen: float = 0.0


@dataclass(frozen=True)
class Trajectory:
    segments: tuple[Segment, ...]

    def __post_init__(self) -> None:
        if not self.segments:
            raise InvalidInputError("segments: a trajectory needs at least one segment")

    @property
    def duration(self) -> float:
        last = self.segments[-1]
        return last.t0 + last.dt

    @property
    def start(self) -> np.ndarray:
        return self.segments[0].p0

    @property
    def end(self) -> np.ndarray:
        return self.sample(np.array([self.duration]))[0][0]

    def sample(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity, acceleration (K, 3) at times t (K,), clamped to [0, duration]."""
        t = np.clip(np.atleast_1d(np.asarray(t, float)), 0.0, self.duration)
        starts = np.array([s.t0 for s in self.segments])
        n = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(self.segments) - 1)
        P0 = np.array([s.p0 for s in self.segments])[n]
        V0 = np.array([s.v0 for s in self.segments])[n]
        A0 = np.array([s.a0 for s in self.segments])[n]
        J = np.array([s.j for s in self.segments])[n]
        s = (t - starts[n])[:, None]
        p = P0 + V0 * s + A0 * s**2 / 2 + J * s**3 / 6
        v = V0 + A0 * s + J * s**2 / 2
        a = A0 + J * s
        return p, v, a

    def times(self, dt: float = 0.05) -> np.ndarray:
        """Uniform times 0, dt, ..., duration (the last one included)."""
        n = int(np.ceil(self.duration / dt - 1e-9))
        return np.minimum(np.arange(n + 1) * dt, self.duration)

    def knots(self) -> np.ndarray:
        """Segment end points (N + 1, 3): where the search nodes were."""
        return np.array([s.p0 for s in self.segments] + [self.end])


def cover_time(traj: Trajectory, distance_at, within: float = 1.0, dt: float = 0.01):
    """Seconds (and fraction of the duration) the plan spends within ``within`` m of an obstacle.

    ``distance_at`` maps points (K, 3) to metres to the nearest obstacle (ObstacleMap.distance_at).
    """
    t = traj.times(dt)
    if len(t) < 2:
        return 0.0, 0.0
    mid = (t[1:] + t[:-1]) / 2.0  # midpoint rule over the sample intervals
    p, _, _ = traj.sample(mid)
    near = np.asarray(distance_at(p)) <= within
    seconds = float(np.sum(np.diff(t) * near))
    return seconds, seconds / traj.duration
