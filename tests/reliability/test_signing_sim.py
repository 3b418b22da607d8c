"""MAVLink 2 signing end to end in simulated time: with the key on both sides the L-wall flight
flies; spoofed frames (believable ones: the vehicle's heartbeat in another mode, an ODOMETRY
somewhere else, a disarm, a setpoint into the wall) sent unsigned, signed with the wrong key,
or replayed (frames that really crossed the link earlier, older timestamps) are rejected by both
ends and counted one for one; the path is the unspoofed signed flight's to the bit; the key's
hex is in no event the daemon logs."""

from __future__ import annotations

import json
import random

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as M

from common.world import load_world
from guidance.obstacle_map import ObstacleMap
from protocol.mavlink import DropReason, MavlinkCodec
from service.daemon.core import DaemonCore, State
from service.sitl_flight import SimulatedLink, flight_config
from sitl.endpoint import SigningSetup
from sitl.simulator import Simulator

pytestmark = pytest.mark.slow

WORLD = load_world("lwall_cage")
OMAP = ObstacleMap.from_world(WORLD, resolution=0.1, vehicle_radius=0.35, surface_spacing=0.05)
KEY = bytes.fromhex("a3" * 8 + "5c" * 8 + "0f1e2d3c4b5a6978" * 2)
WRONG = bytes(32)
UNIX0 = 1.75e9  # the wall clock at boot both sides seed their signing timestamps from
STEP_S = 0.005


def spoofs(codec: MavlinkCodec, to: str) -> list[bytes]:
    mav = codec.mav
    if to == "daemon":  # as the vehicle (1, 1)
        msgs = [mav.heartbeat_encode(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4,
                                     M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0, M.MAV_STATE_ACTIVE),
                mav.odometry_encode(0, 1, 12, 5.0, 5.0, -1.0, [1.0, 0, 0, 0], *[0.0] * 6,
                                    [0.0] * 21, [0.0] * 21, 0, 0, 0)]
    else:  # as the companion (1, 191)
        msgs = [mav.command_long_encode(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 21196,
                                        0, 0, 0, 0, 0),
                mav.set_position_target_local_ned_encode(0, 1, 1, 1, 0x09F8, 4.0, 2.0, -1.0,
                                                         *[0.0] * 6, 0.0, 0.0)]
    return [codec.pack(m) for m in msgs]


def fly(attack: bool):
    sim = Simulator(WORLD, mocap=None, signing=SigningSetup(KEY, UNIX0))
    core = DaemonCore(flight_config(WORLD, [(WORLD.goal("hidden"), 0.0)], "odometry", None),
                      OMAP, plan_inline=True)
    core.link.codec.setup_signing(KEY, UNIX0)
    link = SimulatedLink(sim, core)
    heard: list[bytes] = []  # what the daemon received: replayed later
    receive = core.receive_mavlink

    def spy(data, now):
        heard.append(data)
        return receive(data, now)

    core.receive_mavlink = spy
    rng = random.Random(3)
    unsigned_v, unsigned_c = MavlinkCodec(1, 1), MavlinkCodec(1, 191)
    wrong_v, wrong_c = MavlinkCodec(1, 1), MavlinkCodec(1, 191)
    wrong_v.setup_signing(WRONG, UNIX0 + 30)
    wrong_c.setup_signing(WRONG, UNIX0 + 30)
    sent = {"unsigned": [0, 0], "bad_signature": [0, 0], "replayed": [0, 0]}  # [daemon, sitl]
    path = []
    while core.state is not State.HOLDING and sim.time < 60.0:
        link.advance(sim.time + STEP_S)
        path.append(sim.state.pos_ned.copy())
        if not attack or sim.time < 1.0:
            continue
        for kind, (cv, cc) in (("unsigned", (unsigned_v, unsigned_c)),
                               ("bad_signature", (wrong_v, wrong_c))):
            for d in spoofs(cv, "daemon"):
                receive(d, sim.time)  # past the spy: only the vehicle's own frames are replayed
                sent[kind][0] += 1
            for d in spoofs(cc, "sitl"):
                sim.receive_mavlink(d, SimulatedLink.PEER)
                sent[kind][1] += 1
        # replay: a frame the daemon accepted a while ago, and one it sent
        old = [d for d in heard[: max(len(heard) - 200, 0)] if len(d) > 12]
        if old:
            receive(rng.choice(old), sim.time)
            sent["replayed"][0] += 1
        mine = [d for t, d in link.sent if t < sim.time - 1.0]
        if mine:
            sim.receive_mavlink(rng.choice(mine), SimulatedLink.PEER)
            sent["replayed"][1] += 1
    return sim, core, np.array(path), sent


