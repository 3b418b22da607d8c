"""One-shot start-up: what ``tacguide plan`` / ``corridor`` import, and the compile notice.

The notice is checked against numba itself: a function compiled inside the block (a real cache
miss) must produce the line, a block that compiles nothing must not, and a cold ``tacguide
plan`` (fresh NUMBA_CACHE_DIR, ~10 s of compilation) must say so while a warm one stays quiet.
"""

import io
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

from service.compile_notice import MESSAGE, compile_notice

REPO = Path(__file__).resolve().parents[2]
PLAN = ["plan", "--world", "lwall_cage", "--goal-name", "hidden"]
CORRIDOR = ["corridor", "--world", "lwall_cage", "--position", "6.8,3.8,-1"]


def _python(code: str, env: dict | None = None, timeout: float = 300.0):
    env = dict(os.environ, PYTHONPATH=str(REPO), **(env or {}))
    return subprocess.run(
        [sys.executable, "-c", code], cwd=REPO, env=env, capture_output=True, text=True,
        timeout=timeout,
    )  # fmt: skip


def _fresh_function():
    from numba import njit

    @njit  # uncached and new: calling it is a compilation
    def f(x):
        s = 0.0
        for i in range(x.shape[0]):
            s += x[i] * x[i]
        return s

    return f


def test_notice_printed_once_when_numba_compiles_inside_the_block():
    import numpy as np

    out = io.StringIO()
    f = _fresh_function()
    with compile_notice("plan", after=0.0, stream=out):
        assert f(np.arange(3.0)) == 5.0
        time.sleep(0.2)  # the watcher prints while the block still runs
    assert out.getvalue() == f"tacguide plan: {MESSAGE}\n"


def test_after_the_notice_a_line_every_period_until_the_block_ends():
    import numpy as np

    out = io.StringIO()
    f = _fresh_function()
    with compile_notice("plan", after=0.0, stream=out, every=0.1):
        f(np.arange(3.0))
        time.sleep(0.45)  # a long block after the compile: never silent beyond ``every``
    lines = out.getvalue().splitlines()
    assert lines[0] == f"tacguide plan: {MESSAGE}"
    assert len(lines) >= 3 and all("kernels compiled" in line for line in lines[1:])
    assert MESSAGE not in "".join(lines[1:])  # the notice itself is said once


def test_no_notice_without_compilation_or_before_the_delay():
    import numpy as np

    out = io.StringIO()
    with compile_notice("plan", after=0.01, stream=out):
        time.sleep(0.3)  # slow, but nothing compiles
    f = _fresh_function()
    t0 = time.monotonic()
    with compile_notice("plan", after=60.0, stream=out):
        f(np.arange(3.0))  # compiles, but the block ends long before 60 s
    assert time.monotonic() - t0 < 30.0  # leaving the block does not wait out the delay
    assert out.getvalue() == ""


# Never on the way of a plan or a corridor: solvers, drawing, I/O stacks, the other commands.
NEVER = ("cvxpy", "clarabel", "osqp", "matplotlib", "zenoh", "pymavlink", "service.commands.fly",
         "service.commands.run", "guidance.fmpc", "guidance.stack")


@pytest.mark.parametrize(
    ("argv", "never"),
    [
        (PLAN, (*NEVER, "scipy.ndimage", "scipy.spatial", "scipy.linalg", "numba.np.arraymath",
                "numba.np.random.generator_methods", "guidance.planner.lpastar",
                "guidance.corridor", "guidance.visibility.exposure", "guidance.visibility.smooth")),
        ([*PLAN, "--observer", "7,1,-1.5"], (*NEVER, "guidance.planner.lpastar",
                                             "guidance.corridor")),
        (CORRIDOR, (*NEVER, "scipy.ndimage", "guidance.planner.plan", "guidance.visibility")),
    ],
    ids=["plan", "plan-observer", "corridor"],
)  # fmt: skip
def test_one_shot_commands_import_only_what_they_use(argv, never):
    code = (
        f"import sys; from service.cli import main; rc = main({argv!r}); "
        f"print(rc, sorted(m for m in {never!r} if m in sys.modules))"
    )
    # what a warm command imports (a cold one also loads numba's compiler): run it once first,
    # which fills the cache if this checkout's is cold
    for _ in range(2):
        res = _python(code)
        assert res.returncode == 0, res.stderr
    assert res.stdout.splitlines()[-1] == "0 []"


def test_lazy_packages_give_the_same_objects_as_their_modules():
    import guidance.visibility.exposure  # noqa: F401  the submodule first: the name stays the function
    from guidance import corridor, planner, visibility
    from guidance.corridor.generate import generate_region
    from guidance.planner.plan import plan
    from guidance.planner.refine import refine
    from guidance.visibility.exposure import exposure
    from guidance.visibility.field import Visibility

    assert planner.plan is plan and planner.refine is refine  # not the submodules
    assert visibility.exposure is exposure and visibility.Visibility is Visibility
    assert corridor.generate_region is generate_region
    assert set(visibility.__all__) <= set(dir(visibility))
    assert set(planner.__all__) <= set(dir(planner))
    with pytest.raises(AttributeError):
        planner.no_such_name  # noqa: B018


@pytest.mark.slow
def test_cold_plan_says_it_compiles_and_a_warm_one_does_not(tmp_path):
    run = f"from service.cli import main; raise SystemExit(main({PLAN!r}))"
    cold = _python(run, env={"NUMBA_CACHE_DIR": str(tmp_path)}, timeout=600.0)
    assert cold.returncode == 0, cold.stderr
    assert cold.stderr.count(MESSAGE) == 1
    assert cold.stdout.startswith("plan: ")
    warm = _python(run, env={"NUMBA_CACHE_DIR": str(tmp_path)}, timeout=600.0)
    assert warm.returncode == 0, warm.stderr
    assert MESSAGE not in warm.stderr
    timing = re.compile(r"in [0-9.]+ ms")  # the same plan, but not in the same time
    assert timing.sub("", warm.stdout) == timing.sub("", cold.stdout)


def test_console_plan_flushes_its_output_and_files_before_the_fast_exit(tmp_path):
    out = tmp_path / "plan.json"
    res = subprocess.run(
        [sys.executable, "-m", "service.cli", *PLAN, "--json", str(out)], cwd=REPO,
        env=dict(os.environ, PYTHONPATH=str(REPO)), capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert res.stdout.startswith("plan: ")
    data = json.loads(out.read_text())  # complete: the file was closed before os._exit
    assert data["plan"]["status"] == "ok" and len(data["plan"]["samples"]) > 10
    bad = subprocess.run(
        [sys.executable, "-m", "service.cli", "plan", "--world", "lwall_cage", "--goal", "1,2"],
        cwd=REPO, env=dict(os.environ, PYTHONPATH=str(REPO)), capture_output=True, text=True,
        timeout=300,
    )  # fmt: skip
    assert bad.returncode == 2 and "--goal" in bad.stderr
