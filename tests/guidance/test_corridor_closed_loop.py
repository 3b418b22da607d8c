"""Closed loop in the L-wall corner: FMPC on the linear model with regenerated regions.

The goal lies inside the wall, past the corner where the legs meet, so the plan presses
against the region's planes; the vehicle must never touch a box (checked against the world's
boxes, not the sampled points). Regions are made with a 1 cm larger radius than the check,
the allowance for a ball slipping between surface samples 5 cm apart (depth s^2 / 4r < 3 mm).
"""

import numpy as np
import pytest

from common.world import load_world
from guidance import fmpc
from guidance.corridor import Method, RegionKeeper, generate_region, stage_constraints
from guidance.fmpc.limits import limit_rows
from guidance.model import N_STATE, POS, VEL, quadrotor_model
from guidance.obstacle_map import ObstacleMap

RADIUS = 0.25
STEPS = 80
REGEN_EVERY = 4


@pytest.mark.parametrize("method", [Method.GREEDY, Method.SDP])
def test_lwall_corner_closed_loop_is_collision_free(method):
    world = load_world("lwall_cage")
    m = ObstacleMap.from_world(
        world, resolution=0.1, vehicle_radius=RADIUS + 0.01, surface_spacing=0.05
    )
    model = quadrotor_model(dt=0.05)
    T = 15
    Fx_lim, Fu_lim, f_lim, _ = limit_rows(model.params, 0.35, 1.5, [1.0, 1.0, 0.2])
    x = np.zeros(N_STATE)
    x[POS] = [7.3, 3.2, -1.0]  # inside the L, about 1 m from both legs
    x[VEL] = [-0.8, 0.6, 0.0]  # already moving toward the corner
    goal = np.zeros(N_STATE)
    goal[POS] = [6.2, 4.4, -1.0]  # inside the wall at the corner: unreachable
    Q = np.diag([20.0, 20.0, 20.0, 1, 1, 1, 1, 1, 1, 0.1, 0.1, 0.1])
    R = np.diag([0.05, 5.0, 5.0, 5.0])
    keeper = RegionKeeper()
    bounds = (world.bounds.min, world.bounds.max)
    solver, problem = None, None
    closest = np.inf
    for k in range(STEPS):
        if k % REGEN_EVERY == 0:
            region = keeper.update(generate_region(m, x[POS], method=method, bounds=bounds))
            assert region.ok, region.reason
            s = stage_constraints(region)
            problem = fmpc.MpcProblem(
                model.Ad,
                model.Bd,
                Q,
                R,
                Q,
                T,
                np.vstack([s.Fx, Fx_lim]),
                np.vstack([s.Fu, Fu_lim]),
                np.concatenate([s.f, f_lim]),
                s.Ff,
                s.ff,
                w=model.w_bar,
                x_ref=np.tile(goal, (T, 1)),
                u_ref=np.tile(model.hover_input, (T, 1)),
                Fx_soft=s.Fx_soft,
                Fu_soft=s.Fu_soft,
                f_soft=s.f_soft,
            )
            solver = solver or fmpc.FastMPC(problem, iterations=10)
        sol = solver.solve(x, problem=problem)
        assert sol.status.usable, sol.status
        x = model.Ad @ x + model.Bd @ sol.u[0] + model.w_bar
        assert region.contains(x[POS], margin=-1e-6)[0]  # the plan kept to the region
        assert not world.collides(x[POS], RADIUS)[0], f"collision at step {k}: {x[POS]}"
        closest = min(closest, min(b.distance(x[POS])[0] for b in world.obstacles))
    # It did press into the corner (the test is not vacuous): within 15 cm of the allowed 0.25 m.
    assert closest < RADIUS + 0.15
    assert np.linalg.norm(x[POS] - np.array([6.65, 3.95, -1.0])) < 0.5
