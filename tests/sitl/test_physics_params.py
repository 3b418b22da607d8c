"""The physics kernels' vehicle record: each field, read by name, is the vehicle's value."""

import numpy as np
import pytest

from common.structs import StructFieldError, record
from sitl.params import load_vehicle
from sitl.physics import PHYSICS_PARAMS, pack_params


@pytest.mark.parametrize("vehicle", ["f450", "crazyflie"])
def test_every_field_is_the_vehicles_value(vehicle):
    q = load_vehicle(vehicle)
    p = pack_params(q)[0]
    rotors = np.asarray(q.rotor_positions)
    want = {"mass": q.mass, "g": q.g, "k_thrust": q.k_thrust, "c_torque": q.c_torque,
            "rotor_inertia": q.rotor_inertia, "motor_tau": q.motor_time_constant,
            "omega_max": q.omega_max, "radius": q.collision_radius,
            "friction": q.ground_friction, "r_C": q.r_C, "drag": q.drag_linear,
            "inertia": q.inertia, "rotor_x": rotors[:, 0], "rotor_y": rotors[:, 1],
            "rotor_dir": q.rotor_directions}
    assert set(want) | {"inertia_C_inv"} == set(PHYSICS_PARAMS.names)
    for name, value in want.items():
        np.testing.assert_array_equal(p[name], value, err_msg=name)
    # the inverse inertia about C, against the parallel-axis theorem written out
    r = np.asarray(q.r_C)
    about_C = np.asarray(q.inertia) + q.mass * (np.outer(r, r) - r @ r * np.eye(3))
    np.testing.assert_allclose(p["inertia_C_inv"] @ about_C, np.eye(3), atol=1e-12)


def test_a_vehicle_field_missing_is_named():
    fields = {name: 0.0 for name in PHYSICS_PARAMS.names if name != "mass"}
    with pytest.raises(StructFieldError, match="missing fields \\['mass'\\]"):
        record(PHYSICS_PARAMS, fields)
