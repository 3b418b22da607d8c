"""Position and velocity from pose fixes (motion capture), sans-I/O.

A motion-capture stream gives poses only; the stack needs velocity too (its feedback is
position and velocity, guidance.stack.Feedback). Per NED axis, a constant-acceleration Kalman
filter (white jerk of spectral density q):

    state [p, v, a]; over dt: F = [[1, dt, dt^2/2], [0, 1, dt], [0, 0, 1]],
    Q = q [[dt^5/20, dt^4/8, dt^3/6], [dt^4/8, dt^3/3, dt^2/2], [dt^3/6, dt^2/2, dt]];
    fix p with variance r = sigma^2.

Constant velocity was tried first: on a 1.5 m circle at 1.8 m/s, 100 Hz fixes with 0.5-2 mm
noise, its velocity lagged the turn (median error 0.06-0.29 m/s over its useful q); constant
acceleration follows it (0.026 / 0.055 m/s at q = 20, tests/guidance/test_estimation.py).

Fixes are stamped with their capture time (shared/reference/px4-mavlink.md: "stamp with the
capture time, not the arrival time"), so latency and jitter do not bend the velocity. The
attitude is the latest fix's (the stack takes its own attitude prediction anyway). Each fix is
a typed outcome, never an exception for ordinary faults: OUT_OF_ORDER (not newer than the last
accepted: a replay, a duplicate, a reordered datagram), OUTLIER (an innovation beyond
``gate_sigma`` standard deviations: a swapped marker, a glitch; after ``reset_after`` in a row
the filter restarts at the fix, since the vehicle may really be there), INVALID (non-finite).
``estimate`` says how old the newest fix is; beyond ``stale_after`` it is STALE and a caller
should stop trusting it.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np

from guidance.validate import check_fields


class FixOutcome(Enum):
    ACCEPTED = "accepted"
    FIRST = "first"  # the filter started (or restarted) at this fix
    OUT_OF_ORDER = "out_of_order"
    OUTLIER = "outlier"
    INVALID = "invalid"


@dataclass(frozen=True)
class EstimatorSettings:
    """pos_noise_m: the fixes' standard deviation per axis; jerk_density: q above,
    (m/s^3)^2 per Hz, how sharply the vehicle may change its acceleration between fixes;
    gate_sigma, reset_after, stale_after (s): see the module docstring; initial_vel_std m/s and
    initial_acc_std m/s^2 for a (re)started filter."""

    pos_noise_m: float = 0.002
    jerk_density: float = 20.0
    gate_sigma: float = 8.0
    reset_after: int = 5
    stale_after: float = 0.2
    initial_vel_std: float = 3.0
    initial_acc_std: float = 10.0

    def __post_init__(self) -> None:
        check_fields(self, positive=("pos_noise_m", "jerk_density", "gate_sigma", "stale_after",
                                     "initial_vel_std", "initial_acc_std"),
                     integers={"reset_after": 1})


@dataclass(frozen=True)
class PoseEstimate:
    """The filtered state at ``time`` (the newest accepted fix's capture time): pos_ned m,
    vel_ned m/s, acc_ned m/s^2, q_wxyz (that fix's attitude), pos_std / vel_std per axis; age
    s since it (at the ``now`` asked for); stale: age beyond stale_after."""

    time: float
    pos_ned: np.ndarray
    vel_ned: np.ndarray
    acc_ned: np.ndarray
    q_wxyz: np.ndarray
    pos_std: np.ndarray
    vel_std: np.ndarray
    age: float
    stale: bool


class PoseEstimator:
    def __init__(self, settings: EstimatorSettings | None = None):
        self.settings = settings or EstimatorSettings()
        self._t: float | None = None
        self._x = np.zeros((3, 3))  # per axis [p, v, a]
        self._P = np.zeros((3, 3, 3))
        self._q = np.array([1.0, 0.0, 0.0, 0.0])
        self._rejected_in_row = 0
        self.counts = {o: 0 for o in FixOutcome}

    def _start(self, t: float, p: np.ndarray, q: np.ndarray) -> FixOutcome:
        s = self.settings
        self._t, self._q = t, q
        self._x[:, 0], self._x[:, 1:] = p, 0.0
        self._P[:] = np.diag([s.pos_noise_m**2, s.initial_vel_std**2, s.initial_acc_std**2])
        self._rejected_in_row = 0
        return FixOutcome.FIRST

    def update(self, t: float, pos_ned, q_wxyz) -> FixOutcome:
        """Fuse one fix captured at time t (s): position NED (m), attitude body FRD -> NED."""
        outcome = self._update(t, pos_ned, q_wxyz)
        self.counts[outcome] += 1
        return outcome

    def _update(self, t, pos_ned, q_wxyz) -> FixOutcome:
        s = self.settings
        try:
            t = float(t)
            p = np.asarray(pos_ned, dtype=np.float64).reshape(3)
            q = np.asarray(q_wxyz, dtype=np.float64).reshape(4)
        except (TypeError, ValueError):
            return FixOutcome.INVALID
        if not (np.isfinite(t) and np.all(np.isfinite(p)) and np.all(np.isfinite(q))):
            return FixOutcome.INVALID
        if not 0.5 < float(np.linalg.norm(q)) < 1.5:
            return FixOutcome.INVALID
        q = q / np.linalg.norm(q)
        if self._t is None:
            return self._start(t, p, q)
        if t <= self._t:
            return FixOutcome.OUT_OF_ORDER
        dt = t - self._t
        F = np.array([[1.0, dt, dt * dt / 2], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
        Q = s.jerk_density * np.array([
            [dt**5 / 20, dt**4 / 8, dt**3 / 6],
            [dt**4 / 8, dt**3 / 3, dt**2 / 2],
            [dt**3 / 6, dt**2 / 2, dt],
        ])  # fmt: skip
        x = self._x @ F.T  # (3, 3): each row F x
        P = F @ self._P @ F.T + Q  # broadcast over the axes
        r = s.pos_noise_m**2
        S = P[:, 0, 0] + r  # innovation variance per axis
        innov = p - x[:, 0]
        if np.any(np.abs(innov) > s.gate_sigma * np.sqrt(S)):
            self._rejected_in_row += 1
            if self._rejected_in_row >= s.reset_after:
                return self._start(t, p, q)
            return FixOutcome.OUTLIER
        K = P[:, :, 0] / S[:, None]  # (3, 3) gain
        self._x = x + K * innov[:, None]
        self._P = P - K[:, :, None] * P[:, 0, None, :]
        self._t, self._q = t, q
        self._rejected_in_row = 0
        return FixOutcome.ACCEPTED

    def estimate(self, now: float) -> PoseEstimate | None:
        """The filtered state at the newest fix, and how old that fix is at ``now``; None
        before the first fix."""
        if self._t is None:
            return None
        age = max(float(now) - self._t, 0.0)
        return PoseEstimate(
            time=self._t,
            pos_ned=self._x[:, 0].copy(),
            vel_ned=self._x[:, 1].copy(),
            acc_ned=self._x[:, 2].copy(),
            q_wxyz=self._q.copy(),
            pos_std=np.sqrt(self._P[:, 0, 0]),
            vel_std=np.sqrt(self._P[:, 1, 1]),
            age=age,
            stale=age > self.settings.stale_after,
        )
