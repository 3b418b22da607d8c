"""Property-based fuzzing of every decoder: each either returns a value or raises its own named
error (a ProtocolError / WorldError / VehicleError / ConfigError subclass), never anything else.

Inputs are random bytes and, more usefully, valid encodings mutated (bytes flipped, cut,
spliced, lengths and counts rewritten), so the fuzzing reaches past the first length check.
The reference for "handled" is the error family each module documents; the reference for a
decoded value is the encoder it came from (a round trip of an unmutated encoding).
"""

from __future__ import annotations

import json
import math
import struct

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as M

from common.vehicle import VehicleError, load_vehicle, parse_vehicle
from common.world import WorldError, load_world, parse_world
from protocol.errors import ProtocolError
from protocol.goal_command import GoalCommandError, parse_goal_command
from protocol.map_payload import MapPayloadError, PayloadKind, decode_map_payload
from protocol.mavlink import DropReason, MavlinkCodec
from protocol.odometry import OdometryError, decode_odometry
from protocol.pointcloud import (
    PointCloudError,
    decode_pointcloud2,
    decode_xyz_f32,
    encode_pointcloud2,
)
from protocol.setpoints import (
    AttitudeSetpoint,
    SetpointRejected,
    TrajectorySetpoint,
    decode_attitude_target,
    decode_position_target,
)
from protocol.vicon import ViconError, ViconFrame, ViconObject, decode_frame, encode_frame
from service.daemon.config import ConfigError, DaemonConfig, load_config, to_toml

FUZZ = settings(max_examples=400, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow])
KEY = bytes(range(32))

# ------------------------------------------------------------------ mutation of valid bytes
mutations = st.lists(st.tuples(st.sampled_from(["flip", "cut", "insert", "set", "dup"]),
                               st.integers(0, 10_000), st.integers(0, 255)),
                     min_size=0, max_size=6)


def mutate(data: bytes, ops) -> bytes:
    b = bytearray(data)
    for op, pos, val in ops:
        i = pos % (len(b) + 1)
        if op == "flip" and b:
            b[i % len(b)] ^= 1 << (val % 8)
        elif op == "cut":
            b = b[:i]
        elif op == "insert":
            b[i:i] = bytes([val])
        elif op == "set" and b:
            b[i % len(b)] = val
        elif op == "dup":
            b = b[:i] + b
    return bytes(b)


floats = st.floats(allow_nan=True, allow_infinity=True, width=32)


# ------------------------------------------------------------------ MAVLink framing and signing
def _frames(codec: MavlinkCodec, draw) -> bytes:
    mav = codec.mav
    f = [draw(floats) for _ in range(16)]
    msgs = [
        mav.heartbeat_encode(draw(st.integers(0, 255)), draw(st.integers(0, 255)),
                             draw(st.integers(0, 255)), draw(st.integers(0, 2**32 - 1)),
                             draw(st.integers(0, 255))),
        mav.set_position_target_local_ned_encode(0, 1, 1, draw(st.integers(0, 255)),
                                                 draw(st.integers(0, 65535)), *f[:11]),
        mav.odometry_encode(0, draw(st.integers(0, 255)), draw(st.integers(0, 255)),
                            *f[:3], f[3:7], *f[7:13], [0.0] * 21, [0.0] * 21, 0, 0, 0),
        mav.command_long_encode(1, 1, draw(st.integers(0, 65535)), 0, *f[:7]),
    ]
    return b"".join(codec.pack(m) for m in draw(st.lists(st.sampled_from(msgs), min_size=1,
                                                         max_size=3)))


@FUZZ
@given(st.data(), mutations, st.booleans())
def test_mavlink_parse_never_raises_and_counts_every_rejected_frame(data, ops, signed):
    tx, rx = MavlinkCodec(1, 1), MavlinkCodec(255, 190)
    if signed:
        tx.setup_signing(KEY, 1.7e9)
        rx.setup_signing(KEY, 1.7e9)
    raw = _frames(tx, data.draw)
    junk = mutate(raw, ops)
    msgs = rx.parse(junk)
    drops = sum(rx.stats.dropped.values())
    assert rx.stats.received == len(msgs)
    if junk == raw:  # unmutated: everything accepted, nothing dropped
        assert drops == 0 and len(msgs) == tx.stats.sent
    for m in msgs:  # whatever passed was packed by tx, with tx's identity
        assert (m.get_srcSystem(), m.get_srcComponent()) == (1, 1) or not signed


