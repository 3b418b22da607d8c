"""100,000 junk datagrams to the SITL's port and 100,000 to the daemon's during the L-wall flight
to the hidden goal, in simulated time (tests/reliability/junk.py makes them, by kind).

The reference is the same flight with no junk: the simulation is deterministic, so if every
junk datagram was refused and changed nothing, the vehicle's path is the clean flight's to the
last bit. Each kind is accounted for in the receivers' own counters: the codec's drops by reason
(protocol/mavlink.py LinkStats), the companion's ``foreign``, the pose source's refusals.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from common.world import load_world
from guidance.obstacle_map import ObstacleMap
from protocol.mavlink import DropReason
from service.daemon.core import DaemonCore, State
from service.sitl_flight import SimulatedLink, flight_config
from sitl.simulator import Simulator
from tests.reliability.junk import KINDS, Junk

pytestmark = pytest.mark.slow

WORLD = load_world("lwall_cage")
OMAP = ObstacleMap.from_world(WORLD, resolution=0.1, vehicle_radius=0.35, surface_spacing=0.05)
N_JUNK = 100_000  # datagrams to each side
STEP_S = 0.005
FLIGHT_LIMIT_S = 60.0  # simulated s from the floor to holding at the goal


def _fly(junk_per_step: int, seed: int = 7):
    sim = Simulator(WORLD, mocap=None)
    core = DaemonCore(flight_config(WORLD, [(WORLD.goal("hidden"), 0.0)], "odometry", None),
                      OMAP, plan_inline=True)
    link = SimulatedLink(sim, core)
    to_vehicle, to_daemon = Junk(seed, "vehicle"), Junk(seed + 1, "companion")
    per_kind = {k: {"daemon": {}, "sitl": {}} for k in KINDS}
    path = []
    sent = 0

    def delta(before: dict, after: dict) -> dict:
        return {k: after[k] - before[k] for k in after if after[k] != before[k]}

    def daemon_counts() -> dict:
        c = core.link
        out = {r.value: n for r, n in c.codec.stats.dropped.items()}
        out.update(accepted=c.codec.stats.received, foreign=c.foreign,
                   pose_refused=sum(c.pose_source.refused.values()))
        return out

    def sitl_counts() -> dict:
        out = {r.value: n for r, n in sim.endpoint.dropped.items()}
        out["accepted"] = sum(k.codec.stats.received for k in sim.endpoint.links.values())
        return out

    def tally(side: str, kind: str, before: dict, after: dict) -> None:
        for k, n in delta(before, after).items():
            per_kind[kind][side][k] = per_kind[kind][side].get(k, 0) + n

    t_wall = time.perf_counter()
    while core.state is not State.HOLDING and sim.time < FLIGHT_LIMIT_S:
        link.advance(sim.time + STEP_S)
        path.append(sim.state.pos_ned.copy())
        if sent >= N_JUNK or core.state is State.WAITING_FOR_LINK:
            continue
        for _ in range(min(junk_per_step, N_JUNK - sent)):
            kind, data = to_daemon.next()
            before = daemon_counts()
            core.receive_mavlink(data, sim.time)
            tally("daemon", kind, before, daemon_counts())
            kind, data = to_vehicle.next()
            before = sitl_counts()
            sim.receive_mavlink(data, SimulatedLink.PEER)  # from the companion's own address
            tally("sitl", kind, before, sitl_counts())
            sent += 1
    return sim, core, np.array(path), per_kind, sent, time.perf_counter() - t_wall


@pytest.fixture(scope="module")
def flights():
    clean = _fly(0)
    junk = _fly(60)  # 60 a side every 5 ms: 12,000 datagrams/s each way
    return clean, junk


def test_the_flight_completes_unchanged_under_100k_junk_datagrams_each_way(flights):
    (sim0, core0, path0, _, _, _), (sim, core, path, per_kind, sent, wall) = flights
    assert sent == N_JUNK
    assert core.state is State.HOLDING and "mission done" in core.reason
    assert sim.collisions.count == 0
    assert np.linalg.norm(sim.state.pos_ned - WORLD.goal("hidden")) < 0.25
    # the junk changed nothing: the clean flight's path, step for step
    assert len(path) == len(path0)
    assert np.max(np.abs(path - path0)) < 1e-9
    print(f"\n{sent} junk datagrams each way in {wall:.1f} s wall; flight "
          f"{len(path) * STEP_S:.1f} s simulated, identical to the clean one")
    for kind in KINDS:
        print(f"  {kind:12s} daemon {per_kind[kind]['daemon']}  sitl {per_kind[kind]['sitl']}")


def _total(side: dict, *keys: str) -> int:
    return sum(side.get(k, 0) for k in keys)


def test_every_junk_datagram_is_counted_by_kind(flights):
    _, (_, core, _, per_kind, _, _) = flights
    drops = [r.value for r in DropReason]
    for side, gen_kinds in (("daemon", KINDS), ("sitl", KINDS)):
        for kind in gen_kinds:
            c = per_kind[kind][side]
            if kind in ("truncated", "bad_crc", "bad_length"):
                # a broken frame of a known message: dropped as corrupt, nothing accepted
                assert c.get("accepted", 0) == 0 and c.get("corrupt", 0) > 0, (side, kind, c)
            elif kind == "unknown_id":
                assert c.get("accepted", 0) == 0 and c.get("unknown_id", 0) > 0, (side, kind, c)
            elif kind == "random":
                assert _total(c, *drops) > 0, (side, kind, c)
    d = {k: per_kind[k]["daemon"] for k in KINDS}
    # the daemon: another system's messages counted as foreign, one each; NaN / bad-frame
    # ODOMETRY from the vehicle's identity refused by the pose source, one each
    assert d["foreign"]["foreign"] == d["foreign"]["accepted"] > 0
    for kind in ("nan_fields", "absurd_mask"):
        assert d[kind]["pose_refused"] == d[kind]["accepted"] > 0
    # the SITL: valid frames are accepted by the codec and refused by the handlers (the path
    # is the clean one); nothing of the corrupt kinds went through
    s = {k: per_kind[k]["sitl"] for k in KINDS}
    for kind in ("nan_fields", "absurd_mask", "foreign"):
        assert s[kind]["accepted"] > 0
    assert core.link.codec.stats.dropped[DropReason.UNSIGNED] == 0  # no signing here
