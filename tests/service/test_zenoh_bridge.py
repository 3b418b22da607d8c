"""ZenohBridge + MapUpdater over real zenoh sessions on 127.0.0.1 (the bridge a peer listening on
a free port, the test a client of it; for reconnection, a ``tacguide publish-map`` process as
the listening peer, killed and restarted). Every wait is bounded."""

import json
import os
import signal
import socket
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree

zenoh = pytest.importorskip("zenoh")

from common.world import load_world  # noqa: E402
from guidance.map_frames import Frames, FrameTransform  # noqa: E402
from guidance.map_layers import LayerConfig, MapLayers  # noqa: E402
from guidance.obstacle_map import ObstacleMap, sample_box_surface  # noqa: E402
from protocol.map_payload import PayloadKind  # noqa: E402
from protocol.pointcloud import encode_pointcloud2, encode_xyz_f32  # noqa: E402
from service.map_updater import MapUpdater  # noqa: E402
from service.zenoh_bridge import MapSubscription, ZenohBridge, default_map_subscriptions  # noqa: E402
from service.zenoh_session import ZenohSettings, session_config  # noqa: E402

pytestmark = pytest.mark.network
WORLD = load_world("lwall_cage")
ROOT = Path(__file__).resolve().parents[2]
XYZ = zenoh.Encoding.APPLICATION_OCTET_STREAM.with_schema("xyz_f32")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(cond, timeout=10.0, what="condition"):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return
        time.sleep(0.02)
    pytest.fail(f"{what}: not within {timeout} s")


@pytest.fixture(scope="module")
def base():
    return ObstacleMap.from_world(WORLD, resolution=0.1)


class Rig:
    """A bridge listening on a free port with its updater, and a client session of it."""

    def __init__(self, base, subs, vehicle="t", frames=None, on_goal=None):
        port = free_port()
        self.layers = MapLayers(base, [s.layer for s in subs], frames)
        self.updater = MapUpdater(self.layers)
        self.updater.start()
        settings = ZenohSettings(mode="peer", connect=(), listen=(f"tcp/127.0.0.1:{port}",))
        self.bridge = ZenohBridge(settings, vehicle, subs, on_map=self.updater.submit,
                                  on_goal=on_goal, goal_bounds=(WORLD.bounds.min, WORLD.bounds.max))
        self.bridge.start()
        wait_for(self.bridge.ready.is_set, 10, "bridge open")
        self.client = zenoh.open(session_config(connect=[f"tcp/127.0.0.1:{port}"]))

    def publisher(self, key):
        pub = self.client.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK)
        wait_for(lambda: pub.matching_status.matching, 10, f"a subscriber of {key}")
        return pub

    def settle(self, n_messages, timeout=60):
        wait_for(lambda: self.updater.handled >= n_messages, timeout, f"{n_messages} handled")

    def close(self):
        self.client.close()
        t0 = time.monotonic()
        assert self.bridge.close()
        assert self.updater.close()
        assert time.monotonic() - t0 < 5.0


def test_the_same_map_forever_keeps_memory_and_point_count_flat(base):
    subs = [MapSubscription(s.key, LayerConfig(s.layer.name, s.layer.mode, budget=400_000),
                            format=PayloadKind.XYZ_F32) for s in default_map_subscriptions("t")]
    rig = Rig(base, subs)
    same = np.random.default_rng(1).uniform(WORLD.bounds.min, WORLD.bounds.max, (100_000, 3))
    one_copy = len(np.unique(np.floor(same.astype(np.float32) / 0.1).astype(int), axis=0))
    payload = encode_xyz_f32(same)
    try:
        pubs = [rig.publisher(s.key) for s in subs]
        tracemalloc.start()
        sizes = []
        for k in range(100):
            for pub in pubs:
                pub.put(payload, encoding=XYZ)
            if k in (19, 99):
                rig.settle(2 * (k + 1))
                sizes.append(tracemalloc.get_traced_memory()[0])
        tracemalloc.stop()
        stats = rig.updater.layer_stats()
        assert stats["replace"].points == one_copy and stats["add"].points == one_copy
        assert rig.updater.latest.map.points.shape == (len(base.points) + 2 * one_copy, 3)
        assert rig.bridge.stats.maps_received == 200 and rig.bridge.stats.maps_refused == 0
        # 80 more copies of 1.2 MB each would be ~100 MB: the traced memory stays where it was
        assert sizes[1] - sizes[0] < 8e6, f"traced memory grew {(sizes[1] - sizes[0]) / 1e6} MB"
    finally:
        rig.close()