@FUZZ
@given(st.binary(max_size=600), st.booleans())
def test_mavlink_parse_of_random_bytes_never_raises(blob, signed):
    rx = MavlinkCodec(255, 190)
    if signed:
        rx.setup_signing(KEY, 1.7e9)
    msgs = rx.parse(blob)
    assert rx.stats.received == len(msgs)
    if signed:
        assert not msgs  # nobody without the key gets anything through


@FUZZ
@given(st.data())
def test_unsigned_wrong_key_and_replayed_frames_are_rejected_by_kind(data):
    tx, rx = MavlinkCodec(1, 1), MavlinkCodec(255, 190)
    rx.setup_signing(KEY, 1.7e9)
    plain = _frames(tx, data.draw)
    n = tx.stats.sent
    assert rx.parse(plain) == [] and rx.stats.dropped[DropReason.UNSIGNED] == n
    bad = MavlinkCodec(1, 1)
    bad.setup_signing(bytes(32), 1.7e9)
    assert rx.parse(_frames(bad, data.draw)) == []
    assert rx.stats.dropped[DropReason.BAD_SIGNATURE] == bad.stats.sent
    good = MavlinkCodec(1, 1)
    good.setup_signing(KEY, 1.7e9)
    frame = _frames(good, data.draw)
    assert len(rx.parse(frame)) == good.stats.sent
    assert rx.parse(frame) == []  # the same frames again: replayed
    assert rx.stats.dropped[DropReason.REPLAYED] == good.stats.sent


# ------------------------------------------------------------------ ODOMETRY and setpoints
@FUZZ
@given(st.lists(floats, min_size=13, max_size=13), st.integers(0, 255), st.integers(0, 255),
       st.integers(0, 2**64 - 1))
def test_odometry_decodes_or_raises_odometry_error(f, frame, child, usec):
    mav = MavlinkCodec(1, 1).mav
    msg = mav.odometry_encode(usec, frame, child, *f[:3], f[3:7], *f[7:13], [0.0] * 21,
                              [0.0] * 21, 0, 0, 0)
    try:
        odo = decode_odometry(msg)
    except OdometryError:
        return
    assert np.all(np.isfinite(odo.pos_ned)) and np.all(np.isfinite(odo.vel_ned))
    assert abs(np.linalg.norm(odo.q_wxyz) - 1.0) < 1e-9


@FUZZ
@given(st.lists(floats, min_size=11, max_size=11), st.integers(0, 255), st.integers(0, 65535),
       st.floats(-10, 10))
def test_position_target_decodes_or_is_rejected_as_a_value(f, frame, mask, yaw_now):
    msg = MavlinkCodec(1, 1).mav.set_position_target_local_ned_encode(0, 1, 1, frame, mask, *f)
    out = decode_position_target(msg, yaw_now)  # never raises: a rejection is a value
    assert isinstance(out, TrajectorySetpoint | SetpointRejected)
    if isinstance(out, TrajectorySetpoint):
        for v in (out.pos_ned, out.vel_ned, out.acc_ned):
            assert not np.any(np.isinf(v))  # finite or NaN ("not controlled")


@FUZZ
@given(st.lists(floats, min_size=8, max_size=8), st.integers(0, 255))
def test_attitude_target_decodes_or_is_rejected_as_a_value(f, mask):
    msg = MavlinkCodec(1, 1).mav.set_attitude_target_encode(0, 1, 1, mask, f[:4], *f[4:8])
    out = decode_attitude_target(msg)
    assert isinstance(out, AttitudeSetpoint | SetpointRejected)
    if isinstance(out, AttitudeSetpoint):
        assert 0.0 <= out.thrust <= 1.0


