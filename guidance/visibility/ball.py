"""Visibility of the vehicle's whole body: a ball of radius r, hidden only if all of it is.

    V_ball(x) = 1 if some voxel y with |y - x| <= r + h is seen (V(y) >= SEEN), else 0,
    h = half a voxel diagonal

The margin h makes the footprint hold every voxel that any point of the ball at x's centre
falls in, so a voxel is called hidden only if every voxel the ball touches is (the hidden set
eroded by the ball: the seen set dilated). Computed for occupied voxels too, so that
interpolating V_ball next to a wall does not fall toward the wall's zeros. On a field of 0 and
1 (field.raw_field) this is the grey dilation; on a soft field it is the grey dilation's
"seen" (max >= SEEN exactly when some voxel >= SEEN), made 0 / 1.

Cost: binary, so each z-column of the grid is a bitset (64 voxels a word): the ball as
z-columns (dx, dy, half height H), each column's bitset ORed with its shifts by -H..H, then
one OR over the (dx, dy) offsets: about 40 word operations per column instead of 40 float
maxima per voxel. ``ball_of_bits`` starts from the bits themselves (exact.refine_bits writes
them): 0.26 ms on the L-wall cage, of which unpacking to float32 0.06.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numba import njit

from guidance.errors import InvalidInputError
from guidance.visibility.detection import SEEN


def ball_columns(radius: float, resolution: float) -> np.ndarray:
    """The footprint as z-columns: rows (dx, dy, h), the offsets (dx, dy, -h..h) within
    radius + half a voxel diagonal (in voxels)."""
    reach = radius / resolution + 0.5 * np.sqrt(3.0)
    n = int(np.floor(reach))
    rows = []
    for dx in range(-n, n + 1):
        for dy in range(-n, n + 1):
            left = reach * reach + 1e-9 - dx * dx - dy * dy
            if left >= 0.0:
                rows.append((dx, dy, int(np.floor(np.sqrt(left)))))
    return np.array(rows, dtype=np.int64)


@njit(cache=True, nogil=True)
def _pack(V, level):
    """bits (nx, ny, words) uint64: bit k % 64 of word k // 64 is V[i, j, k] >= level."""
    nx, ny, nz = V.shape
    nw = (nz + 63) // 64
    bits = np.empty((nx, ny, nw), dtype=np.uint64)
    for i in range(nx):
        for j in range(ny):
            for w in range(nw):
                word = np.uint64(0)
                for b in range(min(64, nz - 64 * w)):
                    seen = np.uint64(V[i, j, 64 * w + b] >= level)
                    word |= seen << np.uint64(b)
                bits[i, j, w] = word
    return bits


@njit(cache=True, nogil=True)
def _zdilate(bits, h, nz):
    """Each column's bitset ORed with its shifts by -h..h (0 < h < 64), clipped to nz bits."""
    nx, ny, nw = bits.shape
    out = bits.copy()
    top = nz - 64 * (nw - 1)  # bits used in the last word
    keep = (np.uint64(1) << np.uint64(top)) - np.uint64(1) if top < 64 else ~np.uint64(0)
    for i in range(nx):
        for j in range(ny):
            for w in range(nw):
                x = bits[i, j, w]
                lo = bits[i, j, w - 1] if w > 0 else np.uint64(0)
                hi = bits[i, j, w + 1] if w + 1 < nw else np.uint64(0)
                acc = x
                for s in range(1, h + 1):
                    up = (x << np.uint64(s)) | (lo >> np.uint64(64 - s))
                    down = (x >> np.uint64(s)) | (hi << np.uint64(64 - s))
                    acc |= up | down
                out[i, j, w] = acc & keep if w == nw - 1 else acc
    return out


@njit(cache=True, nogil=True)
def _dilate(Z, cols):
    """out[i, j] = OR over rows (dx, dy, h) of Z[h][i + dx, j + dy] (outside the grid: 0);
    (j, word) flattened, so that a row is one contiguous run per i."""
    H1, nx, ny, nw = Z.shape
    P = ny * nw
    Zf = Z.reshape(H1, nx, P)
    out = np.zeros((nx, P), dtype=np.uint64)
    for n in range(cols.shape[0]):
        dx, off, h = cols[n, 0], cols[n, 1] * nw, cols[n, 2]
        q0, q1 = max(0, -off), min(P, P - off)
        for i in range(max(0, -dx), min(nx, nx - dx)):
            src = Zf[h, i + dx, q0 + off : q1 + off]  # views from 0: the loop vectorises
            dst = out[i, q0:q1]
            for q in range(q1 - q0):
                dst[q] |= src[q]
    return out.reshape(nx, ny, nw)


@njit(cache=True, nogil=True)
def _unpack(bits, nz):
    """_pack's inverse: float32 (nx, ny, nz) of 0 / 1."""
    nx, ny, nw = bits.shape
    V = np.empty((nx, ny, nz), dtype=np.float32)
    for i in range(nx):
        for j in range(ny):
            for w in range(nw):
                x = bits[i, j, w]
                for b in range(min(64, nz - 64 * w)):  # through int32: the loop vectorises
                    V[i, j, 64 * w + b] = np.float32(np.int32((x >> np.uint64(b)) & np.uint64(1)))
    return V


@njit(cache=True, nogil=True)
def _ball_bits(bits, nz, cols):
    H = 0
    for n in range(cols.shape[0]):
        H = max(H, cols[n, 2])
    Z = np.empty((H + 1, *bits.shape), dtype=np.uint64)
    Z[0] = bits
    for h in range(1, H + 1):
        Z[h] = _zdilate(bits, h, nz)
    return _unpack(_dilate(Z, cols), nz)


@njit(cache=True, nogil=True)
def _ball(V, level, cols):
    return _ball_bits(_pack(V, level), V.shape[2], cols)


@lru_cache(maxsize=8)
def _columns(radius: float, resolution: float) -> np.ndarray:
    cols = ball_columns(radius, resolution)
    if cols[:, 2].max() >= 64:
        raise InvalidInputError(
            f"vehicle radius {radius} m is 64 voxels of {resolution} m or more: the ball's "
            "z-shifts work within one 64-voxel word"
        )
    return cols


def ball_visibility(V: np.ndarray, radius: float, resolution: float) -> np.ndarray:
    """V_ball (float32, 0 / 1) of the field V for a body of ``radius`` m; V's "seen" when
    radius = 0."""
    cols = _columns(float(max(radius, 0.0)), float(resolution))
    return _ball(V, np.float32(SEEN), cols)


def ball_of_bits(bits: np.ndarray, nz: int, radius: float, resolution: float) -> np.ndarray:
    """ball_visibility of the field whose "seen" set is ``bits`` (uint64 (nx, ny, words): bit
    k % 64 of word k // 64 of column (i, j) is voxel (i, j, k), as _pack lays it out)."""
    cols = _columns(float(max(radius, 0.0)), float(resolution))
    return _ball_bits(bits, int(nz), cols)


def unpack_bits(bits: np.ndarray, nz: int) -> np.ndarray:
    """The 0 / 1 float32 field (nx, ny, nz) of ``bits`` (ball_of_bits's layout)."""
    return _unpack(bits, int(nz))
