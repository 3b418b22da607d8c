"""ODOMETRY in: what the SITL (and PX4) sends decodes to the vehicle's true state, in both
frames; anything else is refused naming the field."""

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as M

from common.rotations import matrix_to_quat, quat_to_matrix
from protocol.mavlink import MavlinkCodec
from protocol.odometry import OdometryError, decode_odometry

CODEC = MavlinkCodec(1, 1)
NAN_COV = [math.nan] + [0.0] * 20


def odometry(frame=M.MAV_FRAME_LOCAL_NED, child=M.MAV_FRAME_BODY_FRD, pos=(1.0, 2.0, -3.0),
             q=(1.0, 0.0, 0.0, 0.0), vel=(0.5, -0.2, 0.1), rates=(0.01, 0.02, 0.03),
             time_usec=2_500_000):  # fmt: skip
    msg = CODEC.mav.odometry_encode(
        time_usec, frame, child, *pos, list(q), *vel, *rates, NAN_COV, NAN_COV, 0,
        M.MAV_ESTIMATOR_TYPE_MOCAP, 100,
    )  # fmt: skip
    return CODEC.parse(CODEC.pack(msg))[0]  # through the wire, as the daemon gets it


def rotation(roll, pitch, yaw):
    cr, sr, cp, sp, cy, sy = (f(a) for a in (roll, pitch, yaw) for f in (math.cos, math.sin))
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


def test_body_velocity_is_rotated_into_ned():
    r = rotation(0.1, -0.2, 1.2)
    q = matrix_to_quat(r)
    odo = decode_odometry(odometry(q=q, vel=(1.0, 0.0, 0.0)))
    np.testing.assert_allclose(odo.vel_frd, [1.0, 0.0, 0.0])
    np.testing.assert_allclose(odo.vel_ned, r @ [1.0, 0.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(quat_to_matrix(odo.q_wxyz), r, atol=1e-6)
    assert odo.time_s == pytest.approx(2.5) and odo.quality == 100
    assert odo.estimator_type == M.MAV_ESTIMATOR_TYPE_MOCAP
    local = decode_odometry(odometry(q=q, child=M.MAV_FRAME_LOCAL_NED, vel=odo.vel_ned))
    np.testing.assert_allclose(local.vel_frd, odo.vel_frd, atol=1e-6)


def test_the_sitl_odometry_is_the_vehicle_state():
    from sitl.telemetry import VehicleView, build
    from sitl.types import VehicleState

    r = rotation(0.05, 0.1, -0.7)
    state = VehicleState(
        pos_ned=np.array([3.0, -1.0, -2.0]), vel_ned=np.array([0.3, 0.4, -0.1]),
        q_wxyz=matrix_to_quat(r), omega_frd=np.array([0.1, -0.2, 0.3]),
    )  # fmt: skip
    view = VehicleView(1.0, state, True, None, None, False, True, None, 0.0)
    msg = CODEC.parse(CODEC.pack(build(CODEC.mav, M.MAVLINK_MSG_ID_ODOMETRY, view)))[0]
    odo = decode_odometry(msg)
    np.testing.assert_allclose(odo.pos_ned, state.pos_ned, atol=1e-6)
    np.testing.assert_allclose(odo.vel_ned, state.vel_ned, atol=1e-6)
    np.testing.assert_allclose(odo.omega_frd, state.omega_frd, atol=1e-6)
    np.testing.assert_allclose(quat_to_matrix(odo.q_wxyz), r, atol=1e-6)


@pytest.mark.parametrize(
    ("kwargs", "reason"),
    [
        (dict(frame=M.MAV_FRAME_LOCAL_ENU), "frame_id 4 unsupported"),
        (dict(child=M.MAV_FRAME_LOCAL_FLU), f"child_frame_id {M.MAV_FRAME_LOCAL_FLU} unsupported"),
        (dict(pos=(math.nan, 0.0, 0.0)), "position"),
        (dict(q=(0.5, 0.0, 0.0, 0.0)), "norm 0.5000"),
        (dict(vel=(0.0, math.inf, 0.0)), "velocity"),
        (dict(rates=(math.nan, 0.0, 0.0)), "rates"),
    ],
)
def test_bad_odometry_is_refused_naming_the_field(kwargs, reason):
    with pytest.raises(OdometryError, match=reason):
        decode_odometry(odometry(**kwargs))


def test_only_odometry_messages():
    hb = CODEC.parse(CODEC.pack(CODEC.mav.heartbeat_encode(2, 12, 0, 0, 3)))[0]
    with pytest.raises(OdometryError, match="expected an ODOMETRY message, got HEARTBEAT"):
        decode_odometry(hb)
