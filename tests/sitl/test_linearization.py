"""The nonlinear right-hand side, linearized numerically at hover, is the thesis's (3.23).

The physics integrates [pos_ned, vel_ned, q, omega]; the thesis's state (3.9) is
[r_A, phi, theta, psi, v_A (FRD), omega]. We map one to the other with
g(x) = [pos, euler(q), R(q)^T vel_ned, omega] and get the thesis's time derivative as the
derivative of g along the physics' vector field: f_thesis = Dg(x) f(x). The inputs are
u = [u1, u2, u3, u4] (body z force, torques), fed to the rigid body directly (bypassing the
mixer and motor lag, which the thesis does not model).
"""

from __future__ import annotations

import numpy as np
import pytest

from guidance.model import VehicleParams, hover_jacobians
from sitl.attitude import euler_from_quat, quat_from_euler, quat_to_rot
from sitl.params import load_vehicle
from sitl.physics import pack_params, rigid_body_rhs
from sitl.rotors import mixer_matrix

ZERO = (0.0, 0.0, 0.0)


def to_thesis(x13: np.ndarray) -> np.ndarray:
    q = x13[6:10] / np.linalg.norm(x13[6:10])
    R = quat_to_rot(q)
    return np.concatenate([x13[0:3], euler_from_quat(q), R.T @ x13[3:6], x13[10:13]])


def from_thesis(x12: np.ndarray) -> np.ndarray:
    q = quat_from_euler(*x12[3:6])
    return np.concatenate([x12[0:3], quat_to_rot(q) @ x12[6:9], q, x12[9:12]])


def native_rhs(x13: np.ndarray, u: np.ndarray, p: np.ndarray) -> np.ndarray:
    out = np.empty(13)
    rigid_body_rhs(x13, (0.0, 0.0, u[0]), (u[1], u[2], u[3]), ZERO, ZERO, p, out)
    return out


def thesis_rhs(x12: np.ndarray, u: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Dg(x) f(x): central difference of g along the unit direction of f, times |f|."""
    x13 = from_thesis(x12)
    f = native_rhs(x13, u, p)
    speed = np.linalg.norm(f)
    if speed == 0.0:
        return np.zeros(12)
    d, h = f / speed, 1e-6
    return speed * (to_thesis(x13 + h * d) - to_thesis(x13 - h * d)) / (2 * h)


def numerical_jacobians(x_e, u_e, p, step=1e-5):
    A = np.empty((12, 12))
    B = np.empty((12, 4))
    for j in range(12):
        e = np.zeros(12)
        e[j] = step
        A[:, j] = (thesis_rhs(x_e + e, u_e, p) - thesis_rhs(x_e - e, u_e, p)) / (2 * step)
    for j in range(4):
        e = np.zeros(4)
        e[j] = step
        B[:, j] = (thesis_rhs(x_e, u_e + e, p) - thesis_rhs(x_e, u_e - e, p)) / (2 * step)
    return A, B


@pytest.mark.parametrize("vehicle", ["f450", "crazyflie"])
def test_jacobian_at_hover_matches_thesis_model(vehicle):
    params = load_vehicle(vehicle)
    p = pack_params(params)
    vp = VehicleParams.from_vehicle(params)
    x_e = np.zeros(12)
    x_e[2] = -2.0  # (3.21): any altitude
    u_e = vp.hover_input  # (3.22)
    assert np.allclose(thesis_rhs(x_e, u_e, p), 0.0, atol=1e-12), "hover must be an equilibrium"
    A, B = numerical_jacobians(x_e, u_e, p)
    A_ref, B_ref = hover_jacobians(vp)
    # B entries are 1/m and 1/I (up to ~6e4 for the Crazyflie): compare relative to them
    np.testing.assert_allclose(A, A_ref, atol=1e-6)
    np.testing.assert_allclose(B, B_ref, atol=1e-6 * np.abs(B_ref).max())


def test_jacobian_with_a_heading_is_the_rotated_model():
    """At hover with psi_e != 0 only r_dot = R_z(psi) v_A changes ((3.23) is at psi_e = 0)."""
    params = load_vehicle("f450")
    p = pack_params(params)
    x_e = np.zeros(12)
    psi = x_e[5] = 1.1
    A, B = numerical_jacobians(x_e, VehicleParams.from_vehicle(params).hover_input, p)
    A_ref, B_ref = hover_jacobians(VehicleParams.from_vehicle(params))
    A_ref[0:2, 6:8] = [[np.cos(psi), -np.sin(psi)], [np.sin(psi), np.cos(psi)]]
    np.testing.assert_allclose(A, A_ref, atol=1e-6)
    np.testing.assert_allclose(B, B_ref, atol=1e-6 * np.abs(B_ref).max())


def test_euler_mapping_round_trips():
    rng = np.random.default_rng(3)
    for _ in range(50):
        x12 = rng.normal(size=12)
        x12[3:6] = rng.uniform([-3, -1.5, -3], [3, 1.5, 3])
        np.testing.assert_allclose(to_thesis(from_thesis(x12)), x12, atol=1e-12)


def test_mixer_is_thesis_3_10_for_the_plus_layout():
    params = load_vehicle("f450")
    l, c = params.arm_length, params.c_torque
    thesis = np.array([[1, 1, 1, 1], [0, -l, 0, l], [l, 0, -l, 0], [-c, c, -c, c]])
    np.testing.assert_allclose(mixer_matrix(params), thesis, atol=1e-15)
