"""common.structs: kernel structures are built by name, and a mismatch is a named error."""

from typing import NamedTuple

import numpy as np
import pytest
from numba import njit
from numba.typed import List

from common.structs import StructFieldError, build, record


class Pair(NamedTuple):
    idx: np.ndarray
    val: np.ndarray
    scale: float
    LAYOUT = {"idx": (np.int64, 1), "val": (np.float64, 2), "scale": float}


POINT = np.dtype([("mass", "f8"), ("pos", "f8", (3,)), ("bits", "i8")])


def fields():
    return {"idx": np.arange(3), "val": np.ones((2, 3)), "scale": 2}


def test_a_reordered_dict_builds_the_same_structure():
    f = fields()
    a = build(Pair, f)
    b = build(Pair, dict(reversed(list(f.items()))))
    for name in Pair._fields[:2]:
        assert getattr(a, name) is f[name] and getattr(b, name) is f[name]
    assert a.scale == b.scale == 2.0 and isinstance(a.scale, float)


@pytest.mark.parametrize("drop", ["idx", "val", "scale"])
def test_a_missing_field_is_named(drop):
    f = fields()
    del f[drop]
    with pytest.raises(StructFieldError, match=f"missing fields \\['{drop}'\\]"):
        build(Pair, f)


def test_an_unknown_field_is_named():
    with pytest.raises(StructFieldError, match="unknown fields \\['extra'\\]"):
        build(Pair, {**fields(), "extra": 1.0})


@pytest.mark.parametrize(
    ("name", "value"),
    [("idx", np.arange(3.0)),  # float where int64 is laid out: idx and val swapped, say
     ("val", np.ones(3)),  # wrong number of dimensions
     ("val", np.ones((3, 2)).T),  # not C-contiguous: would compile another specialisation
     ("idx", [0, 1, 2]),  # not an array
     ("scale", "x")],
)
def test_a_field_of_the_wrong_kind_is_named(name, value):
    with pytest.raises(StructFieldError, match=f"Pair.{name}"):
        build(Pair, {**fields(), name: value})


def test_a_record_is_filled_and_read_by_name():
    r = record(POINT, {"pos": [1.0, 2.0, 3.0], "bits": 7, "mass": 0.5})
    assert r.shape == (1,) and not r.flags.writeable
    assert r[0]["mass"] == 0.5 and r[0]["bits"] == 7
    np.testing.assert_array_equal(r[0]["pos"], [1.0, 2.0, 3.0])


@njit(cache=False)
def _read_record(r):
    return r[0].mass + 10.0 * r[0].pos[2] + 100.0 * r[0].bits


def test_a_kernel_reads_a_record_by_name():
    r = record(POINT, {"mass": 0.5, "pos": [1.0, 2.0, 3.0], "bits": 7})
    assert _read_record(r) == 0.5 + 30.0 + 700.0


@pytest.mark.parametrize(
    ("change", "match"),
    [({"mass": None}, "missing fields \\['mass'\\]"),
     ({"spin": 1.0}, "unknown fields \\['spin'\\]"),
     ({"pos": [1.0, 2.0]}, "pos: expected the shape \\(3,\\)"),
     ({"mass": "heavy"}, "mass: expected numbers")],
)
def test_a_record_mismatch_is_named(change, match):
    f = {"mass": 0.5, "pos": [1.0, 2.0, 3.0], "bits": 7}
    for k, v in change.items():
        if v is None:
            del f[k]
        else:
            f[k] = v
    with pytest.raises(StructFieldError, match=match):
        record(POINT, f)


@njit(cache=False)
def _carry_here(value):
    """``carry``'s body, uncached: the cached one must never see a type defined in a test
    (numba's cache index would then name this module, and every process that cannot import
    ``tests`` would fail to load the cache: the daemon did, common/structs.py says so)."""
    box = List()
    box.append(value)
    return box


@njit(cache=False)
def _read_carried(box):
    p = box[0]
    return p.val[1, 2] + p.scale * p.idx[2]


def test_a_carrier_shares_the_arrays():
    s = build(Pair, fields())
    box = _carry_here(s)
    assert _read_carried(box) == 1.0 + 2.0 * 2
    s.val[1, 2] = 5.0  # the carrier holds the same buffers, not copies
    assert _read_carried(box) == 5.0 + 2.0 * 2
