"""Field checks shared by every layer: one wording, one place; each caller names its own error.

``check_fields(obj, error, positive=..., non_negative=..., integers=..., enums=..., types=...)``
checks the named fields of a (frozen) dataclass in its ``__post_init__`` and normalises them
(numbers to float, enum values to their Enum), raising ``error`` with a one-line message that
names the field.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from enum import Enum


def number(name: str, value, error: type[Exception], *, minimum: float = 0.0,
           strict: bool = True) -> float:
    """``value`` as a finite float > ``minimum`` (``strict``) or >= it."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise error(f"{name}: expected a number, got {value!r}") from None
    if isinstance(value, bool) or not math.isfinite(v) or (v <= minimum if strict else v < minimum):
        sign = ">" if strict else ">="
        raise error(f"{name}: must be a finite number {sign} {minimum:g}, got {value!r}")
    return v


def integer(name: str, value, error: type[Exception], minimum: int) -> int:
    """``value`` as an int >= ``minimum`` (numpy integers accepted, bools refused)."""
    if isinstance(value, bool) or not hasattr(value, "__index__") or int(value) < minimum:
        raise error(f"{name}: expected an integer >= {minimum}, got {value!r}")
    return int(value)


def member(name: str, value, kind: type[Enum], error: type[Exception]) -> Enum:
    """``value`` as a member of ``kind`` (a member or its value)."""
    try:
        return kind(value)
    except ValueError:
        raise error(f"{name}: expected one of {[k.value for k in kind]}, got {value!r}") from None


def check_fields(
    obj,
    error: type[Exception],
    *,
    positive: Iterable[str] = (),
    non_negative: Iterable[str] = (),
    integers: Mapping[str, int] | None = None,
    enums: Mapping[str, type[Enum]] | None = None,
    types: Mapping[str, type | tuple[type, ...]] | None = None,
) -> None:
    """Check and normalise ``obj``'s fields: ``positive`` finite > 0, ``non_negative`` finite
    >= 0 (both stored as float), ``integers`` name -> minimum, ``enums`` name -> Enum type
    (stored as the member), ``types`` name -> the type(s) the value must be an instance of."""

    def store(name: str, value) -> None:
        object.__setattr__(obj, name, value)

    for name in positive:
        store(name, number(name, getattr(obj, name), error))
    for name in non_negative:
        store(name, number(name, getattr(obj, name), error, strict=False))
    for name, minimum in (integers or {}).items():
        store(name, integer(name, getattr(obj, name), error, minimum))
    for name, kind in (enums or {}).items():
        store(name, member(name, getattr(obj, name), kind, error))
    for name, kind in (types or {}).items():
        value = getattr(obj, name)
        if not isinstance(value, kind):
            kinds = kind if isinstance(kind, tuple) else (kind,)
            want = " or ".join(k.__name__ for k in kinds)
            raise error(f"{name}: expected {want}, got {value!r}")
