"""``tacguide demo`` and ``tacguide report`` through service.cli.main, without flying: the
former box-room demo on the linear model (``--plant model``), and every bad input's one line."""

import json

import numpy as np
import pytest

from service.cli import main


def side_walls(lo, hi):
    """The room's four side walls in the top view, as segments (corner, next corner)."""
    c = [(lo[0], lo[1]), (hi[0], lo[1]), (hi[0], hi[1]), (lo[0], hi[1])]
    return [(np.array(c[i]), np.array(c[(i + 1) % 4])) for i in range(4)]


def segment_distance(p, a, b):
    """Euclidean distance from points p (K, 2) to the segment a-b: the clamped projection.

    The reference for the reported wall distance: it knows nothing of the room being a box.
    """
    ab = b - a
    s = np.clip((p - a) @ ab / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(p - (a + s[:, None] * ab), axis=1)


def test_demo_on_the_model_writes_the_three_flights(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--plant", "model", "--out", str(out)]) == 0
    data = json.loads((out / "box_scenario.json").read_text())
    png = (out / "box_scenario.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000

    lo, hi = np.array(data["room_min_ned"]), np.array(data["room_max_ned"])
    start, goal = np.array(data["start_ned"]), np.array(data["goal_ned"])
    runs = data["runs"]
    assert set(runs) == {"goal", "attract", "capped"}
    for name, run in runs.items():
        pos = np.array(run["pos_ned"])
        assert pos.shape[1] == 3
        np.testing.assert_allclose(pos[0], start)
        assert np.all(pos >= lo) and np.all(pos <= hi), name  # inside the room
        assert run["reached"] and np.linalg.norm(pos[-1] - goal) < 0.1
        # The reported mean wall distance is the mean of the path's distances up to arrival.
        k = int(round(run["time_to_goal"] / data["dt"]))
        p = pos[: k + 1]
        d = np.min([segment_distance(p[:, :2], a, b) for a, b in side_walls(lo, hi)], axis=0)
        assert run["mean_wall_distance"] == pytest.approx(d.mean(), rel=1e-9)
    assert runs["capped"]["mean_wall_distance"] < 0.7 * runs["goal"]["mean_wall_distance"]

    printed = capsys.readouterr().out
    for name in runs:
        assert f"{runs[name]['mean_wall_distance']:.3f}" in printed


def test_demo_help_and_bad_inputs(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["demo", "--help"])
    assert exc.value.code == 0
    assert "--scene" in capsys.readouterr().out
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    assert main(["demo", "--out", str(blocker / "sub")]) == 2
    assert "--out" in capsys.readouterr().err
    assert main(["demo", "--scene", "moon", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "moon" in err and "lwall_hidden" in err
    assert main(["demo", "--jobs", "0", "--out", str(tmp_path)]) == 2
    assert "--jobs" in capsys.readouterr().err


def test_report_on_nothing_and_on_a_broken_file(tmp_path, capsys):
    assert main(["report", str(tmp_path)]) == 2
    assert "no */metrics.json" in capsys.readouterr().err
    (tmp_path / "s").mkdir()
    (tmp_path / "s" / "metrics.json").write_text('{"world": "world.json"}')
    assert main(["report", str(tmp_path)]) == 2
    assert "metrics.json" in capsys.readouterr().err