def test_a_cloud_in_enu_lands_on_the_worlds_boxes(base):
    empty = ObstacleMap(np.zeros((0, 3)), WORLD.bounds.min, WORLD.bounds.max, resolution=0.1)
    spec = {"rotation": "enu", "translation": [1.0, -2.0, 0.5]}
    tf = FrameTransform.parse(spec)
    subs = [MapSubscription("ros/map/points", LayerConfig("ros", voxel=0.01))]
    rig = Rig(empty, subs, frames=Frames.parse({"map": spec}))
    ned = np.unique(np.concatenate([sample_box_surface(b.min, b.max, 0.1)
                                    for b in WORLD.obstacles]), axis=0)  # fmt: skip
    enu = (ned - tf.translation) @ tf.rotation
    try:
        pub = rig.publisher("ros/map/points")
        pub.put(encode_pointcloud2(enu, frame_id="lidar"))  # no transform for "lidar": refused
        rig.settle(1)  # (a newer cloud of a replace layer would supersede it unapplied)
        pub.put(encode_pointcloud2(enu, frame_id="map"))  # as the ROS bridge: no encoding
        rig.settle(2)
        landed = rig.updater.latest.map.points
        on_box = np.min([b.distance(landed) for b in WORLD.obstacles], axis=0)
        assert on_box.max() < 1e-5  # float32 on the wire
        assert cKDTree(landed).query(ned)[0].max() < 0.02
        stats = rig.updater.layer_stats()["ros"]
        assert stats.refused == 1 and "frame_id 'lidar' has no configured transform" in (
            stats.last_reason)
    finally:
        rig.close()


def test_malformed_payloads_are_refused_counted_and_the_last_good_map_stays(base):
    subs = [MapSubscription("tacguide/t/map/replace", LayerConfig("replace"), max_points=1000)]
    rig = Rig(base, subs)
    good = np.random.default_rng(2).uniform(WORLD.bounds.min, WORLD.bounds.max, (500, 3))
    nan = good.copy()
    nan[3, 0] = np.nan
    try:
        pub = rig.publisher("tacguide/t/map/replace")
        pub.put(encode_pointcloud2(good, frame_id="tacguide_ned"))
        rig.settle(1)
        kept = rig.updater.latest
        bad = [
            (b"\x00\x01\x00\x00garbage", None, "runs past the payload end"),
            (encode_xyz_f32(nan), XYZ, "NaN or infinite coordinate"),
            (encode_pointcloud2(np.zeros((2000, 3))), None, "exceed the limit of 1000"),
            (b'{"points": []}', zenoh.Encoding.APPLICATION_JSON, "is not a map payload"),
        ]
        for payload, encoding, _ in bad:
            pub.put(payload, encoding=encoding)
        rig.settle(1 + len(bad))
        assert rig.bridge.stats.maps_refused == len(bad)
        stats = rig.updater.layer_stats()["replace"]
        assert stats.refused == len(bad) and stats.accepted == 1
        assert bad[-1][2] in stats.last_reason
        assert rig.updater.latest is kept  # no new map was built
        np.testing.assert_array_equal(rig.layers.points("replace"), good.astype(np.float32))
    finally:
        rig.close()


def test_goals_are_delivered_and_a_malformed_one_is_answered():
    received = []
    empty = ObstacleMap(np.zeros((0, 3)), WORLD.bounds.min, WORLD.bounds.max, resolution=0.2)
    holder = {}

    def on_goal(cmd):
        received.append(cmd)
        holder["rig"].bridge.ack(cmd, True)

    rig = Rig(empty, [], vehicle="v1", on_goal=on_goal)
    holder["rig"] = rig
    acks = []
    try:
        rig.client.declare_subscriber("tacguide/v1/goal/ack",
                                      lambda s: acks.append(json.loads(s.payload.to_bytes())))
        pub = rig.publisher("tacguide/v1/goal")
        pub.put(b'{"goal": [1, 2, -1], "id": "g1"}')
        pub.put(b'{"goal": [1, 2], "id": "g2"}')
        pub.put(b'{"goal": [100, 2, -1]}')
        wait_for(lambda: len(acks) == 3, 10, "three acks")
        assert len(received) == 1 and received[0].id == "g1"
        np.testing.assert_array_equal(received[0].goal_ned, [1, 2, -1])
        by_id = {a["id"]: a for a in acks}
        assert by_id["g1"]["accepted"] and by_id["g1"]["command"] == "goal"
        assert not by_id["g2"]["accepted"] and "goal: expected [n, e, d]" in by_id["g2"]["reason"]
        assert "outside the world's bounds" in by_id[None]["reason"]
        assert rig.bridge.stats.goals_refused == 2
    finally:
        rig.close()


