"""Point-cloud files as bytes -> points (N, 3) float64 (sans-I/O: the caller reads the file).

    .npy   an (N, 3) numeric array, or a structured array with fields x, y, z (no pickles)
    .ply   vertex x, y, z of ``format ascii 1.0``, ``binary_little_endian 1.0`` or
           ``binary_big_endian 1.0``; vertex must be the first element (later ones, faces, are
           not read); scalar properties only in it
    .pcd   ``DATA ascii`` or ``DATA binary`` (fields x, y, z among any others, SIZE/TYPE/COUNT
           per field); ``binary_compressed`` (LZF) is refused by name

Rows with a NaN or infinite coordinate (PCD's holes) are dropped, and counted. Anything else
wrong raises ``CloudFileError`` with one line naming the file kind and the problem.
"""

from __future__ import annotations

import io

import numpy as np

from protocol.errors import ProtocolError

_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
    "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}  # fmt: skip
_PCD_TYPES = {("F", 4): "f4", ("F", 8): "f8", ("I", 1): "i1", ("I", 2): "i2", ("I", 4): "i4",
              ("I", 8): "i8", ("U", 1): "u1", ("U", 2): "u2", ("U", 4): "u4", ("U", 8): "u8"}
SUFFIXES = (".npy", ".ply", ".pcd")


class CloudFileError(ProtocolError):
    """A point-cloud file this module does not read; the message says why."""


def read_cloud(data: bytes, suffix: str) -> tuple[np.ndarray, int]:
    """(points (N, 3) float64, rows dropped for a non-finite coordinate) of a file's bytes."""
    suffix = suffix.lower()
    if suffix == ".npy":
        pts = _npy(data)
    elif suffix == ".ply":
        pts = _ply(data)
    elif suffix == ".pcd":
        pts = _pcd(data)
    else:
        raise CloudFileError(f"unknown point-cloud file kind {suffix!r}; expected {SUFFIXES}")
    finite = np.all(np.isfinite(pts), axis=1)
    return pts[finite], int((~finite).sum())