# ------------------------------------------------------------------ Vicon
def _vicon(draw) -> bytes:
    objs = [ViconObject(draw(st.text(alphabet="abcxyz_", max_size=8)),
                        tuple(draw(st.floats(-1e4, 1e4)) for _ in range(3)),
                        tuple(draw(st.floats(-4, 4)) for _ in range(3)))
            for _ in range(draw(st.integers(0, 3)))]
    return encode_frame(ViconFrame(draw(st.integers(0, 2**32 - 1)), tuple(objs)))


@FUZZ
@given(st.data(), mutations)
def test_vicon_decodes_or_raises_vicon_error(data, ops):
    raw = _vicon(data.draw)
    junk = mutate(raw, ops)
    try:
        frame = decode_frame(junk)
    except ViconError:
        assert junk != raw
        return
    if junk == raw:  # the round trip: the same bytes again
        assert encode_frame(frame) == raw


# ------------------------------------------------------------------ PointCloud2, xyz_f32, maps
def _cloud_points(draw) -> np.ndarray:
    n = draw(st.integers(0, 20))
    return np.array([[draw(floats) for _ in range(3)] for _ in range(n)]).reshape(-1, 3)


def _rewrite_u32(data: bytes, at: int, value: int) -> bytes:
    if at + 4 > len(data):
        return data
    return data[:at] + struct.pack("<I", value) + data[at + 4:]


@FUZZ
@given(st.data(), mutations, st.integers(0, 200), st.integers(0, 2**32 - 1))
def test_pointcloud2_decodes_or_raises_pointcloud_error(data, ops, at, value):
    pts = _cloud_points(data.draw)
    raw = encode_pointcloud2(pts, stamp=1.5)
    junk = mutate(raw, ops)
    if data.draw(st.booleans()):  # a count or a step rewritten, aligned as CDR's u32 are
        junk = _rewrite_u32(junk, 4 + 4 * (at % 60), value)
    try:
        cloud = decode_pointcloud2(junk, max_points=10_000)
    except PointCloudError:
        assert junk != raw
        return
    assert np.all(np.isfinite(cloud.points))
    if junk == raw:
        keep = np.all(np.isfinite(pts.astype(np.float32)), axis=1)
        np.testing.assert_array_equal(cloud.points, pts.astype(np.float32)[keep])


@FUZZ
@given(st.binary(max_size=400), st.sampled_from(list(PayloadKind)), st.integers(0, 50))
def test_map_payload_decodes_or_raises_map_payload_error(blob, kind, max_points):
    try:
        cloud = decode_map_payload(blob, kind, max_points)
    except MapPayloadError:
        return
    assert len(cloud.points) <= max_points and np.all(np.isfinite(cloud.points))


@FUZZ
@given(st.binary(max_size=400))
def test_xyz_f32_decodes_or_raises_pointcloud_error(blob):
    try:
        pts = decode_xyz_f32(blob)
    except PointCloudError:
        assert len(blob) % 12
        return
    assert pts.shape[1] == 3 and np.all(np.isfinite(pts))


# ------------------------------------------------------------------ goal commands
json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-10**30, 10**30) | st.floats() | st.text(max_size=8),
    lambda kids: st.lists(kids, max_size=4) | st.dictionaries(
        st.sampled_from(["goal", "waypoints", "hold", "land", "id", "ned", "x"]) | st.text(
            max_size=4), kids, max_size=4),
    max_leaves=12)


@FUZZ
@given(json_values, st.booleans())
def test_goal_command_parses_or_raises_goal_command_error(value, bounded):
    bounds = (np.array([-1.0, -1.0, -3.0]), np.array([9.0, 9.0, 0.0])) if bounded else None
    try:
        parse_goal_command(json.dumps(value), bounds)
    except GoalCommandError:
        pass


@pytest.mark.parametrize("decode, error", [(decode_frame, ViconError),
                                           (parse_goal_command, GoalCommandError)])
@FUZZ
@given(blob=st.binary(max_size=400))
def test_random_bytes_decode_or_raise_the_named_error(decode, error, blob):
    try:
        decode(blob)
    except error:
        pass


