"""``tacguide corridor``: prints the region, draws it, and reports failures by exit status.

(Kept with the corridor tests: the command is a thin shell over ``generate_region``.)
"""

import re

import numpy as np

from service.cli import main


def test_command_prints_a_region_that_contains_the_position_and_draws_it(tmp_path, capsys):
    png = tmp_path / "region.png"
    rc = main(
        [
            "corridor",
            "--world",
            "lwall_cage",
            "--position",
            "6.8,3.8,-1",
            "--method",
            "sdp",
            "--png",
            str(png),
        ]
    )
    out = capsys.readouterr().out
    assert rc == 0
    assert png.stat().st_size > 10_000 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = re.findall(r"([+-]\d+\.\d+) x ([+-]\d+\.\d+) y ([+-]\d+\.\d+) z <= ([+-]\d+\.\d+)", out)
    A = np.array([[float(v) for v in r[:3]] for r in rows])
    b = np.array([float(r[3]) for r in rows])
    assert len(rows) == int(re.search(r"region: (\d+) planes", out).group(1))
    assert np.all(A @ [6.8, 3.8, -1.0] < b)  # the printed rows hold the position
    # The floor (z = 0, a bound, not an obstacle) holds the centre a radius above it.
    assert np.all(A @ [6.8, 3.8, -0.26] <= b) and np.any(A @ [6.8, 3.8, -0.24] > b)


def test_command_failure_and_bad_arguments_exit_codes(capsys):
    assert main(["corridor", "--world", "lwall_cage", "--position", "6.2,3.8,-1"]) == 1
    assert "obstacle_in_vehicle" in capsys.readouterr().out
    assert main(["corridor", "--world", "lwall_cage", "--position", "6.2,3.8"]) == 2
    assert "--position" in capsys.readouterr().err
    assert main(["corridor", "--world", "no_such_world", "--position", "1,1,-1"]) == 2
