"""Point-cloud files written by independent libraries (plyfile, pypcd4, numpy) read back to the
points they were given; broken files get one line naming the problem."""

import io

import numpy as np
import pytest
from plyfile import PlyData, PlyElement
from pypcd4 import Encoding
from pypcd4 import PointCloud as Pcd

from protocol.cloud_files import CloudFileError, read_cloud

RNG = np.random.default_rng(5)
PTS = RNG.normal(scale=3.0, size=(200, 3)).astype(np.float32)


def ply_bytes(text: bool, byte_order="<", extra=True) -> bytes:
    dt = [("intensity", "u1"), ("x", "f4"), ("y", "f4"), ("z", "f4")] if extra else [
        ("x", "f4"), ("y", "f4"), ("z", "f4")]
    v = np.zeros(len(PTS), dt)
    for i, a in enumerate("xyz"):
        v[a] = PTS[:, i]
    faces = np.array([([0, 1, 2],)], dtype=[("vertex_indices", "i4", (3,))])
    buf = io.BytesIO()
    PlyData([PlyElement.describe(v, "vertex"), PlyElement.describe(faces, "face")], text=text,
            byte_order=byte_order).write(buf)
    return buf.getvalue()


def pcd_bytes(encoding, with_intensity=True) -> bytes:
    if with_intensity:
        pc = Pcd.from_xyzi_points(np.column_stack([PTS, RNG.uniform(size=len(PTS))]))
    else:
        pc = Pcd.from_xyz_points(PTS)
    buf = io.BytesIO()
    pc.save(buf, encoding=encoding)
    return buf.getvalue()


@pytest.mark.parametrize("text, order", [(True, "="), (False, "<"), (False, ">")])
def test_ply_from_plyfile(text, order):
    pts, holes = read_cloud(ply_bytes(text, order), ".ply")
    atol = 1e-6 if text else 0  # plyfile's ascii keeps ~7-8 significant digits
    np.testing.assert_allclose(pts, PTS.astype(np.float64), rtol=1e-6 if text else 0, atol=atol)
    assert holes == 0


@pytest.mark.parametrize("encoding", [Encoding.ASCII, Encoding.BINARY])
@pytest.mark.parametrize("intensity", [True, False])
def test_pcd_from_pypcd4(encoding, intensity):
    pts, _ = read_cloud(pcd_bytes(encoding, intensity), ".pcd")
    exact = encoding is Encoding.BINARY
    np.testing.assert_allclose(pts, PTS.astype(np.float64), rtol=0 if exact else 1e-7,
                               atol=0 if exact else 1e-6)


def test_npy_plain_and_structured_with_holes():
    arr = PTS.astype(np.float64)
    arr[7, 2] = np.nan
    buf = io.BytesIO()
    np.save(buf, arr)
    pts, holes = read_cloud(buf.getvalue(), ".npy")
    assert holes == 1 and len(pts) == len(PTS) - 1
    np.testing.assert_array_equal(pts, np.delete(arr, 7, axis=0))
    rec = np.zeros(len(PTS), [("x", "f4"), ("y", "f4"), ("z", "f4"), ("t", "f8")])
    for i, a in enumerate("xyz"):
        rec[a] = PTS[:, i]
    buf = io.BytesIO()
    np.save(buf, rec)
    np.testing.assert_array_equal(read_cloud(buf.getvalue(), ".NPY")[0], PTS)


@pytest.mark.parametrize("data, suffix, reason", [
    (b"hello", ".npy", ".npy: not a numpy array file"),
    (b"ply\nformat ascii 1.0\nelement vertex 3\n", ".ply", "no end_header line"),
    (b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
     b"property float z\nend_header\n1 2 3\n", ".ply", "1 vertex lines, the header says 3"),
    (b"ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty float x\nproperty float y"
     b"\nproperty float z\nend_header\n" + b"\0" * 12, ".ply", "12 bytes of vertex data"),
    (b"ply\nformat ascii 1.0\nelement face 1\nend_header\n", ".ply", "before vertex"),
    (b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float q\n"
     b"property float z\nend_header\n1 2 3\n", ".ply", "no fields ['y']"),
    (b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nPOINTS 2\nDATA binary\n" + b"\0" * 8,
     ".pcd", "8 bytes of data"),
    (b"FIELDS x y\nSIZE 4 4\nTYPE F F\nCOUNT 1 1\nPOINTS 1\nDATA ascii\n1 2\n", ".pcd",
     "no fields ['z']"),
    (b"FIELDS x y z\nSIZE 4 4\nTYPE F F F\nPOINTS 1\nDATA ascii\n1 2 3\n", ".pcd",
     "must list every field"),
    (b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nPOINTS 1\nDATA ascii\n1 2 x\n", ".pcd",
     "not numbers"),
    (b"", ".las", "unknown point-cloud file kind"),
])  # fmt: skip
def test_broken_files_are_named(data, suffix, reason):
    with pytest.raises(CloudFileError) as err:
        read_cloud(data, suffix)
    assert reason in str(err.value) and "\n" not in str(err.value)


def test_compressed_pcd_is_refused_by_name():
    head = pcd_bytes(Encoding.BINARY).split(b"DATA binary\n")[0]
    with pytest.raises(CloudFileError, match="binary_compressed"):
        read_cloud(head + b"DATA binary_compressed\n\x10\0\0\0", ".pcd")
