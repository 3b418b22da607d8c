"""Named structures for numba kernels: typing.NamedTuple classes built by name, checked per field.

A kernel that takes a NamedTuple reads ``data.field`` instead of ``arg[OFFSET]``, so a field
added, dropped or moved in the class cannot shift the others silently. ``build`` is the one way
in: it takes every field by name (a missing or unknown name is a ``StructFieldError``), and it
checks each field against the class's ``LAYOUT`` (name -> dtype and number of dimensions of a
C-contiguous array, or ``float`` / ``int`` / ``bool`` for a scalar): a wrong array would
otherwise compile a second specialisation of every kernel, or fail deep inside one.

``record`` is the same for a fixed-size block of numbers (scalars and small fixed-shape
arrays): a one-element NumPy structured array, read in a kernel as ``p[0].name``. Numba types
it in C like any array (0.1 us a call, against about 1 us for a NamedTuple of tuples and 1.4 us
for a carrier), so it suits a kernel Python calls at a high rate (the SITL's physics step).

Why NamedTuples (docs/decisions.md, "Kernel interfaces"): numba compiles them as plain structs
(no per-field cost inside a kernel), and cache=True keeps working; a structref proxy compiles
its constructor and boxing anew in every process (0.3-0.8 s), a jitclass cannot be cached.

``carry`` puts a structure in a one-element numba typed list, for a kernel that Python calls
often with the same structure: numba types a NamedTuple argument in Python on every call
(about 0.3 us a field), a typed list in C, once (the kernel reads ``box[0]``).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numba import njit
from numba.typed import List


class StructFieldError(ValueError):
    """A kernel structure was built with a field missing, unknown, or of the wrong kind."""


def build(cls, fields: Mapping):
    """``cls(**fields)`` once names and kinds match ``cls._fields`` and ``cls.LAYOUT``."""
    spec = _SPECS.get(cls) or _spec(cls)
    if len(fields) != len(spec) or any(name not in fields for name, _, _ in spec):
        names = cls._fields
        missing = [n for n in names if n not in fields]
        unknown = [n for n in fields if n not in names]
        raise StructFieldError(
            f"{cls.__name__}: missing fields {missing}, unknown fields {unknown}")
    values = []
    for name, scalar, want in spec:
        value = fields[name]
        if scalar is not None:
            try:
                value = scalar(value)
            except (TypeError, ValueError):
                raise StructFieldError(f"{cls.__name__}.{name}: expected a {scalar.__name__}, "
                                       f"got {value!r}") from None
        elif want is not None and not (type(value) is np.ndarray and value.dtype == want[0]
                                       and value.ndim == want[1] and value.flags.c_contiguous):
            got = (f"a {value.ndim}-d {value.dtype} array" if isinstance(value, np.ndarray)
                   else type(value).__name__)
            raise StructFieldError(
                f"{cls.__name__}.{name}: expected a C-contiguous {want[1]}-d "
                f"{want[0].name} array, got {got}")
        values.append(value)
    return cls._make(values)


_SPECS: dict = {}


def _spec(cls) -> list:
    """(name, scalar type or None, (dtype, ndim) or None) per field of ``cls``, once."""
    layout = getattr(cls, "LAYOUT", {})
    spec = []
    for name in cls._fields:
        want = layout.get(name)
        if want is float or want is int or want is bool:
            spec.append((name, want, None))
        elif want is not None:
            spec.append((name, None, (np.dtype(want[0]), want[1])))
        else:
            spec.append((name, None, None))
    _SPECS[cls] = spec
    return spec


@njit(cache=True)
def carry(value):
    """A one-element typed list holding ``value`` (its arrays shared, not copied). Cached: call
    it only with types of the package, never one defined in a test or a script (the cache index
    names each type's module; a process that cannot import it fails to load the cache)."""
    box = List()
    box.append(value)
    return box


def record(dtype: np.dtype, fields: Mapping) -> np.ndarray:
    """A read-only (1,) structured array of ``dtype`` filled by name from ``fields`` (every
    field of the dtype, no other; each value of the field's shape)."""
    names = dtype.names
    missing = [n for n in names if n not in fields]
    unknown = [n for n in fields if n not in names]
    if missing or unknown:
        raise StructFieldError(f"record: missing fields {missing}, unknown fields {unknown}")
    out = np.zeros(1, dtype)
    for name in names:
        kind = dtype.fields[name][0]
        shape = kind.shape
        try:
            value = np.asarray(fields[name], dtype=kind.base)
        except (TypeError, ValueError):
            raise StructFieldError(f"{name}: expected numbers, got {fields[name]!r}") from None
        if value.shape != shape:
            raise StructFieldError(f"{name}: expected the shape {shape}, got {value.shape}")
        out[0][name] = value
    out.flags.writeable = False
    return out