def _npy(data: bytes) -> np.ndarray:
    try:
        arr = np.load(io.BytesIO(data), allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:
        raise CloudFileError(f".npy: not a numpy array file ({exc})") from None
    if arr.dtype.names:
        missing = [a for a in "xyz" if a not in arr.dtype.names]
        if missing:
            raise CloudFileError(f".npy: structured array without fields {missing}")
        return np.column_stack([arr[a].ravel() for a in "xyz"]).astype(np.float64)
    if arr.ndim != 2 or arr.shape[1] != 3 or arr.dtype.kind not in "fiu":
        raise CloudFileError(f".npy: expected an (N, 3) numeric array, got {arr.shape} "
                             f"{arr.dtype}")
    return arr.astype(np.float64)


def _header(data: bytes, end: bytes, kind: str, limit: int = 65536) -> tuple[list[str], int]:
    """Header lines (decoded) and the offset of the body: up to and including ``end``'s line."""
    lines, pos = [], 0
    while pos < min(len(data), limit):
        nl = data.find(b"\n", pos)
        if nl < 0:
            break
        line = data[pos:nl].decode("ascii", "replace").strip()
        pos = nl + 1
        if line.startswith("#") or not line:
            continue
        lines.append(line)
        if line.split()[0].encode() == end:
            return lines, pos
    raise CloudFileError(f"{kind}: no {end.decode()} line in the first {limit} bytes")


def _xyz(rec: np.ndarray, kind: str) -> np.ndarray:
    missing = [a for a in "xyz" if a not in (rec.dtype.names or ())]
    if missing:
        raise CloudFileError(f"{kind}: no fields {missing} (fields: {list(rec.dtype.names or ())})")
    return np.column_stack([rec[a] for a in "xyz"]).astype(np.float64)


def _ply(data: bytes) -> np.ndarray:
    if not data.startswith(b"ply"):
        raise CloudFileError(".ply: does not start with 'ply'")
    lines, body = _header(data, b"end_header", ".ply")
    fmt, n, props, element = None, None, [], None
    for line in lines[1:]:
        w = line.split()
        if w[0] == "format" and len(w) >= 2:
            fmt = w[1]
        elif w[0] == "element" and len(w) == 3:
            if element == "vertex":
                break  # later elements are not read
            element = w[1]
            if element != "vertex":
                raise CloudFileError(f".ply: element {w[1]!r} before vertex (vertex must be first)")
            n = _count(w[2], ".ply vertex count")
        elif w[0] == "property" and element == "vertex":
            if len(w) != 3 or w[1] not in _PLY_TYPES:
                raise CloudFileError(f".ply: vertex property {' '.join(w[1:])!r} is not a scalar "
                                     f"of {sorted(set(_PLY_TYPES))}")
            props.append((w[2], _PLY_TYPES[w[1]]))
    if n is None:
        raise CloudFileError(".ply: no vertex element")
    if fmt == "ascii":
        rows = data[body:].decode("ascii", "replace").splitlines()[:n]
        if len(rows) < n:
            raise CloudFileError(f".ply: {len(rows)} vertex lines, the header says {n}")
        try:
            table = np.array([r.split()[: len(props)] for r in rows], dtype=np.float64)
        except ValueError:
            raise CloudFileError(".ply: a vertex line is not numbers") from None
        if table.shape != (n, len(props)):
            raise CloudFileError(f".ply: vertex lines of {len(props)} numbers expected")
        rec = np.zeros(n, [(name, "f8") for name, _ in props])
        for i, (name, _) in enumerate(props):
            rec[name] = table[:, i]
        return _xyz(rec, ".ply")
    order = {"binary_little_endian": "<", "binary_big_endian": ">"}.get(fmt)
    if order is None:
        raise CloudFileError(f".ply: format {fmt!r}; expected ascii, binary_little_endian or "
                             "binary_big_endian")
    dtype = np.dtype([(name, order + t) for name, t in props])
    if len(data) - body < n * dtype.itemsize:
        raise CloudFileError(f".ply: {len(data) - body} bytes of vertex data; {n} vertices of "
                             f"{dtype.itemsize} bytes need {n * dtype.itemsize}")
    return _xyz(np.frombuffer(data, dtype, count=n, offset=body), ".ply")


def _count(text: str, what: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise CloudFileError(f"{what}: {text!r} is not an integer") from None
    if n < 0:
        raise CloudFileError(f"{what}: {n} is negative")
    return n


def _pcd(data: bytes) -> np.ndarray:
    lines, body = _header(data, b"DATA", ".pcd")
    head = {line.split()[0].upper(): line.split()[1:] for line in lines}
    fields = head.get("FIELDS", [])
    sizes, types = head.get("SIZE", []), head.get("TYPE", [])
    counts = head.get("COUNT", ["1"] * len(fields))
    if not fields or not len(fields) == len(sizes) == len(types) == len(counts):
        raise CloudFileError(".pcd: FIELDS, SIZE, TYPE and COUNT must list every field")
    if "POINTS" in head:
        n = _count(head["POINTS"][0], ".pcd POINTS")
    else:
        n = _count(head.get("WIDTH", ["0"])[0], ".pcd WIDTH") * _count(
            head.get("HEIGHT", ["1"])[0], ".pcd HEIGHT")
    layout = []
    for f, s, t, c in zip(fields, sizes, types, counts, strict=True):
        kind = _PCD_TYPES.get((t.upper(), _count(s, f".pcd SIZE of {f}")))
        if kind is None:
            raise CloudFileError(f".pcd: field {f!r} has TYPE {t} SIZE {s}, not a number type")
        cnt = _count(c, f".pcd COUNT of {f}")
        layout.append((f, kind, cnt))
    mode = head["DATA"][0].lower() if head["DATA"] else ""
    if mode == "ascii":
        cols = sum(c for _, _, c in layout)
        rows = data[body:].decode("ascii", "replace").split("\n")
        rows = [r for r in rows if r.strip()][:n]
        try:
            table = np.array([r.split() for r in rows], dtype=np.float64)
        except ValueError:
            raise CloudFileError(".pcd: a data line is not numbers (or not all the same length)"
                                 ) from None
        if table.shape != (n, cols) and not (n == 0 and table.size == 0):
            raise CloudFileError(f".pcd: {table.shape[0]} data lines of {cols} numbers expected, "
                                 f"the header says {n} points")
        starts = np.cumsum([0] + [c for _, _, c in layout])
        col = {f: starts[i] for i, (f, _, _) in enumerate(layout)}
        missing = [a for a in "xyz" if a not in col]
        if missing:
            raise CloudFileError(f".pcd: no fields {missing} (fields: {fields})")
        return table[:, [col[a] for a in "xyz"]] if n else np.zeros((0, 3))
    if mode == "binary":
        dtype = np.dtype([(f, "<" + k, (c,)) if c > 1 else (f, "<" + k) for f, k, c in layout])
        if len(data) - body < n * dtype.itemsize:
            raise CloudFileError(f".pcd: {len(data) - body} bytes of data; {n} points of "
                                 f"{dtype.itemsize} bytes need {n * dtype.itemsize}")
        return _xyz(np.frombuffer(data, dtype, count=n, offset=body), ".pcd")
    if mode == "binary_compressed":
        raise CloudFileError(".pcd: DATA binary_compressed (LZF) is not read; save it as binary "
                             "or ascii")
    raise CloudFileError(f".pcd: DATA {mode!r}; expected ascii or binary")
