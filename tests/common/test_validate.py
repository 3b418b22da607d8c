"""check_fields: each rule refuses what it should, names the field, and normalises the value."""

from dataclasses import dataclass
from enum import Enum

import numpy as np
import pytest

from common.validate import check_fields


class Colour(Enum):
    RED = "red"


class Bad(ValueError):
    pass


@dataclass(frozen=True)
class Knobs:
    rate: object = 2
    floor: object = 0
    count: object = 3
    colour: object = "red"
    name: object = "x"

    def __post_init__(self):
        check_fields(self, Bad, positive=("rate",), non_negative=("floor",),
                     integers={"count": 1}, enums={"colour": Colour}, types={"name": str})


def test_good_values_are_normalised():
    k = Knobs(count=np.int64(4))
    assert (k.rate, k.floor, k.count, k.colour) == (2.0, 0.0, 4, Colour.RED)
    assert type(k.rate) is float and type(k.count) is int


@pytest.mark.parametrize("field, value", [
    ("rate", 0.0), ("rate", float("nan")), ("rate", True), ("rate", "fast"), ("floor", -1e-9),
    ("floor", float("inf")), ("count", 0), ("count", 2.0), ("count", True), ("colour", "blue"),
    ("name", 3),
])
def test_each_bad_value_is_named(field, value):
    with pytest.raises(Bad, match=f"^{field}: "):
        Knobs(**{field: value})