@pytest.fixture(scope="module")
def flights():
    return fly(False), fly(True)


def test_signed_flight_reaches_the_goal_and_spoofs_change_nothing(flights):
    (sim0, core0, path0, _), (sim, core, path, sent) = flights
    for s, c in ((sim0, core0), (sim, core)):
        assert c.state is State.HOLDING and "mission done" in c.reason
        assert s.collisions.count == 0 and s.autopilot.armed
        assert np.linalg.norm(s.state.pos_ned - WORLD.goal("hidden")) < 0.25
    assert len(path) == len(path0) and np.max(np.abs(path - path0)) < 1e-9
    assert sum(core0.link.codec.stats.dropped.values()) == 0  # no false rejection
    assert sum(sim0.endpoint.dropped.values()) == 0


def test_every_spoof_is_rejected_by_both_ends_and_counted_by_reason(flights):
    _, (sim, core, _, sent) = flights
    got_d, got_s = core.link.codec.stats.dropped, sim.endpoint.dropped
    print(f"\nsent [to the daemon, to the SITL]: {sent}")
    print(f"daemon dropped: { {r.value: n for r, n in got_d.items() if n} }")
    print(f"SITL dropped:   { {r.value: n for r, n in got_s.items() if n} }")
    for kind, reason in (("unsigned", DropReason.UNSIGNED),
                         ("bad_signature", DropReason.BAD_SIGNATURE),
                         ("replayed", DropReason.REPLAYED)):
        assert sent[kind][0] > 100 and sent[kind][1] > 100
        assert got_d[reason] == sent[kind][0], (kind, got_d)
        assert got_s[reason] == sent[kind][1], (kind, got_s)
    assert got_d[DropReason.CORRUPT] == got_s[DropReason.CORRUPT] == 0


def test_the_key_is_in_no_logged_event(flights):
    _, (_, core, _, _) = flights
    text = json.dumps(core.drain_events()) + json.dumps(core.events)
    assert KEY.hex() not in text.lower() and KEY.hex().upper() not in text


def test_a_frame_replayed_from_another_address_is_rejected_by_the_sitl():
    sim = Simulator(WORLD, mocap=None, signing=SigningSetup(KEY, UNIX0))
    companion = MavlinkCodec(1, 191)
    companion.setup_signing(KEY, UNIX0)
    frame = companion.pack(companion.mav.command_long_encode(
        1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0))
    sim.receive_mavlink(frame, "companion")
    sim.receive_mavlink(frame, "companion")  # the same address: replayed, dropped
    assert sim.endpoint.dropped[DropReason.REPLAYED] == 1
    sim.receive_mavlink(frame, "attacker")  # captured and sent again from elsewhere
    assert sim.endpoint.dropped[DropReason.REPLAYED] == 2
    # a fresh frame (a later timestamp) from the new address is the same stream moving on
    fresh = companion.pack(companion.mav.command_long_encode(
        1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0))
    sim.receive_mavlink(fresh, "attacker")
    assert sum(sim.endpoint.dropped.values()) == 2
    # each link signs with its own link_id (read back from the frames' signature blocks)
    link_ids = {}
    for data, peer in sim.mavlink_datagrams():
        verifier = MavlinkCodec(255, 190)
        verifier.setup_signing(KEY, UNIX0)
        assert verifier.parse(data), peer  # correctly signed
        link_ids.setdefault(peer, set()).add(data[-13])
    assert set(link_ids) == {"companion", "attacker"}
    assert all(len(ids) == 1 for ids in link_ids.values())
    assert link_ids["companion"] != link_ids["attacker"]


def test_an_old_timestamp_is_a_replay_only_under_our_key():
    """pymavlink refuses an old timestamp before it checks the hash; the codec tells a genuine
    frame sent again (replayed) from a spoofer whose clock is behind (bad_signature)."""
    rx, good, wrong = MavlinkCodec(1, 1), MavlinkCodec(1, 191), MavlinkCodec(1, 191)
    rx.setup_signing(KEY, UNIX0)
    good.setup_signing(KEY, UNIX0)
    wrong.setup_signing(WRONG, UNIX0 - 10)  # behind the genuine stream
    hb = M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)
    first = good.pack(hb)
    assert len(rx.parse(first)) == 1
    assert rx.parse(first) == [] and rx.stats.dropped[DropReason.REPLAYED] == 1
    assert rx.parse(wrong.pack(hb)) == []
    assert rx.stats.dropped[DropReason.BAD_SIGNATURE] == 1
    assert len(rx.parse(good.pack(hb))) == 1  # the genuine stream goes on
