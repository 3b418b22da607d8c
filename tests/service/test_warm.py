"""``tacguide warm`` on a fresh numba cache: afterwards flights it never flew compile nothing.

Counted by numba itself (its ``numba:compile`` event fires on a cache miss only): a child
process on the warmed cache flies the guidance stack on worlds and cover modes the warm-up does
not use (crossfire in sight, the doorway in both, the box room in wall, the L-wall cage in none),
off its plan so that it replans, and a SITL vehicle; every kernel must load from the cache. The
failure it guards against: a kernel met first mid-flight (the corridor's repair in the box room)
stalled the daemon's ticks for 0.7 s and the box room's tactical flight cut the diagonal.
"""

import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[2]
WARM_TIMEOUT_S = 900.0  # cold: ~105 s here alone, ~3 min beside other work

FLY = """
import numpy as np
from numba.core import event
from common.world import load_world
from guidance.model import N_STATE, POS
from guidance.planner.cost import CoverMode
from guidance.stack import GuidanceStack, StackSettings
from service.daemon.build import with_cover
from sitl.simulator import Simulator

compiled = []
class Count(event.Listener):
    def on_start(self, ev):
        pass
    def on_end(self, ev):
        compiled.append(str(ev.data.get("dispatcher")))

with event.install_listener("numba:compile", Count()):
    for name, mode in (("crossfire", CoverMode.SIGHT), ("doorway", CoverMode.BOTH),
                       ("box_room_f450", CoverMode.WALL), ("lwall_cage", CoverMode.NONE)):
        w = load_world(name)
        goal = w.goal(sorted(w.goals)[0])
        stack = GuidanceStack(w, with_cover(StackSettings(), mode), observers=w.observers)
        x = np.zeros(N_STATE)
        x[POS] = w.start
        stack.tick(x, 0.0)
        stack.set_goal(goal, 0.0)
        for k in range(1, 25):  # along the straight line, not the plan: it replans
            x[POS] = w.start + (goal - w.start) * k / 25
            stack.tick(x, 0.1 * k)
    sim = Simulator(load_world("box_room_f450"), mocap=None)
    sim.warm_up()
    sim.advance(0.5)
print(len(compiled), compiled[:10])
"""


def _run(args, cache: Path, timeout: float):
    env = dict(os.environ, PYTHONPATH=str(REPO), NUMBA_CACHE_DIR=str(cache))
    return subprocess.run([sys.executable, *args], cwd=REPO, env=env, capture_output=True,
                          text=True, timeout=timeout)


@pytest.fixture(scope="module")
def warmed(tmp_path_factory):
    cache = tmp_path_factory.mktemp("numba-cache")
    return cache, _run(["-m", "service.cli", "warm"], cache, WARM_TIMEOUT_S)


def test_a_cold_warm_says_what_it_does_and_ends_ready(warmed):
    _, run = warmed
    assert run.returncode == 0, run.stderr[-2000:]
    assert "compiling kernels" in run.stderr  # the notice, then a line a second
    progress = [ln for ln in run.stderr.splitlines() if "kernels compiled" in ln]
    assert len(progress) >= 10, run.stderr[-2000:]
    assert "the guidance and SITL kernels are ready" in run.stdout


def test_after_it_flights_it_never_flew_compile_nothing(warmed):
    cache, run = warmed
    assert run.returncode == 0, run.stderr[-2000:]
    fly = _run(["-c", FLY], cache, 300.0)
    assert fly.returncode == 0, fly.stderr[-2000:]
    assert fly.stdout.split()[0] == "0", fly.stdout


def test_a_bad_world_or_configuration_is_named(tmp_path):
    for args, words in ((["--world", "no_such_world"], "no_such_world"),
                        (["--config", str(tmp_path / "missing.toml")], "missing.toml")):
        run = _run(["-m", "service.cli", "warm", *args], tmp_path, 60.0)
        assert run.returncode == 2, run.stderr
        assert run.stderr.startswith("tacguide: error:") and words in run.stderr
        assert len(run.stderr.strip().splitlines()) == 1, run.stderr
