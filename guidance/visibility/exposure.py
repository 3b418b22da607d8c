"""Exposure of a flown or planned trajectory to observers (the issue 14 metrics).

Input: samples t (N,) s strictly increasing, p (N, 3) NED m, and per observer k and sample i
its own (unweighted) rate lambda_ki (1/s, DetectionModel.hazards) and whether it sees the sample
(seen_by); or, with no observers given, one certain observer's lambda_i and seen_i (N,).
Weights and suspected observers' groups are the observers' (detection.py). Sample i stands for
the time w_i = (t_{i+1} - t_{i-1}) / 2 around it (ends halved: the trapezoid weights, summing to
the duration) and for the path length l_i, half of each adjacent segment. Then

    time_visible        sum_i w_i [seen_i]                  s, seen by at least one observer
                        (or candidate position of a suspected one)
    expected_seen       sum_i w_i P(seen_i)                 s, over the suspected observers'
                        draws (detection.seen_probability); time_visible without groups
    fraction_time       time_visible / duration
    fraction_length     sum_i l_i [seen_i] / length
    integrated_rate     E[Lambda] = sum_k w_k Lambda_k, Lambda_k = sum_i w_i lambda_ki
                        (trapezoid rule of int lambda dt; what the planner prices)
    p_detect            the exact P(detect) (detection.detection_probability): without groups
                        1 - exp(-E[Lambda]); with a suspected observer the mixture, less
    longest_exposure    the largest sum of w_i over a run of consecutive seen samples, s
    time_overhead       duration / duration_ref - 1         against a reference (shortest) path
    length_overhead     length / length_ref - 1

A change of "seen" between two samples is put at their midpoint: each count is within half a
sample interval per change of the continuous one.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from common.world import Observer
from guidance.errors import InvalidInputError
from guidance.validate import as_array
from guidance.visibility.detection import (
    DetectionModel,
    detection_probability,
    seen_by,
    seen_probability,
    weights,
)
from guidance.visibility.field import Visibility


@dataclass(frozen=True)
class Exposure:
    duration: float
    length: float
    time_visible: float
    expected_seen: float
    fraction_time: float
    fraction_length: float
    integrated_rate: float
    p_detect: float
    longest_exposure: float
    time_overhead: float | None = None
    length_overhead: float | None = None

    def to_dict(self) -> dict:
        return asdict(self)


def sample_weights(t, p) -> tuple[np.ndarray, np.ndarray]:
    """Time weights w (N,) and length weights l (N,) of the samples (see the module doc)."""
    t = as_array("t", t, (None,))
    p = as_array("p", p, (len(t), 3))
    if len(t) < 2:
        raise InvalidInputError(f"t: need at least 2 samples, got {len(t)}")
    dt = np.diff(t)
    if np.any(dt <= 0):
        raise InvalidInputError("t: sample times must be strictly increasing")
    ds = np.linalg.norm(np.diff(p, axis=0), axis=1)
    w = np.zeros(len(t))
    w[:-1] += dt / 2
    w[1:] += dt / 2
    ell = np.zeros(len(t))
    ell[:-1] += ds / 2
    ell[1:] += ds / 2
    return w, ell


def exposure(t, p, rate, seen, reference=None, observers: Sequence[Observer] | None = None
             ) -> Exposure:
    """The metrics of samples (t, p) with rate 1/s and seen (bool), (K, N) per ``observers``
    (unweighted, see the module doc) or (N,) for one certain observer of weight 1;
    ``reference`` (t_ref, p_ref) of the shortest path, for the overheads."""
    w, ell = sample_weights(t, p)
    if observers is None:
        observers = (Observer(np.zeros(3)),)
        rate, seen = np.reshape(rate, (1, -1)), np.reshape(seen, (1, -1))
    observers = tuple(observers)
    rate = as_array("rate", rate, (len(observers), len(w)))
    if np.any(rate < 0):
        raise InvalidInputError("rate: a detection rate cannot be negative")
    seen_k = np.asarray(seen, bool)
    if seen_k.shape != rate.shape:
        raise InvalidInputError(f"seen: expected shape {rate.shape}, got {seen_k.shape}")
    seen = seen_k.any(0)
    duration, length = float(w.sum()), float(ell.sum())
    lam_k = rate @ w
    longest = run = 0.0
    for wi, si in zip(w, seen, strict=True):
        run = run + wi if si else 0.0
        longest = max(longest, run)
    t_over = l_over = None
    if reference is not None:
        w_ref, l_ref = sample_weights(*reference)
        t_over = duration / float(w_ref.sum()) - 1.0
        l_over = length / float(l_ref.sum()) - 1.0 if l_ref.sum() > 0 else None
    return Exposure(
        duration=duration,
        length=length,
        time_visible=float(w @ seen),
        expected_seen=float(w @ seen_probability(observers, seen_k)),
        fraction_time=float(w @ seen) / duration,
        fraction_length=float(ell @ seen) / length if length > 0 else float(seen.mean()),
        integrated_rate=float(weights(observers) @ lam_k),
        p_detect=detection_probability(observers, lam_k),
        longest_exposure=float(longest),
        time_overhead=t_over,
        length_overhead=l_over,
    )


def trajectory_exposure(
    vis: Visibility,
    model: DetectionModel,
    t,
    p,
    reference=None,
    observers: Sequence[Observer] | None = None,
) -> Exposure:
    """``exposure`` with line of sight sampled from the fields ``vis`` (all its observers, or
    the given subset of them)."""
    p = as_array("p", p, (None, 3))
    v = vis.at(p)
    obs = vis.observers
    if observers is not None:
        keep = [next((i for i, x in enumerate(obs) if x is o), -1) for o in observers]
        if -1 in keep:
            raise InvalidInputError("observers: each must be one of the fields' observers")
        obs, v = tuple(obs[i] for i in keep), v[keep]
    return exposure(t, p, model.hazards(obs, p, v), seen_by(obs, p, v), reference, obs)