# ------------------------------------------------------------------ world and vehicle files
def _json_mutants(doc) -> st.SearchStrategy:
    """A document with one value somewhere replaced by an arbitrary JSON value."""
    paths = []

    def walk(node, path):
        paths.append(path)
        if isinstance(node, dict):
            for k, v in node.items():
                walk(v, path + (k,))
        elif isinstance(node, list):
            for i, v in enumerate(node):
                walk(v, path + (i,))

    walk(doc, ())

    def put(path, value):
        out = json.loads(json.dumps(doc))
        if not path:
            return value
        node = out
        for k in path[:-1]:
            node = node[k]
        node[path[-1]] = value
        return out

    return st.builds(put, st.sampled_from(paths), json_values | st.floats())


def _shipped(folder: str, name: str) -> dict:
    from importlib import resources
    return json.loads((resources.files("common") / folder / f"{name}.json").read_text())


@pytest.mark.parametrize("parse, error, doc", [
    (parse_world, WorldError, _shipped("worlds", "lwall_cage")),
    (parse_vehicle, VehicleError, _shipped("vehicles", "f450"))], ids=["world", "vehicle"])
@FUZZ
@given(data=st.data())
def test_world_and_vehicle_documents_parse_or_raise_the_named_error(parse, error, doc, data):
    mutant = data.draw(_json_mutants(doc))
    try:
        parse(mutant, "fuzz.json")
    except error:
        pass


@pytest.mark.parametrize("load, error", [(load_world, WorldError), (load_vehicle, VehicleError)],
                         ids=["world", "vehicle"])
@FUZZ
@given(blob=st.binary(max_size=300))
def test_world_and_vehicle_files_of_random_bytes_raise_the_named_error(tmp_path_factory, load,
                                                                        error, blob):
    p = tmp_path_factory.mktemp("f") / "f.json"
    p.write_bytes(blob)
    with pytest.raises(error):
        load(p)


# ------------------------------------------------------------------ the daemon's TOML config
def _toml_mutants() -> st.SearchStrategy:
    lines = to_toml(DaemonConfig()).splitlines()
    values = st.sampled_from(['""', "-1", "0", "1e400", "nan", "inf", "-inf", "true", "[]",
                              "[1, 2]", '"x"', "{a = 1}", "1979-05-27", "99999999999999999999",
                              "[[1]]", '"\\u0000"'])

    def put(i, v, extra):
        out = list(lines)
        line = out[i % len(out)]
        if " = " in line:
            out[i % len(out)] = line.split(" = ")[0] + " = " + v
        return "\n".join(out) + "\n" + extra

    return st.builds(put, st.integers(0, 10_000), values,
                     st.sampled_from(["", "[bogus]\n", "x = 1\n", "[mission\n",
                                      "[[mission.waypoints]]\ngoal = [1, 2]\n",
                                      "[[mission.waypoints]]\ngoal = [1, 2, 3]\nhold_s = -1\n"]))


@FUZZ
@given(_toml_mutants() | st.text(max_size=200))
def test_config_loads_or_raises_config_error(tmp_path_factory, text):
    p = tmp_path_factory.mktemp("c") / "c.toml"
    p.write_text(text, encoding="utf-8", errors="surrogatepass")  # bad UTF-8 too
    try:
        cfg = load_config(p)
    except ConfigError:
        return
    assert isinstance(cfg, DaemonConfig)
    assert all(math.isfinite(v) for w in cfg.mission.waypoints for v in w.goal)


@FUZZ
@given(st.binary(max_size=300))
def test_config_file_of_random_bytes_loads_or_raises_config_error(tmp_path_factory, blob):
    p = tmp_path_factory.mktemp("c") / "c.toml"
    p.write_bytes(blob)
    try:
        load_config(p)
    except ConfigError:
        pass


def test_every_named_error_is_in_its_family():
    """The contract the fuzz tests hold decoders to: one family per layer."""
    for err in (OdometryError, ViconError, PointCloudError, MapPayloadError, GoalCommandError):
        assert issubclass(err, ProtocolError)
    assert M.MAVLINK_MSG_ID_ODOMETRY == 331
