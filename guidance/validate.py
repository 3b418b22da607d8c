"""Small argument checks shared by the guidance modules (one place, one wording).

``check_fields`` is ``common.validate.check_fields`` raising InvalidInputError: declare a
dataclass's positive, non-negative, integer, enum and typed fields in its ``__post_init__``.
"""

from __future__ import annotations

import numpy as np

from common import validate
from guidance.errors import InvalidInputError


def check_fields(obj, **rules) -> None:
    """``common.validate.check_fields(obj, InvalidInputError, **rules)``."""
    validate.check_fields(obj, InvalidInputError, **rules)


def as_array(name: str, value, shape: tuple[int | None, ...] | None = None) -> np.ndarray:
    """Return ``value`` as a finite float64 array, checking its shape.

    ``shape`` entries that are ``None`` match any length.
    """
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(
            f"{name}: expected a numeric array, got {type(value).__name__}"
        ) from exc
    if shape is not None:
        if arr.ndim != len(shape) or any(
            s is not None and s != a for s, a in zip(shape, arr.shape, strict=True)
        ):
            want = "(" + ", ".join("any" if s is None else str(s) for s in shape) + ")"
            raise InvalidInputError(f"{name}: expected shape {want}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"{name}: contains NaN or infinite values")
    return arr


def positive(name: str, value: float) -> float:
    """Return ``value`` as a float, checking that it is finite and > 0."""
    return validate.number(name, value, InvalidInputError)
