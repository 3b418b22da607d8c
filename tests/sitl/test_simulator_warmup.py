"""Simulator.warm_up compiles the flight kernels without touching the simulated vehicle."""

import numpy as np

from common.world import load_world
from sitl.simulator import Simulator


def test_warm_up_leaves_the_simulation_as_it_was():
    world = load_world("lwall_cage")
    warmed, cold = Simulator(world, mocap=None), Simulator(world, mocap=None)
    before = warmed.physics.state.copy()
    warmed.warm_up()
    after = warmed.physics.state
    for name in ("pos_ned", "vel_ned", "q_wxyz", "omega_frd", "rotor_speed"):
        np.testing.assert_array_equal(getattr(after, name), getattr(before, name))
    assert warmed.time == cold.time == 0.0
    warmed.advance(1.0)
    cold.advance(1.0)  # the same second of simulation, bit for bit
    np.testing.assert_array_equal(warmed.physics.state.pos_ned, cold.physics.state.pos_ned)
    np.testing.assert_array_equal(warmed.physics.state.q_wxyz, cold.physics.state.q_wxyz)
    assert warmed.collisions.count == 0
