"""Random, feasible quadrotor MPC problems on the hover model of section 3.4 (tests, benchmarks).

Each stage carries ``n_halfspaces`` rows: 18 box rows (roll and pitch, velocity, thrust and
torques) and ``n_halfspaces - 18`` half-spaces on position that form a random polytope holding
the start with a margin of 0.6-2 m. The goal is 0.5-3 m away in a random direction, so it is
often outside the polytope and the position rows become active; x_0 moves and tilts a little,
strictly inside every limit. Staying at hover from x_0 after braking is feasible by
construction (the limits leave room to stop within the margin). x_T keeps the stage's state
limits; Qf = 10 Q (see the comment at Qf for why not the LQR cost-to-go); u_ref is hover.
"""

from __future__ import annotations

import numpy as np

from guidance.errors import InvalidInputError
from guidance.fmpc.problem import MpcProblem
from guidance.model import EULER, N_INPUT, N_STATE, OMEGA, POS, VEL, VehicleParams, quadrotor_model

N_BOX_ROWS = 18

# Limits (SI): tilt, velocity (NED), torques (FRD); thrust is bounded by [-2 m g, 0] N.
MAX_TILT = 0.35  # rad, roll and pitch
MAX_VEL = (2.0, 2.0, 1.0)  # m/s, north, east, down
MAX_TORQUE = (1.0, 1.0, 0.2)  # N m, roll, pitch, yaw

# Weights in the thesis's convention (no 1/2): position heavy.
Q_DIAG = np.array([10.0, 10.0, 10.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.1, 0.1, 0.1])
R_DIAG = np.array([0.05, 5.0, 5.0, 5.0])
QF_SCALE = 10.0  # Qf = QF_SCALE * Q


def _box_rows(params: VehicleParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The 18 box rows as (Fx, Fu, f): tilt (4), velocity (6), thrust (2), torques (6)."""
    Fx, Fu, f = [], [], []

    def state_row(i: int, sign: float, bound: float) -> None:
        row = np.zeros(N_STATE)
        row[i] = sign
        Fx.append(row)
        Fu.append(np.zeros(N_INPUT))
        f.append(bound)

    def input_row(j: int, sign: float, bound: float) -> None:
        row = np.zeros(N_INPUT)
        row[j] = sign
        Fx.append(np.zeros(N_STATE))
        Fu.append(row)
        f.append(bound)

    for i in (EULER.start, EULER.start + 1):
        state_row(i, 1.0, MAX_TILT)
        state_row(i, -1.0, MAX_TILT)
    for k, vmax in enumerate(MAX_VEL):
        state_row(VEL.start + k, 1.0, vmax)
        state_row(VEL.start + k, -1.0, vmax)
    input_row(0, 1.0, 0.0)  # u1 <= 0: the rotors only push up (FRD z is down)
    input_row(0, -1.0, 2.0 * params.mass * params.g)  # u1 >= -2 m g
    for k, tmax in enumerate(MAX_TORQUE):
        input_row(1 + k, 1.0, tmax)
        input_row(1 + k, -1.0, tmax)
    return np.array(Fx), np.array(Fu), np.array(f)


def random_quadrotor_problem(
    seed: int,
    T: int = 30,
    n_halfspaces: int = 26,
    dt: float = 0.05,
    params: VehicleParams | None = None,
    *,
    soft_margin: float | None = None,
) -> tuple[MpcProblem, np.ndarray]:
    """A random feasible quadrotor problem (n = 12, m = 4) and its start state x0 (12,).

    ``soft_margin`` (m), when given, adds soft copies of the position half-spaces moved inward by
    that margin (a safety margin, section 2.4), at every stage and at the terminal state.
    """
    if n_halfspaces < N_BOX_ROWS:
        raise InvalidInputError(
            f"n_halfspaces: expected >= {N_BOX_ROWS} (the box rows), got {n_halfspaces}")
    model = quadrotor_model(params, dt) if params is not None else quadrotor_model(dt=dt)
    params = model.params
    rng = np.random.default_rng(seed)

    x0 = np.zeros(N_STATE)
    x0[POS] = [rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-3, -1)]
    x0[VEL] = rng.uniform(-0.5, 0.5, 3) * [1.0, 1.0, 0.4]
    x0[EULER] = [rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), rng.uniform(-0.2, 0.2)]
    x0[OMEGA] = rng.uniform(-0.2, 0.2, 3)

    n_poly = n_halfspaces - N_BOX_ROWS
    normals = rng.normal(size=(n_poly, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    margins = rng.uniform(0.6, 2.0, n_poly)
    Fx_pos = np.zeros((n_poly, N_STATE))
    Fx_pos[:, POS] = normals
    f_pos = normals @ x0[POS] + margins

    Fx_box, Fu_box, f_box = _box_rows(params)
    Fx = np.vstack([Fx_pos, Fx_box])
    Fu = np.vstack([np.zeros((n_poly, N_INPUT)), Fu_box])
    f = np.concatenate([f_pos, f_box])
    state_only = ~np.any(Fu != 0.0, axis=1)
    Ff, ff = Fx[state_only], f[state_only]  # x_T keeps the stage's state limits

    direction = rng.normal(size=3)
    direction /= np.linalg.norm(direction)
    x_goal = np.zeros(N_STATE)
    x_goal[POS] = x0[POS] + direction * rng.uniform(0.5, 3.0)
    x_goal[2] = min(x_goal[2], -0.3)  # NED: the goal stays at least 0.3 m up

    Q = np.diag(Q_DIAG)
    R = np.diag(R_DIAG)
    # Not the LQR cost-to-go (solve_discrete_are): it assumes an unconstrained future, so with
    # the goal outside the polytope the plan would launch toward it at the last stage, a tail
    # that changes every tick and that the shifted warm start cannot follow.
    Qf = QF_SCALE * Q

    soft = {}
    if soft_margin is not None:
        f_soft = f_pos - soft_margin
        soft = dict(Fx_soft=Fx_pos, f_soft=f_soft, Ff_soft=Fx_pos, ff_soft=f_soft)
    problem = MpcProblem(
        model.Ad, model.Bd, Q, R, Qf, T, Fx, Fu, f, Ff, ff,
        w=model.w_bar,
        x_ref=np.tile(x_goal, (T, 1)),
        u_ref=np.tile(model.hover_input, (T, 1)),
        **soft,
    )
    return problem, x0
