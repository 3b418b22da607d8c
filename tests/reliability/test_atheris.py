"""Each atheris target (atheris_targets.py) for a bounded number of runs in its own process:
libFuzzer exits 0 only if no input raised anything but the decoder's named error."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("atheris")
pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[2]
RUNS = 20_000


@pytest.mark.parametrize("target", ["mavlink", "mavlink_signed", "vicon", "pointcloud2",
                                    "xyz_f32", "goal_command", "world", "config"])
def test_atheris_finds_no_unnamed_error(target):
    p = subprocess.run([sys.executable, "-m", "tests.reliability.atheris_targets", target,
                        f"-runs={RUNS}", "-max_total_time=60"], cwd=REPO, capture_output=True,
                       text=True, timeout=120)
    tail = "\n".join((p.stdout + p.stderr).splitlines()[-15:])
    assert p.returncode == 0, tail
    assert "Done" in p.stderr, tail  # libFuzzer finished its runs
