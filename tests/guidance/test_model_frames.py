"""The state's frames (guidance/model.py "Frames"): NED velocity, heading-free tilt.

The reference is the rotation itself: the thrust axis (body z in NED) a pose has, and the
linear model's reading of the tilt, a_N = -g theta, a_E = g phi (3.23), at first order."""

import numpy as np
import pytest

from common.rotations import matrix_to_quat
from guidance.model import EULER, F450, OMEGA, POS, VEL, hover_jacobians, state_from_pose


def _rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def test_at_heading_zero_the_state_is_the_body_attitude_and_velocity():
    r = _rz(0.0) @ _ry(-0.05) @ _rx(0.1)
    x = state_from_pose([1, 2, -3], matrix_to_quat(r), [0.5, 0.1, 0.0], [0.01, 0.02, 0.03])
    np.testing.assert_allclose(x[POS], [1, 2, -3])
    np.testing.assert_allclose(x[EULER], [0.1, -0.05, 0.0], atol=1e-12)
    np.testing.assert_allclose(x[VEL], [0.5, 0.1, 0.0])
    np.testing.assert_allclose(x[OMEGA], [0.01, 0.02, 0.03], atol=1e-12)


@pytest.mark.parametrize("psi", [np.pi / 2, np.pi - 1e-9, -2.0, 0.7])
def test_the_same_tilt_in_ned_reads_the_same_at_any_heading(psi):
    """A vehicle tilted the same way in NED (the same thrust axis), at another heading: the
    tilt state does not move, psi is the heading, the NED velocity is taken as it is."""
    tilt_ned = _ry(-0.08) @ _rx(0.12)
    x0 = state_from_pose(np.zeros(3), matrix_to_quat(tilt_ned), [1, 0, 0], np.zeros(3))
    r = tilt_ned @ _rz(psi)  # the same thrust axis r e3, turned about it to heading psi
    np.testing.assert_allclose(r @ [0, 0, 1], tilt_ned @ [0, 0, 1], atol=1e-12)
    x = state_from_pose(np.zeros(3), matrix_to_quat(r), [1, 0, 0], [0.0, 0.0, 0.3])
    np.testing.assert_allclose(x[3:5], x0[3:5], atol=1e-9)
    assert abs(np.angle(np.exp(1j * (x[5] - psi)))) < 0.02  # the 3-2-1 heading of a tilted body
    np.testing.assert_allclose(x[VEL], [1, 0, 0])
    np.testing.assert_allclose(x[OMEGA], [0.0, 0.0, 0.3], atol=1e-12)  # yaw rate is yaw rate


@pytest.mark.parametrize("psi", [0.0, np.pi / 2, np.pi])
def test_the_model_pushes_along_the_thrust_axis_at_any_heading(psi):
    """First order: the model's acceleration from the tilt state, A[VEL, EULER] x[EULER],
    equals the horizontal part of g times the (negated) body z axis of the pose."""
    tilt = _rz(psi) @ _ry(0.03) @ _rx(-0.02)
    x = state_from_pose(np.zeros(3), matrix_to_quat(tilt), np.zeros(3), np.zeros(3))
    A, _ = hover_jacobians(F450)
    acc_model = A[VEL, EULER] @ x[EULER]
    acc_true = -F450.g * (tilt @ [0, 0, 1]) / (tilt @ [0, 0, 1])[2]
    np.testing.assert_allclose(acc_model[:2], acc_true[:2], atol=2e-3 * F450.g)
