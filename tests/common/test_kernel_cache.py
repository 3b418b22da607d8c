"""cache=True keeps working with the named kernel structures: a second process loads every
entry kernel from numba's disk cache and compiles none (a NamedTuple, record or carrier type
that did not pickle would recompile in every process, or fail to load)."""

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

SCRIPT = """
import json
import numpy as np
from common.structs import carry
from guidance.fmpc import FastMPC
from guidance.fmpc.examples import random_quadrotor_problem
from guidance.fmpc.newton import solve_from
from guidance.planner import make_graph
from guidance.planner.search_kernel import astar_run
from guidance.planner.astar import astar
from sitl.params import load_vehicle
from sitl.physics import QuadrotorPhysics, physics_step
from tests.guidance.test_planner_search import GOAL, START, config, small_map

problem, x0 = random_quadrotor_problem(0, T=6)
solver = FastMPC(problem)
solver.solve(x0)
solver.solve(x0)
sim = QuadrotorPhysics(load_vehicle("f450"))
sim.step(np.full(4, 0.5), 0.002)
graph = make_graph(small_map(), START, GOAL, config())
astar(graph)
kernels = {"solve_from": solve_from, "carry": carry,
           "physics_step": physics_step, "astar_run": astar_run}
print(json.dumps({k: [sum(f.stats.cache_hits.values()), sum(f.stats.cache_misses.values())]
                  for k, f in kernels.items()}))
"""


def _run() -> dict:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    out = subprocess.run([sys.executable, "-c", SCRIPT], cwd=ROOT, env=env, capture_output=True,
                         text=True, timeout=900, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_a_warm_process_compiles_no_entry_kernel():
    _run()  # fills the cache if it is cold
    stats = _run()
    for name, (hits, misses) in stats.items():
        assert misses == 0 and hits >= 1, f"{name}: {hits} cache hits, {misses} misses"