def test_observers_are_delivered_whole_and_a_malformed_message_is_answered():
    from protocol.observers_message import encode_observers

    received = []
    empty = ObstacleMap(np.zeros((0, 3)), WORLD.bounds.min, WORLD.bounds.max, resolution=0.2)
    holder = {}

    def on_goal(cmd):
        received.append(cmd)
        holder["rig"].bridge.ack(cmd, True, "kept")

    rig = Rig(empty, [], vehicle="v2", on_goal=on_goal)
    holder["rig"] = rig
    acks, goal_acks = [], []
    try:
        rig.client.declare_subscriber("tacguide/v2/observers/ack",
                                      lambda s: acks.append(json.loads(s.payload.to_bytes())))
        rig.client.declare_subscriber("tacguide/v2/goal/ack",
                                      lambda s: goal_acks.append(s.payload.to_bytes()))
        pub = rig.publisher("tacguide/v2/observers")
        sent = load_world("lwall_watched").observers
        pub.put(encode_observers(sent, cid="o1"))
        pub.put(b'{"observers": [{"position": [1, 2]}], "id": "o2"}')
        pub.put(b'{"observers": []}')
        wait_for(lambda: len(acks) == 3, 10, "three acks")
        assert [c.kind for c in received] == ["observers", "observers"]
        assert received[0].id == "o1" and len(received[0].observers) == len(sent)
        for a, b in zip(received[0].observers, sent, strict=True):
            np.testing.assert_allclose(a.position, b.position)
            assert a.range == b.range and a.name == b.name
        assert received[1].observers == ()  # nobody watching any more: replace semantics
        by_id = {a["id"]: a for a in acks}
        assert by_id["o1"] == {"id": "o1", "accepted": True, "command": "observers",
                               "reason": "kept"}
        assert not by_id["o2"]["accepted"] and "observers[0]" in by_id["o2"]["reason"]
        assert rig.bridge.stats.observers_received == 3
        assert rig.bridge.stats.observers_refused == 1
        assert goal_acks == []  # answered on its own key only
    finally:
        rig.close()


def test_state_pose_and_plan_are_published_in_json_and_ros_cdr():
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    empty = ObstacleMap(np.zeros((0, 3)), WORLD.bounds.min, WORLD.bounds.max, resolution=0.2)
    rig = Rig(empty, [], vehicle="v2")
    got = {}
    try:
        rig.client.declare_subscriber("tacguide/v2/**", lambda s: got.setdefault(
            str(s.key_expr), s.payload.to_bytes()))
        wait_for(lambda: rig.bridge.publish_state({"mission": "HOLD", "age": float("inf")})
                 and "tacguide/v2/state" in got, 10, "state")  # fmt: skip
        assert json.loads(got["tacguide/v2/state"]) == {"mission": "HOLD", "age": None}
        rig.bridge.publish_pose(5.5, [1, 2, -1], [0.1, 0, 0], [1, 0, 0, 0])
        t = np.linspace(0, 1, 4)
        rig.bridge.publish_plan(5.5, t, np.column_stack([t, t, -t]))
        wait_for(lambda: "tacguide/v2/ros/plan" in got and "tacguide/v2/ros/pose" in got, 10,
                 "plan and pose")
        pose = ts.deserialize_cdr(got["tacguide/v2/ros/pose"], "geometry_msgs/msg/PoseStamped")
        assert (pose.pose.position.x, pose.pose.position.z, pose.pose.orientation.w) == (1, -1, 1)
        path = ts.deserialize_cdr(got["tacguide/v2/ros/plan"], "nav_msgs/msg/Path")
        assert [p.pose.position.z for p in path.poses] == pytest.approx(-t)
        assert json.loads(got["tacguide/v2/pose"])["velocity_ned"] == [0.1, 0, 0]
    finally:
        rig.close()


def _publisher_process(port, spacing):
    cmd = [sys.executable, "-m", "service.cli", "publish-map", "--world", "lwall_cage",
           "--listen", f"tcp/127.0.0.1:{port}", "--key", "tacguide/r/map/replace",
           "--spacing", str(spacing), "--count", "600", "--rate", "10"]  # fmt: skip
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True)


def _stop(proc):
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=10)


def test_the_bridge_waits_for_its_peer_survives_it_and_reconnects(base):
    port = free_port()
    subs = [MapSubscription("tacguide/r/map/replace", LayerConfig("replace", voxel=0.01))]
    layers = MapLayers(base, [s.layer for s in subs])
    updater = MapUpdater(layers)
    updater.start()
    bridge = ZenohBridge(ZenohSettings(mode="client", connect=(f"tcp/127.0.0.1:{port}",),
                                       listen=()), "r", subs, on_map=updater.submit)
    t0 = time.monotonic()
    bridge.start()
    assert time.monotonic() - t0 < 0.1  # the caller never waits on zenoh
    proc = None
    try:
        time.sleep(1.0)
        assert not bridge.ready.is_set() and bridge.stats.open_attempts >= 2
        assert bridge.publish_state({"x": 1}) is False  # no session yet: dropped, counted
        proc = _publisher_process(port, 0.2)
        wait_for(lambda: layers_points(updater) is not None, 20, "the first map")
        first = layers_points(updater)
        _stop(proc)
        wait_for(lambda: not bridge.connected, 15, "the bridge to notice its peer left")
        received = bridge.stats.maps_received
        proc = _publisher_process(port, 0.1)  # another map: more points
        wait_for(lambda: (layers_points(updater) or 0) > first, 30, "a map after reconnecting")
        assert bridge.stats.maps_received > received and bridge.connected
    finally:
        if proc is not None and proc.poll() is None:
            _stop(proc)
        t0 = time.monotonic()
        assert bridge.close() and updater.close()
        assert time.monotonic() - t0 < 5.0


def layers_points(updater):
    latest = updater.latest
    return None if latest is None else latest.layers["replace"].points
