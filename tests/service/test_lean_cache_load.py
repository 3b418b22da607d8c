"""service.lean_cache_load: a cached kernel loaded without numba's registry refresh gives the
same results, a compile inside the block still works, and the block restores numba.

Each check runs in fresh processes (the refresh happens once per process): one compiles a
small module with cache=True into a temporary NUMBA_CACHE_DIR, the next loads it.
"""

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]

KERNELS = '''
import numpy as np
from numba import njit


@njit(cache=True)
def cumulative(x):
    out = np.empty_like(x)  # allocates: the runtime (NRT) must be up
    s = 0.0
    for i in range(x.shape[0]):
        s += x[i]
        out[i] = s
    return out
'''

LOAD = '''
import sys
import numpy as np
from numba.core import caching, event
from service.lean_cache_load import available, lean_cache_loads
import kernels

compiled = []


class Seen(event.Listener):
    def on_start(self, ev):
        compiled.append(ev.data["dispatcher"].py_func.__name__)

    def on_end(self, ev):
        pass


original = caching.Cache.load_overload
with event.install_listener("numba:compile", Seen()), lean_cache_loads():
    assert caching.Cache.load_overload is not original
    got = kernels.cumulative(np.arange(5.0))
    skipped = "numba.np.random.generator_methods" not in sys.modules
    from numba import njit

    @njit
    def fresh(n):  # a compilation inside the block (numba's compiler refreshes for it)
        return np.arange(n).sum()

    total = fresh(10)
assert caching.Cache.load_overload is original
print(available(), got.tolist(), "cumulative" in compiled, "fresh" in compiled, skipped, total)
'''


def _run(code: str, tmp: Path) -> str:
    env = dict(os.environ, PYTHONPATH=f"{REPO}{os.pathsep}{tmp}", NUMBA_CACHE_DIR=str(tmp / "c"))
    res = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], cwd=tmp, env=env,
                         capture_output=True, text=True, timeout=300)  # fmt: skip
    assert res.returncode == 0, res.stderr
    return res.stdout.strip()


def test_a_cache_hit_skips_the_refresh_and_gives_the_same_result(tmp_path):
    (tmp_path / "kernels.py").write_text(KERNELS)
    first = _run("import numpy as np, kernels; print(kernels.cumulative(np.arange(5.0)).tolist())",
                 tmp_path)  # fmt: skip
    assert first == str(np.cumsum(np.arange(5.0)).tolist())
    # the stored kernel loads (no compile event for it), without the registries' modules, with
    # the cumulative sum numpy computes; the fresh function compiles and sums 0..9
    assert _run(LOAD, tmp_path) == f"True {first} False True True 45"

