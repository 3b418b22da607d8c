"""The soak (benchmarks/bench_soak.py) for one minute: real processes back and forth between
two waypoints round the L-wall; the same targets as the ten-minute run (deadline misses, memory
growth after warm-up under 5 %, no growth in file descriptors or threads, no collision)."""

from __future__ import annotations

import pytest

from benchmarks.bench_soak import soak, verdict

pytestmark = [pytest.mark.network, pytest.mark.slow]


def test_one_minute_soak_meets_every_target():
    r = soak(1.0, progress=lambda s: None)
    print(f"\n{ {k: v for k, v in r.items() if k != 'samples'} }")
    assert r["daemon_exit"] == 0
    assert verdict(r) == []
