"""Vehicle limits as FMPC stage rows on the hover model's 12 states and 4 inputs (chapter 3).

One implementation used by every closed loop (box scenario, guidance stack, corridor tests): the
tilt, speed, thrust and torque rows that do not change from tick to tick, to be stacked under
position rows (a room box or a corridor).
"""

from __future__ import annotations

import numpy as np

from guidance.model import EULER, N_INPUT, N_STATE, VEL, VehicleParams


def limit_rows(
    params: VehicleParams, max_tilt: float, max_speed: float, max_torque
) -> tuple[np.ndarray, np.ndarray, np.ndarray, slice]:
    """Stage rows (Fx, Fu, f) for |roll|, |pitch| <= max_tilt (rad), |v_i| <= max_speed (m/s),
    u1 in [-2 m g, 0] N (body-z force, negative up) and |torque_i| <= max_torque (N m; a number or
    three). The returned slice picks the state-only rows (tilt and speed), which also bound the
    terminal state."""
    tilt = np.zeros((4, N_STATE))
    tilt[[0, 1], [EULER.start, EULER.start + 1]] = 1.0
    tilt[[2, 3], [EULER.start, EULER.start + 1]] = -1.0
    speed = np.zeros((6, N_STATE))
    speed[0:3, VEL], speed[3:6, VEL] = np.eye(3), -np.eye(3)
    mg = params.mass * params.g
    torque = np.broadcast_to(np.asarray(max_torque, float), (3,))
    Fx = np.vstack([tilt, speed, np.zeros((8, N_STATE))])
    Fu = np.vstack([np.zeros((10, N_INPUT)), np.eye(N_INPUT), -np.eye(N_INPUT)])
    f = np.concatenate(
        [np.full(4, max_tilt), np.full(6, max_speed), [0.0], torque, [2.0 * mg], torque]
    )
    return Fx, Fu, f, slice(0, 10)
