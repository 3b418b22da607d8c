"""The box-room scenario (thesis 4.3, figures 4.1-4.3) on the fast MPC, closed loop."""

from dataclasses import replace

import numpy as np
import pytest

from common.world import load_world
from guidance.errors import InvalidInputError
from guidance.fmpc.tactical import Attraction
from guidance.model import quadrotor_model
from guidance.scenarios.box import (
    BOX_MPC,
    Behaviour,
    BoxScenarioConfig,
    Controller,
    build_problem,
    horizontal_wall_distance,
    run_behaviour,
    run_box_scenario,
    wall_points,
)


@pytest.fixture(scope="module")
def result():
    return run_box_scenario(BoxScenarioConfig())


def flight(run):
    """Samples from the start up to the first arrival at the goal."""
    k = int(round(run.time_to_goal / (run.time_s[1] - run.time_s[0])))
    return run.pos_ned[: k + 1], run.wall_distance[: k + 1]


def test_all_three_reach_the_goal_and_stay_inside_the_hard_box(result):
    cfg = result.config
    for behaviour, run in result.runs.items():
        assert run.reached, behaviour
        assert not run.left_room
        assert run.n_unusable == 0
        # The plant is the prediction model: the hard position box holds exactly (up to the
        # solver's feasibility tolerance), not only "inside the room".
        assert run.min_wall_distance >= cfg.hard_margin - 1e-6
        lo, hi = result.world.bounds.min, result.world.bounds.max
        assert np.all(run.pos_ned >= lo + cfg.hard_margin - 1e-6)
        assert np.all(run.pos_ned <= hi - cfg.hard_margin + 1e-6)
        assert np.linalg.norm(run.pos_ned[-1] - result.goal_ned) < cfg.goal_tolerance


def test_plain_goal_tracking_flies_the_diagonal(result):
    pos, _ = flight(result.runs[Behaviour.GOAL])
    a, b = result.start_ned, result.goal_ned
    axis = (b - a) / np.linalg.norm(b - a)
    rel = pos - a
    off_line = np.linalg.norm(rel - np.outer(rel @ axis, axis), axis=1)
    assert off_line.max() < 0.05


def room_lines(result):
    """(d0, centre): the wall distance of the start and goal corners (the line a wall-following
    flight keeps, 0.35 m) and of the room's centre lines (half its width), m."""
    lo, hi = result.world.bounds.min, result.world.bounds.max
    d0 = float(horizontal_wall_distance(result.world, result.start_ned)[0])
    return d0, float(min(hi[:2] - lo[:2]) / 2)


def test_capped_attraction_hugs_the_walls_from_the_start(result):
    goal_run, capped = result.runs[Behaviour.GOAL], result.runs[Behaviour.CAPPED]
    _, wall_c = flight(capped)
    _, wall_a = flight(goal_run)
    d0, centre = room_lines(result)
    # A sample "hugs" a wall when it is nearer the wall-following line than the centre line.
    hug = (d0 + centre) / 2
    # (c) never leaves the walls (figure 4.3), while (a) flies the diagonal through the middle
    # of the room (within the 5 cm the diagonal test allows).
    assert wall_c.max() < hug
    assert wall_a.max() > centre - 0.05
    # so (c)'s mean wall distance is below the diagonal's (the baseline flown alongside).
    assert capped.mean_wall_distance < min(hug, goal_run.mean_wall_distance)


def test_uncapped_attraction_bends_toward_the_wall_only_near_the_goal(result):
    attract, goal_run = result.runs[Behaviour.ATTRACT], result.runs[Behaviour.GOAL]
    capped = result.runs[Behaviour.CAPPED]
    pos_b, _ = flight(attract)
    _, centre = room_lines(result)
    # Far from the goal the uncapped quadratic pull dominates: (b) crosses the middle of the
    # room like (a) (within the diagonal test's 5 cm)...
    far = np.linalg.norm(pos_b - result.goal_ned, axis=1) > 1.0
    d_b = horizontal_wall_distance(result.world, pos_b[far])
    assert d_b.max() > centre - 0.05
    # ...and its mean wall distance is nearer (a)'s than (c)'s: the attraction barely shows.
    a, b, c = goal_run.mean_wall_distance, attract.mean_wall_distance, capped.mean_wall_distance
    assert c < b and abs(b - a) < abs(b - c)


@pytest.mark.slow  # two OSQP-closed flights: ~10 s
def test_exact_controller_gives_the_same_behaviour():
    cfg = BoxScenarioConfig(controller=Controller.OSQP, max_time=10.0, hold_time=0.1)
    run = run_behaviour(Behaviour.CAPPED, cfg)
    goal_run = run_behaviour(Behaviour.GOAL, cfg)
    assert run.reached and not run.left_room
    assert run.mean_wall_distance < 0.7 * goal_run.mean_wall_distance


def test_point_attraction_stalls_on_sampled_walls_where_surface_attraction_does_not():
    """Why the scenario uses Attraction.SURFACE (guidance.fmpc.tactical): with the thesis's
    isotropic pull toward the nearest wall sample, the tangential anchor to that sample stops
    the vehicle before the corner; the goal is never reached."""
    cfg = BoxScenarioConfig(mpc=replace(BOX_MPC, attraction=Attraction.POINT), max_time=8.0)
    stuck = run_behaviour(Behaviour.CAPPED, cfg)
    assert not stuck.reached
    tail = stuck.pos_ned[-40:]
    assert np.ptp(tail, axis=0).max() < 1e-3  # at rest
    assert np.linalg.norm(tail[-1] - load_world("box_room").goal("corner")) > 1.0


def test_scenario_geometry_and_problem():
    world = load_world("box_room")
    pts = wall_points(world, 0.1)
    lo, hi = world.bounds.min, world.bounds.max
    # Only the four side walls: every point lies on an x or y face, none only on the floor.
    on_side = (np.isclose(pts[:, 0], lo[0]) | np.isclose(pts[:, 0], hi[0])
               | np.isclose(pts[:, 1], lo[1]) | np.isclose(pts[:, 1], hi[1]))
    assert on_side.all() and len(pts) > 100
    assert horizontal_wall_distance(world, [1.0, 0.3, -1.0])[0] == pytest.approx(0.3)
    cfg = BoxScenarioConfig()
    problem = build_problem(world, cfg, quadrotor_model(dt=cfg.mpc.dt), world.goal("corner"))
    # The soft box sits soft_delta inside the hard one on every side.
    np.testing.assert_allclose(problem.f[:6] - problem.f_soft, cfg.mpc.soft_delta)
    with pytest.raises(InvalidInputError, match="hard_margin"):
        BoxScenarioConfig(hard_margin=-0.1)
    with pytest.raises(InvalidInputError, match="w_obs"):
        BoxScenarioConfig(mpc=replace(BOX_MPC, w_obs=float("nan")))
    with pytest.raises(InvalidInputError, match="controller"):
        BoxScenarioConfig(controller="gurobi")
    with pytest.raises(InvalidInputError, match="mpc"):
        BoxScenarioConfig(mpc={"T": 30})
