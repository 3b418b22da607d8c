"""The simulated Vicon stream and the seeded link faults."""

import math

import numpy as np
import pytest

from common.rotations import quat_to_matrix
from common.world import MocapFrame, load_world
from protocol.vicon import decode_frame, object_to_pose
from sitl.faults import FaultConfig, LinkFaults
from sitl.mocap import MocapConfig, MocapEmitter
from sitl.types import VehicleState

ROOM = load_world("lwall_cage").mocap  # ENU room, origin mid-cage
Q = np.array([math.cos(0.3), 0.0, 0.0, math.sin(0.3)])  # yaw 0.6 rad
STATE = VehicleState(pos_ned=np.array([7.0, 2.0, -1.0]), q_wxyz=Q)


def run(emitter: MocapEmitter, seconds: float, dt: float = 0.001):
    """Drive the emitter like the simulator does; returns (arrival time, datagram) pairs."""
    out, t = [], 0.0
    for k in range(int(round(seconds / dt))):
        t = k * dt
        if emitter.capture_due(t):
            emitter.capture(STATE, t)
        out += [(t, d) for d in emitter.datagrams_due(t)]
    return out


def test_rate_latency_and_frame_numbers():
    cfg = MocapConfig(rate_hz=100.0, faults=FaultConfig(latency_s=0.02))
    got = run(MocapEmitter(ROOM, cfg, seed=1), 1.0)
    frames = [decode_frame(d) for _, d in got]
    numbers = [f.frame_number for f in frames]
    assert numbers == list(range(len(numbers))) and len(numbers) in (98, 99)  # 1 s minus latency
    # Frame n is captured at n / rate and arrives latency later (to the 1 ms step).
    for (t, _), n in zip(got, numbers, strict=True):
        assert t == pytest.approx(n / 100.0 + 0.02, abs=1.01e-3)


def test_pose_in_the_room_frame_decodes_back_to_ned_with_the_configured_noise():
    cfg = MocapConfig(pos_noise_m=0.002, rot_noise_rad=0.01, faults=FaultConfig())
    got = run(MocapEmitter(ROOM, cfg, seed=2), 4.0)
    poses = [object_to_pose(decode_frame(d).objects[0], ROOM) for _, d in got]
    err = np.array([p - STATE.pos_ned for p, _ in poses])
    assert np.abs(err.mean(axis=0)).max() < 0.0005  # unbiased
    np.testing.assert_allclose(err.std(axis=0), 0.002, rtol=0.15)
    r_true = quat_to_matrix(Q)
    angles = [np.arccos(np.clip((np.trace(r_true.T @ quat_to_matrix(q)) - 1) / 2, -1, 1))
              for _, q in poses]
    # The error rotation's angle of a 3-D Gaussian rotation vector: mean sigma * sqrt(8 / pi).
    assert np.mean(angles) == pytest.approx(0.01 * math.sqrt(8 / math.pi), rel=0.15)
    raw = decode_frame(got[0][1]).objects[0]
    assert raw.name == "tacguide"
    # Room frame: ENU about the origin, in millimetres (noise aside).
    expected_mm = ROOM.ned_to_room(STATE.pos_ned) * 1000
    np.testing.assert_allclose(raw.trans_mm, expected_mm, atol=10.0)


def test_dropouts_are_seeded_and_frame_numbers_keep_counting():
    cfg = MocapConfig(rate_hz=200.0, faults=FaultConfig(loss=0.2))
    a = run(MocapEmitter(ROOM, cfg, seed=5), 2.0)
    b = run(MocapEmitter(ROOM, cfg, seed=5), 2.0)
    assert [d for _, d in a] == [d for _, d in b]  # deterministic
    numbers = [decode_frame(d).frame_number for _, d in a]
    assert numbers == sorted(numbers) and numbers[-1] >= 398
    lost = 1 - len(numbers) / (numbers[-1] + 1)
    assert lost == pytest.approx(0.2, abs=0.06)


def test_link_faults_loss_latency_and_jitter():
    f = LinkFaults(FaultConfig(loss=0.1, latency_s=0.05, jitter_s=0.02), seed=3)
    for i in range(2000):
        f.push(i, i * 0.001)
    assert f.pop_due(0.0499) == []
    delivered = f.pop_due(100.0)
    assert f.dropped + len(delivered) == 2000
    assert f.dropped / 2000 == pytest.approx(0.1, abs=0.02)
    g = LinkFaults(FaultConfig(latency_s=0.05, jitter_s=0.02), seed=3)
    for i in range(200):
        g.push(i, 0.0)
    times = []
    for k in range(100):
        t = k * 0.001
        times += [t] * len(g.pop_due(t))
    assert min(times) >= 0.05 - 1e-12 and max(times) <= 0.07 + 1e-3 and len(times) == 200
    with pytest.raises(ValueError, match="loss"):
        FaultConfig(loss=1.5)


def test_ned_room_with_offset_origin():
    room = MocapFrame(origin_ned=np.array([1.0, 1.0, 0.0]))
    got = run(MocapEmitter(room, MocapConfig(pos_noise_m=0, rot_noise_rad=0,
                                             faults=FaultConfig()), seed=0), 0.05)
    obj = decode_frame(got[0][1]).objects[0]
    np.testing.assert_allclose(obj.trans_mm, [6000.0, 1000.0, -1000.0])
