"""``tacguide publish-map`` over a real zenoh session on 127.0.0.1: the cloud a subscriber
gets decodes to the world's surfaces, in both formats; bad endpoints are named."""

import argparse
import json
import socket
import time

import numpy as np
import pytest
import zenoh  # a hard dependency: failing to import it is a failure, not a skip

from common.world import load_world
from protocol.pointcloud import decode_pointcloud2, decode_xyz_f32
from service.commands import publish_map

pytestmark = pytest.mark.network


def _free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _listener(port):
    off = {"multicast": {"enabled": False}, "gossip": {"enabled": False}}
    cfg = {"mode": "peer", "listen": {"endpoints": [f"tcp/127.0.0.1:{port}"]}, "scouting": off}
    return zenoh.open(zenoh.Config.from_json5(json.dumps(cfg)))


def _run(*argv) -> int:
    parser = argparse.ArgumentParser()
    publish_map.register(parser.add_subparsers())
    args = parser.parse_args(["publish-map", *argv])
    return args.func(args)


def _recv(sub, timeout=5.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        sample = sub.try_recv()
        if sample is not None:
            return sample
        time.sleep(0.01)
    pytest.fail("no sample within the timeout")


@pytest.mark.parametrize("fmt", ["pointcloud2", "xyz_f32"])
def test_the_published_cloud_is_the_worlds_surfaces(fmt, capsys):
    world = load_world("lwall_cage")
    expected = publish_map.world_points(world, 0.1)
    port = _free_tcp_port()
    with _listener(port) as session:
        sub = session.declare_subscriber("tacguide/**", zenoh.handlers.FifoChannel(8))
        rc = _run("--world", "lwall_cage", "--spacing", "0.1", "--format", fmt, "--connect",
                  f"tcp/127.0.0.1:{port}", "--count", "2", "--rate", "20")  # fmt: skip
        assert rc == 0
        sample = _recv(sub)
        assert str(sample.key_expr) == "tacguide/default/map/replace"
        raw = sample.payload.to_bytes()
        if fmt == "pointcloud2":
            cloud = decode_pointcloud2(raw)
            points = cloud.points
            assert cloud.frame_id == "tacguide_ned"
            assert "sensor_msgs/msg/PointCloud2" in str(sample.encoding)
        else:
            points = decode_xyz_f32(raw)
            assert str(sample.encoding) == "application/octet-stream;xyz_f32"
        np.testing.assert_allclose(points, expected.astype(np.float32), atol=0)
        sub.undeclare()
    assert "cloud 2/2" in capsys.readouterr().out


def test_bad_arguments_are_named(capsys):
    assert _run("--connect", "127.0.0.1:7447") == 2
    assert "expected a locator such as tcp/127.0.0.1:7447" in capsys.readouterr().err
    assert _run() == 2
    assert "give --connect or --listen" in capsys.readouterr().err
    assert _run("--connect", "tcp/127.0.0.1:1", "--spacing", "0") == 2
    assert "--spacing" in capsys.readouterr().err
    assert _run("--connect", f"tcp/127.0.0.1:{_free_tcp_port()}") == 2  # nobody listens
    assert "cannot open the session" in capsys.readouterr().err


def test_a_ply_file_sent_as_a_scan_in_enu(tmp_path, capsys):
    """A binary PLY (written by plyfile) sent with --add --frame map --transform enu: the
    subscriber gets the file's points with R applied, on the add key, in frame map."""
    from plyfile import PlyData, PlyElement

    pts = np.random.default_rng(4).normal(size=(300, 3)).astype(np.float32)
    v = np.zeros(len(pts), [("x", "f4"), ("y", "f4"), ("z", "f4")])
    v["x"], v["y"], v["z"] = pts.T
    path = tmp_path / "scan.ply"
    PlyData([PlyElement.describe(v, "vertex")]).write(str(path))
    port = _free_tcp_port()
    with _listener(port) as session:
        sub = session.declare_subscriber("tacguide/**", zenoh.handlers.FifoChannel(8))
        rc = _run("--file", str(path), "--add", "--vehicle", "uav7", "--frame", "map",
                  "--transform", '{"rotation": "enu", "translation": [1, 2, 3]}',
                  "--connect", f"tcp/127.0.0.1:{port}", "--count", "2", "--rate", "20")
        assert rc == 0
        sample = _recv(sub)
        assert str(sample.key_expr) == "tacguide/uav7/map/add"
        cloud = decode_pointcloud2(sample.payload.to_bytes())
        enu = np.column_stack([pts[:, 1], pts[:, 0], -pts[:, 2]]) + [1, 2, 3]
        assert cloud.frame_id == "map"
        np.testing.assert_allclose(cloud.points, enu.astype(np.float32), atol=1e-6)
        sub.undeclare()


@pytest.mark.parametrize("content, name, reason", [
    (None, "missing.pcd", "cannot read it"),
    (b"not a ply", "bad.ply", "does not start with 'ply'"),
    (b"VERSION 0.7\nFIELDS x y z\n", "short.pcd", "no DATA line"),
    (b"x", "cloud.las", "unknown point-cloud file kind"),
])  # fmt: skip
def test_an_unreadable_file_gets_one_line_and_status_2(tmp_path, capsys, content, name, reason):
    path = tmp_path / name
    if content is not None:
        path.write_bytes(content)
    assert _run("--file", str(path), "--connect", "tcp/127.0.0.1:1") == 2
    err = capsys.readouterr().err
    assert reason in err and str(path) in err and err.count("\n") == 1
