"""The motion-capture estimator: velocity from noisy, delayed, dropped pose fixes, and every
bad fix a typed outcome."""

import numpy as np
import pytest
from scipy.stats import chi2

from guidance.errors import InvalidInputError
from guidance.estimation import EstimatorSettings, FixOutcome, PoseEstimator

Q0 = np.array([1.0, 0.0, 0.0, 0.0])


def trajectory(t):
    """A manoeuvre: a circle of 1.5 m at 1.2 rad/s while climbing 0.3 m/s."""
    w = 1.2
    p = np.array([1.5 * np.cos(w * t), 1.5 * np.sin(w * t), -1.0 - 0.3 * t])
    v = np.array([-1.5 * w * np.sin(w * t), 1.5 * w * np.cos(w * t), -0.3])
    return p, v


def test_velocity_converges_on_a_manoeuvre_with_noise_and_dropouts():
    rng = np.random.default_rng(0)
    est = PoseEstimator(EstimatorSettings(pos_noise_m=0.002))
    errs, z2 = [], []
    for k in range(600):  # 6 s at 100 Hz
        t = k / 100
        if rng.random() < 0.1:
            continue  # a dropped frame
        p, v = trajectory(t)
        assert est.update(t, p + rng.normal(scale=0.002, size=3), Q0) in (
            FixOutcome.FIRST, FixOutcome.ACCEPTED)  # fmt: skip
        e = est.estimate(t)
        if t > 1.0:
            errs.append(np.linalg.norm(e.vel_ned - v))
            assert np.linalg.norm(e.pos_ned - p) < 0.01
            if k % 10 == 0:
                z2.extend(((e.vel_ned - v) / e.vel_std) ** 2)
    assert np.median(errs) < 0.08 and max(errs) < 0.25  # m/s, while turning at 1.8 m/s
    # The stated uncertainty is honest: an unbiased filter whose vel_std is its true error's
    # has E[z^2] = 1 for z = error / vel_std. Samples 0.1 s apart (ten fixes; the filter's
    # velocity errors decorrelate within a few fixes) are near independent, so their mean z^2
    # lies below chi2(N) / N's 99.9 % quantile. A filter claiming a third of its true sigma
    # (told the noise is three times smaller) has mean z^2 near 5 here.
    N = len(z2)
    assert np.mean(z2) <= chi2.ppf(0.999, N) / N
    # and useful: the stated sigma is inside the 0.08 m/s the median error is held to above
    assert np.all(est.estimate(6.0).vel_std < 0.08)


def test_bad_fixes_are_outcomes_not_exceptions():
    est = PoseEstimator()
    assert est.update(0.0, [0, 0, -1], Q0) is FixOutcome.FIRST
    assert est.update(0.01, [0, 0, -1], Q0) is FixOutcome.ACCEPTED
    assert est.update(0.01, [0, 0, -1], Q0) is FixOutcome.OUT_OF_ORDER  # a duplicate
    assert est.update(0.005, [0, 0, -1], Q0) is FixOutcome.OUT_OF_ORDER  # reordered
    assert est.update(0.02, [np.nan, 0, -1], Q0) is FixOutcome.INVALID
    assert est.update(0.02, [0, 0, -1], [0.1, 0, 0, 0]) is FixOutcome.INVALID  # not a rotation
    assert est.update(0.02, "here", Q0) is FixOutcome.INVALID
    assert est.update(0.02, [3.0, 0, -1], Q0) is FixOutcome.OUTLIER  # 3 m in 10 ms: a glitch
    assert est.estimate(0.02).pos_ned[0] == pytest.approx(0.0, abs=1e-3)  # not followed
    assert est.counts[FixOutcome.OUT_OF_ORDER] == 2 and est.counts[FixOutcome.INVALID] == 3


def test_a_jump_that_persists_restarts_the_filter():
    """A fix the gate rejects may be the truth (the object was re-identified, the vehicle was
    carried): after reset_after rejections in a row the filter restarts there."""
    est = PoseEstimator(EstimatorSettings(reset_after=3))
    for k in range(20):
        est.update(k / 100, [0, 0, -1], Q0)
    outcomes = [est.update(0.2 + k / 100, [2.0, 0, -1], Q0) for k in range(4)]
    assert outcomes == [FixOutcome.OUTLIER, FixOutcome.OUTLIER, FixOutcome.FIRST,
                        FixOutcome.ACCEPTED]  # fmt: skip
    assert est.estimate(0.24).pos_ned[0] == pytest.approx(2.0, abs=1e-3)


def test_stale_and_empty_estimates():
    est = PoseEstimator(EstimatorSettings(stale_after=0.2))
    assert est.estimate(1.0) is None
    est.update(1.0, [1, 2, -3], Q0)
    e = est.estimate(1.1)
    assert (e.time, e.age, e.stale) == (1.0, pytest.approx(0.1), False)
    assert est.estimate(1.25).stale


def test_settings_name_the_bad_value():
    with pytest.raises(InvalidInputError, match="pos_noise_m"):
        EstimatorSettings(pos_noise_m=0.0)
    with pytest.raises(InvalidInputError, match="reset_after"):
        EstimatorSettings(reset_after=0)
