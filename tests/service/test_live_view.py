"""The live view (service/live) during an in-process SITL flight of the daemon's core, paced to
the wall clock as the daemon runs: WebSocket clients built on the ``websockets`` package's own
protocol layer (an independent implementation) watch it, messages are decoded with the schemas
the server advertises (protobuf, through mcap-protobuf-support), the recording is read back
with the ``mcap`` package. References: the world's boxes, the poses and plans the core had at
each tick, a polytope's edges found from its convex hull."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory
from scipy.spatial import ConvexHull

from common.world import load_world
from service.daemon.config import ConfigError
from service.daemon.core import State
from service.live.config import LiveSection, parse_live_flag
from service.live.flight import fly_hooked
from service.live.hook import attach_live_view
from service.live.probe import WAIT_S, Client, Viewer
from service.live.scene import polytope_edges
from service.live.track import TrackError, read_track, recording_path
from service.live.view import TOPICS, LiveView

WORLD = load_world("lwall_cage")


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    """One flight to the hidden goal, paced to the wall clock: a viewer process subscribed to
    every topic from the start, a client that subscribes and never reads (a 4 kB receive
    buffer), a client reset half-way through the map's point cloud, and a viewer process that
    joins mid-flight."""
    path = recording_path(tmp_path_factory.mktemp("mcap"), "lwall_cage hidden")
    view = LiveView(WORLD, port=0, mcap_path=path, scene_name="lwall_cage hidden")
    reader = Viewer(view.port)
    reader.wait_ready()
    stalled = Client(view.port, rcvbuf=4096)
    stalled.subscribe()  # and never reads again
    chopped = Client(view.port, rcvbuf=4096)
    fed, plans, on_tick_s, on_tick_cpu = [], [], [], []
    late = None

    def on_tick(core, now):
        nonlocal late, chopped
        t0, c0 = time.perf_counter(), time.thread_time()
        view(core, now)
        on_tick_s.append(time.perf_counter() - t0)
        on_tick_cpu.append(time.thread_time() - c0)
        pose = core.link.pose(now)
        if pose is not None:
            fed.append((pose.time, pose.pos_ned.copy()))
        out = core.output
        if out is not None and out.plan is not None and (not plans or plans[-1][1] is not
                                                         out.plan):  # fmt: skip
            plans.append((now, out.plan))
        if chopped is not None and len(fed) > 20:
            chopped.subscribe(["/map/points"])  # the server re-sends the latched cloud
            chopped.sock.settimeout(WAIT_S)
            first = chopped.sock.recv(4096)  # the start of the cloud's frame
            assert 0 < len(first) < 12 * len(core.stack.omap.points)
            chopped.reset()  # dies half-way through it
            chopped = None
        if late is None and core.state is State.FLYING and len(fed) > 60:
            late = Viewer(view.port, ["/world/obstacles", "/guidance/plan"])

    try:
        core, _ = fly_hooked(WORLD, "hidden", on_tick)
        late.wait_ready()
        time.sleep(0.3)
    finally:
        view.close()
    assert late is not None and chopped is None
    return {"view": view, "reader": reader.result(), "late": late.result(), "fed": fed,
            "plans": plans, "on_tick_s": np.array(on_tick_s),
            "on_tick_cpu": np.array(on_tick_cpu), "path": path, "core": core,
            "stalled": stalled}


@pytest.mark.network
@pytest.mark.slow
def test_advertised_channels_are_ours_with_foxglove_schemas(flown):
    ch = {c["topic"]: c for c in flown["reader"].channels.values()}
    assert set(ch) == set(TOPICS)
    for topic, cls in TOPICS.items():
        if cls is None:
            assert ch[topic]["encoding"] == "json" and json.loads(ch[topic]["schema"])
        else:
            assert ch[topic]["schemaName"] == cls.get_schema().name
            assert ch[topic]["schemaName"].startswith("foxglove.")


@pytest.mark.network
@pytest.mark.slow
def test_the_pose_arrives_at_the_tick_rate_and_equals_what_was_fed(flown):
    poses = flown["reader"].decoded("/vehicle/pose")
    view, fed = flown["view"], flown["fed"]
    assert view.counts["errors"] == 0, view.last_error
    stamps = np.array([m.timestamp.seconds + m.timestamp.nanos * 1e-9 for _, m in poses])
    stamps -= view.clock_offset_s
    rate = (len(stamps) - 1) / (stamps[-1] - stamps[0])
    assert rate >= 9.9, f"{rate:.2f} Hz of flight time ({view.counts})"  # ticks at 10 Hz
    fed_t = np.array([t for t, _ in fed])
    fed_p = np.array([p for _, p in fed])
    got = np.array([(m.pose.position.x, m.pose.position.y, m.pose.position.z) for _, m in poses])
    idx = np.searchsorted(fed_t, stamps - 1e-6)
    assert np.all(np.abs(fed_t[idx] - stamps) < 1e-6)
    assert np.max(np.linalg.norm(got - fed_p[idx], axis=1)) < 0.01


@pytest.mark.network
@pytest.mark.slow
def test_each_new_plan_arrives_as_its_line(flown):
    """Each plan line received is the plan the core flew at the tick it is stamped with, and
    the last plan arrives (a worker behind by several ticks sends only the newest)."""
    view, plans = flown["view"], flown["plans"]
    lines = flown["reader"].decoded("/guidance/plan")
    assert plans and lines
    plan_t = np.array([t for t, _ in plans])
    got_plans = []
    for _, msg in lines:
        ent = msg.entities[0]
        t = ent.timestamp.seconds + ent.timestamp.nanos * 1e-9 - view.clock_offset_s
        _, plan = plans[int(np.searchsorted(plan_t, t + 1e-6)) - 1]
        tr = plan.trajectory
        want = tr.sample(tr.times(0.05))[0]
        got = np.array([(p.x, p.y, p.z) for p in ent.lines[0].points])
        assert got.shape == want.shape and np.allclose(got, want, atol=1e-9)
        got_plans.append(plan)
    assert got_plans[-1] is plans[-1][1]  # (a viewer subscribing makes everyone a re-send)


def _cubes(msg) -> list[tuple[np.ndarray, np.ndarray]]:
    ent = next(e for e in msg.entities if e.id == "obstacles")
    return sorted(((np.array([c.pose.position.x, c.pose.position.y, c.pose.position.z]),
                    np.array([c.size.x, c.size.y, c.size.z])) for c in ent.cubes),
                  key=lambda cs: tuple(cs[0]))


@pytest.mark.network
@pytest.mark.slow
@pytest.mark.parametrize("who", ["reader", "late"])
def test_the_obstacles_received_are_the_worlds_boxes(flown, who):
    msgs = flown[who].decoded("/world/obstacles")
    assert msgs, f"{who}: no obstacles"
    want = sorted((((b.min + b.max) / 2, b.max - b.min) for b in WORLD.obstacles),
                  key=lambda cs: tuple(cs[0]))
    got = _cubes(msgs[-1][1])
    assert len(got) == len(want) == len(WORLD.obstacles)
    for (c, s), (cw, sw) in zip(got, want, strict=True):
        assert np.allclose(c, cw, atol=1e-9) and np.allclose(s, sw, atol=1e-9)
    if who == "late":  # joined mid-flight: the latched plan came on subscribing
        assert flown["late"].decoded("/guidance/plan")


@pytest.mark.network
@pytest.mark.slow
def test_a_client_that_never_reads_or_dies_mid_message_does_not_stall_on_tick(flown):
    """on_tick's own work (its thread's CPU time) stays under 2 ms at p99 with a client that
    never reads and one reset mid-message, in a flight paced as the daemon's; its wall time,
    which on a shared machine also counts the scheduler's preemptions, stays under one setpoint
    stream period (20 ms): it never holds a setpoint back."""
    cpu, wall = flown["on_tick_cpu"] * 1e3, flown["on_tick_s"] * 1e3
    assert len(wall) > 80
    assert np.percentile(cpu, 99) < 2.0, f"CPU p99 {np.percentile(cpu, 99):.3f} ms"
    assert np.percentile(wall, 99) < 20.0, f"wall p99 {np.percentile(wall, 99):.3f} ms"
    assert np.median(wall) < 0.5, f"wall median {np.median(wall):.3f} ms"
    assert not flown["stalled"].messages  # it really never read a message
    assert flown["view"].counts["errors"] == 0, flown["view"].last_error


@pytest.mark.network
@pytest.mark.slow
def test_the_recording_reads_back_every_channel_with_its_schema_in_time_order(flown):
    with open(flown["path"], "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        topics = {c.topic: c for c in summary.channels.values()}
        assert set(topics) == set(TOPICS)
        for c in topics.values():
            s = summary.schemas[c.schema_id]
            assert c.schema_id != 0 and s.data and s.name
        times, counts, factory = [], {}, DecoderFactory()
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            times.append(message.log_time)
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.message_encoding == "json":  # its JSON schema names every key it has
                keys = set(json.loads(schema.data)["properties"])
                assert set(json.loads(message.data)) <= keys
            else:
                assert factory.decoder_for(channel.message_encoding, schema)(message.data)
    assert np.all(np.diff(times) >= 0), "log times go back"
    assert set(counts) == set(TOPICS)
    assert counts["/world/obstacles"] == 1  # latched topics once per change, not per viewer
    t, pos = read_track(flown["path"])
    fed_t = np.array([t for t, _ in flown["fed"]])
    fed_p = np.array([p for _, p in flown["fed"]])
    idx = np.searchsorted(fed_t, t - 1e-6)
    assert len(t) >= 0.98 * len(fed_t)
    assert np.all(np.abs(fed_t[idx] - t) < 1e-6)
    assert np.max(np.linalg.norm(pos - fed_p[idx], axis=1)) < 0.01


# ---------------------------------------------------------------------------- no sockets


def _hull_edges(v: np.ndarray, A: np.ndarray, b: np.ndarray) -> tuple[set, int]:
    """Reference: the convex hull's triangles, each put on the plane of {A x <= b} its three
    corners are nearest to; an edge is a triangle side between two planes. Also the number
    of faces (planes that carry a triangle)."""
    hull = ConvexHull(v)
    plane = [int(np.argmin(np.abs(v[tri] @ A.T - b).sum(axis=0))) for tri in hull.simplices]
    owner: dict[tuple[int, int], list[int]] = {}
    for f, tri in enumerate(hull.simplices):
        for i, j in ((tri[0], tri[1]), (tri[1], tri[2]), (tri[2], tri[0])):
            owner.setdefault((int(min(i, j)), int(max(i, j))), []).append(plane[f])
    return {e for e, (p, q) in owner.items() if p != q}, len(set(plane))


@pytest.mark.parametrize("seed", range(5))
def test_polytope_edges_are_the_hulls_edges(seed):
    rng = np.random.default_rng(seed)
    n = rng.normal(size=(12, 3))
    A = np.vstack([np.eye(3), -np.eye(3), n / np.linalg.norm(n, axis=1, keepdims=True)])
    b = np.concatenate([np.full(6, 1.0), rng.uniform(0.5, 1.2, 12)])
    A, b = np.vstack([A, A[:2]]), np.concatenate([b, b[:2]])  # repeated planes are harmless
    v, edges, tris = polytope_edges(A, b, np.zeros(3))
    assert np.all(v @ A.T <= b + 1e-5)  # vertices are rounded to 1e-6 m
    ref, faces = _hull_edges(v, A, b)
    assert {(int(i), int(j)) for i, j in edges} == ref
    assert len(v) - len(edges) + faces == 2  # Euler's formula for a convex polyhedron
    assert len(tris) >= faces


def test_a_box_has_twelve_edges_of_its_sides():
    A = np.vstack([np.eye(3), -np.eye(3)])
    b = np.array([1.0, 2.0, 3.0, 1.0, 2.0, 3.0])
    v, edges, _ = polytope_edges(A, b, np.zeros(3))
    lengths = sorted(np.round(np.linalg.norm(v[edges[:, 0]] - v[edges[:, 1]], axis=1), 9))
    assert len(v) == 8 and lengths == [2.0] * 4 + [4.0] * 4 + [6.0] * 4


def test_live_flag_and_hook_and_names(tmp_path):
    s = parse_live_flag("127.0.0.1:9000")
    assert s.enabled and s.host == "127.0.0.1" and s.port == 9000
    for bad in ("9000", "host:port", "127.0.0.1:70000"):
        with pytest.raises(ConfigError, match="--live"):
            parse_live_flag(bad)
    assert not LiveSection().enabled and LiveSection().host == "127.0.0.1"
    assert attach_live_view(None, LiveSection(), WORLD) is None  # off, nowhere to record
    p = recording_path(tmp_path, "lwall cage/hidden", when=__import__("datetime").datetime(
        2026, 1, 2, 3, 4, 5))
    assert p.name == "lwall_cage_hidden_20260102T030405.mcap"
    (tmp_path / "junk.mcap").write_bytes(b"not an mcap file")
    with pytest.raises(TrackError, match="junk.mcap"):
        read_track(tmp_path / "junk.mcap")
    with pytest.raises(TrackError, match="cannot read"):
        read_track(tmp_path / "missing.mcap")


def test_the_live_section_goes_through_the_daemons_validator():
    from service.daemon.config import _section

    s = _section("live", LiveSection, {"enabled": True, "port": 0, "mcap_dir": "/tmp/x"})
    assert s.enabled and s.port == 0 and s.host == "127.0.0.1" and s.mcap_dir == "/tmp/x"
    for table, key in (({"colour": 1}, "live.colour"), ({"port": 70000}, "live.port"),
                       ({"enabled": "yes"}, "live.enabled")):
        with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
            _section("live", LiveSection, table)


def test_the_hook_records_beside_the_tlog_when_the_view_is_off(tmp_path):
    view = attach_live_view(None, LiveSection(), WORLD, log_dir=str(tmp_path))
    try:
        assert view is not None and view.server is None and view.port is None
        assert view.mcap_path.parent == tmp_path and view.mcap_path.name.startswith("lwall_cage_")
    finally:
        view.close()
    assert view.mcap_path.exists()


def test_a_port_in_use_or_an_existing_recording_is_a_named_error(tmp_path):
    from service.live.view import LiveError

    first = LiveView(WORLD, port=0)
    try:
        with pytest.raises(LiveError, match=f"cannot serve on 127.0.0.1:{first.port}"):
            LiveView(WORLD, port=first.port)
    finally:
        first.close()
    (tmp_path / "taken.mcap").write_bytes(b"")
    with pytest.raises(LiveError, match="cannot record to .*taken.mcap"):
        LiveView(WORLD, serve=False, mcap_path=tmp_path / "taken.mcap")
