"""``tacguide plan``: JSON and PNG out, one-line errors for bad input."""

import json

import numpy as np
import pytest

from service.cli import main


def test_plan_writes_samples_cover_figures_and_a_picture(tmp_path):
    out, png = tmp_path / "plan.json", tmp_path / "plan.png"
    rc = main(
        [
            "plan",
            "--world",
            "lwall_cage",
            "--goal-name",
            "open",
            "--baseline",
            "--json",
            str(out),
            "--png",
            str(png),
        ]
    )
    assert rc == 0
    data = json.loads(out.read_text())
    plan, base = data["plan"], data["baseline"]
    assert plan["status"] == "ok" and base["status"] == "ok"
    t = np.array([s["t"] for s in plan["samples"]])
    p = np.array([s["p"] for s in plan["samples"]])
    v = np.array([s["v"] for s in plan["samples"]])
    assert t[0] == 0.0 and np.all(np.diff(t) <= 0.05 + 1e-9)
    assert t[-1] == pytest.approx(plan["duration_s"])
    np.testing.assert_allclose(p[0], data["start"], atol=1e-9)
    assert np.linalg.norm(p[-1] - data["goal"]) <= 0.3 + 1e-6
    # velocities are the derivative of the positions
    np.testing.assert_allclose(np.gradient(p, t, axis=0)[1:-1], v[1:-1], atol=0.15)
    assert plan["cover"]["seconds"] >= 2 * base["cover"]["seconds"]
    assert 0.0 <= plan["cover"]["fraction"] <= 1.0
    assert plan["cost"]["total"] == pytest.approx(plan["cost"]["tactical"])
    assert plan["expansions"] > 0 and plan["planning_time_s"] > 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    "args, message",
    [
        (["--world", "no_such_world", "--goal", "1,1,-1"], "no world file"),
        (["--world", "lwall_cage", "--goal", "1,2"], "--goal: expected three numbers"),
        (["--world", "lwall_cage", "--goal", "1,x,-1"], "--goal: expected three numbers"),
        (["--world", "lwall_cage", "--start", "nan,1,1", "--goal", "1,1,-1"], "--start"),
        (["--world", "lwall_cage", "--goal", "6.2,3.0,-1.0"], "in collision"),
        (["--world", "lwall_cage", "--goal-name", "nowhere"], "no goal 'nowhere'"),
        (["--world", "lwall_cage"], "--goal: required"),
    ],
)
def test_bad_input_gives_one_line_errors(args, message, capsys):
    rc = main(["plan", *args])
    err = capsys.readouterr().err.strip()
    assert rc != 0
    assert message in err and err.startswith("tacguide: error:") and "\n" not in err


def test_bad_world_file_is_named(tmp_path, capsys):
    bad = tmp_path / "w.json"
    bad.write_text('{"bounds": {"min": [0, 0, -1], "max": [1, 1, 0]}, "obstacels": []}')
    assert main(["plan", "--world", str(bad), "--goal", "0.5,0.5,-0.5"]) == 2
    assert "unknown key" in capsys.readouterr().err
