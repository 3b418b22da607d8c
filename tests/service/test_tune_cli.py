"""``tacguide tune``: the cover-weight study on a user's world file."""

import json

import numpy as np
import pytest

from common.world import load_world
from guidance.obstacle_map import ObstacleMap
from guidance.planner import CoverCost, PlannerConfig, cover_time, plan
from guidance.scenarios.cover_study import RECOMMENDED_WALL
from guidance.scenarios.generator import SceneKind, SceneSpec, generate
from service.cli import main


def _world_file(tmp_path, scene, with_goal=True):
    w = scene.world
    data = {
        "name": "my_scene",
        "bounds": {"min": w.bounds.min.tolist(), "max": w.bounds.max.tolist()},
        "obstacles": [{"name": b.name, "min": b.min.tolist(), "max": b.max.tolist()}
                      for b in w.obstacles],
        "start": scene.start.tolist(),
    }
    if with_goal:
        data["goals"] = {"far_end": scene.goal.tolist()}
    path = tmp_path / "my_scene.json"
    path.write_text(json.dumps(data))
    return path


@pytest.fixture(scope="module")
def scene():
    return generate(SceneSpec(SceneKind.LWALL, 2000))


def test_tune_prints_a_table_and_weights_that_its_figures_bear_out(tmp_path, scene, capsys):
    world = _world_file(tmp_path, scene)
    out_json, png = tmp_path / "tune.json", tmp_path / "pareto.png"
    rc = main(["tune", "--world", str(world), "--budget", "3", "--json", str(out_json),
               "--png", str(png)])
    text = capsys.readouterr().out
    assert rc == 0
    assert "recommended" in text and "rho_c" in text and "margin" in text
    assert "] tune:" in text  # progress lines
    assert png.stat().st_size > 10_000
    rep = json.loads(out_json.read_text())
    names = [c["name"] for c in rep["candidates"]]
    refs = ["default"] + ([] if RECOMMENDED_WALL == CoverCost() else ["study"])
    assert names[: len(refs) + 3] == refs + ["L9-01", "L9-02", "L9-03"]
    w = rep["chosen_weights"]
    # the recommended weights, planned again here: their figures are the study's
    cost = CoverCost(rho_t=w["rho_t"], rho_c=w["rho_c"], f_max=w["f_max"], d_thr=w["d_thr"],
                     k=w["k"], sides_only=w["sides_only"])
    wl = load_world(str(world))
    omap = ObstacleMap.from_world(wl, resolution=0.1, vehicle_radius=0.25)
    runs = [plan(omap, scene.start, scene.goal, PlannerConfig(cost=c))
            for c in (cost, cost.baseline())]
    row = rep["train"][rep["chosen"]]["per_scene"][0]
    assert row["time_s"] == pytest.approx(runs[0].trajectory.duration)
    assert row["base_time_s"] == pytest.approx(runs[1].trajectory.duration)
    assert row["cover_s"] == pytest.approx(cover_time(runs[0].trajectory, omap.distance_at)[0])
    # the one it recommends has the widest margin on the targets among those tried that meet
    # every target but the cover ratio (cover_study.choose), when any does
    margins = [float(s["margin"]) for s in rep["train"]]
    route_ok = [float(s["route_margin"]) >= 0 for s in rep["train"]]
    pool = [m for m, ok in zip(margins, route_ok, strict=True) if ok] if any(route_ok) else margins
    assert margins[rep["chosen"]] == max(pool)
    assert f"rho_c={w['rho_c']:g}" in text


def test_tune_takes_observers_and_reports_exposure(tmp_path, scene, capsys):
    world = _world_file(tmp_path, scene)
    ob = scene.start + np.array([0.0, 0.0, -0.5]) + 3.0 * np.array([1.0, 1.0, 0.0])
    lo, hi = scene.world.bounds.min + 0.3, scene.world.bounds.max - 0.3
    ob = np.clip(ob, lo, hi)
    out_json = tmp_path / "tune.json"
    rc = main(["tune", "--world", str(world), "--budget", "2", "--json", str(out_json),
               "--observer", ",".join(f"{x:.2f}" for x in ob)])
    assert rc == 0
    rep = json.loads(out_json.read_text())
    row = rep["train"][0]["per_scene"][0]
    assert "exposure_ratio" in row
    capsys.readouterr()


@pytest.mark.parametrize(
    "extra, word",
    [
        (["--budget", "1"], "--budget"),
        (["--goal", "1,2"], "--goal"),
        (["--goal", "1,1,-1", "--goal-name", "far_end"], "not both"),
        (["--goal-name", "nowhere"], "nowhere"),
    ],
)
def test_bad_arguments_are_named(tmp_path, scene, capsys, extra, word):
    rc = main(["tune", "--world", str(_world_file(tmp_path, scene)), *extra])
    assert rc == 2
    assert word in capsys.readouterr().err


def test_a_goal_inside_a_box_is_no_plan(tmp_path, scene, capsys):
    inside = (scene.leg.min + scene.leg.max) / 2
    rc = main(["tune", "--world", str(_world_file(tmp_path, scene)), "--goal",
               ",".join(f"{x:.3f}" for x in inside)])
    assert rc == 1
    assert "no plan" in capsys.readouterr().err


def test_missing_goal_is_named(tmp_path, scene, capsys):
    rc = main(["tune", "--world", str(_world_file(tmp_path, scene, with_goal=False))])
    assert rc == 2
    assert "--goal" in capsys.readouterr().err
