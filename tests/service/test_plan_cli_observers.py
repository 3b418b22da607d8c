"""``tacguide plan`` with observers: --observer, --cover, and the exposure metrics in --json."""

import json

import numpy as np
import pytest

from service.cli import main

SENTRY = "7.1,4.9,-1.1"  # lwall_watched's sentry


def run_json(tmp_path, *args) -> dict:
    out = tmp_path / "plan.json"
    assert main(["plan", *args, "--json", str(out)]) == 0
    return json.loads(out.read_text())


def test_world_observers_give_a_sight_plan_with_exposure_against_the_shortest_path(tmp_path):
    data = run_json(tmp_path, "--world", "lwall_watched", "--goal-name", "north_east")
    assert data["cover"] == "sight" and data["w_seen"] > 0
    assert [o["name"] for o in data["observers"]] == ["sentry"]
    plan, base = data["plan"], data["baseline"]  # the shortest path is always planned
    e, eb = plan["exposure"], base["exposure"]
    for x, run in ((e, plan), (eb, base)):
        assert x["duration"] == pytest.approx(run["duration_s"])
        assert x["p_detect"] == pytest.approx(-np.expm1(-x["integrated_rate"]))
        assert x["fraction_time"] == pytest.approx(x["time_visible"] / x["duration"])
        assert 0.0 <= x["fraction_length"] <= 1.0
        assert x["longest_exposure"] <= x["time_visible"] + 1e-9
    assert eb["time_overhead"] == 0.0 and eb["length_overhead"] == 0.0
    assert e["time_overhead"] == pytest.approx(plan["duration_s"] / base["duration_s"] - 1)
    assert e["integrated_rate"] < 0.5 * eb["integrated_rate"]
    assert plan["cost"]["j_seen"] > 0 and base["cost"]["j_seen"] == 0.0


def test_observer_flags_replace_the_worlds_and_cover_modes_set_the_weights(tmp_path):
    cage = run_json(tmp_path, "--world", "lwall_cage", "--goal", "9.0,5.3,-1.0",
                    "--observer", SENTRY)  # fmt: skip
    watched = run_json(tmp_path, "--world", "lwall_watched", "--goal-name", "north_east")
    assert cage["cover"] == "sight"
    assert cage["observers"][0]["position"] == watched["observers"][0]["position"]
    ranged = run_json(tmp_path, "--world", "lwall_watched", "--goal-name", "north_east",
                      "--observer", "1.0,1.0,-1.0,2.5")  # fmt: skip
    assert [o["range"] for o in ranged["observers"]] == [2.5]
    wall = run_json(tmp_path, "--world", "lwall_watched", "--goal-name", "north_east",
                    "--cover", "wall")  # fmt: skip
    assert wall["w_seen"] == 0.0 and "exposure" in wall["plan"]  # still measured
    plain = run_json(tmp_path, "--world", "lwall_cage", "--goal-name", "open")
    assert plain["cover"] == "wall" and plain["observers"] == [] and "exposure" not in plain["plan"]


@pytest.mark.parametrize(
    "args, message",
    [
        (["--world", "lwall_watched", "--goal-name", "open", "--observer", "1,2"], "--observer"),
        (["--world", "lwall_watched", "--goal-name", "open", "--observer", "1,2,x"],
         "--observer"),
        (["--world", "lwall_cage", "--goal-name", "open", "--cover", "sight"], "no observers"),
        (["--world", "lwall_cage", "--goal-name", "open", "--observer", "100,2,-1"],
         "outside the map grid"),
        (["--world", "lwall_cage", "--goal-name", "open", "--observer", "1,2,-1,-3"], "range"),
        (["--world", "lwall_watched", "--goal-name", "open", "--w-seen", "-1"], "w_seen"),
    ],
)  # fmt: skip
def test_bad_observer_input_gives_one_line_errors(args, message, capsys):
    rc = main(["plan", *args])
    err = capsys.readouterr().err.strip()
    assert rc != 0
    assert message in err and err.startswith("tacguide: error:") and "\n" not in err
