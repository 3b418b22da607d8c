"""The SITL's process loop (service/sitl_runner.py) keeps nothing it does not send: with no
--mocap destination the simulator's motion-capture frames are still taken every turn, so its
delay line holds only the frames in flight (at most rate x latency + 1), not every frame since
boot (the soak's linear ~21 kB/s). Reference: the emitter's own counts, captured = delivered +
dropped + in flight."""

from __future__ import annotations

import asyncio

import pytest

from common.world import load_world
from service.sitl_runner import parse_udp_url, run_sitl
from sitl.mocap import MocapConfig
from sitl.simulator import Simulator
from tests.reliability.procs import free_port

pytestmark = pytest.mark.network


def test_mocap_frames_with_no_destination_do_not_pile_up():
    cfg = MocapConfig()
    sim = Simulator(load_world("lwall_cage"), mocap=cfg)
    sim.warm_up()
    url = parse_udp_url(f"udpout:127.0.0.1:{free_port()}")
    summary = asyncio.run(asyncio.wait_for(
        run_sitl(sim, [url], None, speed=10.0, duration=3.0, status=lambda line: None), 30.0))
    m = sim.mocap
    captured = m._captures  # since the last re-phase; the delay line's own totals:
    in_flight = len(m._faults)
    assert summary.sim_time >= 3.0 - 1e-6 and captured > 0
    assert m._faults.delivered + m._faults.dropped + in_flight >= 3.0 * cfg.rate_hz - 2
    assert in_flight <= cfg.rate_hz * (cfg.faults.latency_s + cfg.faults.jitter_s) + 1
    assert summary.mocap_sent == 0
