"""Vehicle files: the shipped vehicles load and fly; every malformed field is named."""

from __future__ import annotations

import json
from importlib import resources

import numpy as np
import pytest

from common.vehicle import VehicleError, load_vehicle, parse_vehicle, shipped_vehicles
from guidance.model import F450, VehicleParams


def _raw(name: str) -> dict:
    return json.loads((resources.files("common") / "vehicles" / f"{name}.json").read_text())


@pytest.mark.parametrize("name", ["f450", "crazyflie"])
def test_shipped_vehicles_are_consistent(name):
    p = load_vehicle(name)
    assert p.hover_thrust_fraction == pytest.approx(
        p.mass * p.g / (4 * p.k_thrust * p.omega_max**2)
    )
    assert 4 * p.k_thrust * p.hover_rotor_speed**2 == pytest.approx(p.mass * p.g)
    assert p.max_thrust == pytest.approx(4 * p.k_thrust * p.omega_max**2)
    vp = VehicleParams.from_vehicle(p)
    assert vp.mass == p.mass and vp.inertia == tuple(np.diag(p.inertia))
    assert 0.2 < p.hover_thrust_fraction < 0.7


def test_the_guidance_f450_is_the_vehicle_file():
    raw = _raw("f450")  # read here, not through the loader
    assert F450.mass == raw["mass_kg"]["value"]
    assert F450.inertia == tuple(raw["inertia_kg_m2"]["value"])
    assert F450.g == raw["g_m_s2"]["value"]


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda d: d.update(mass_typo={"value": 1}), "mass_typo"),
        (lambda d: d.pop("k_thrust_N_s2"), "k_thrust_N_s2"),
        (lambda d: d["mass_kg"].update(value=-1.0), "mass"),
        (lambda d: d["mass_kg"].update(value=50.0), "cannot lift"),
        (lambda d: d["rotor_directions"].update(value=[1, 1, 1, -1]), "rotor_directions"),
        (lambda d: d["inertia_kg_m2"].update(value=[1.0, 2.0]), "inertia_kg_m2"),
        (lambda d: d["collision_radius_m"].update(value=-0.1), "collision_radius"),
        (lambda d: d["mass_kg"].update(value="heavy"), "mass_kg"),
    ],
)
def test_bad_vehicle_files_are_refused_by_name(edit, message):
    data = _raw("f450")
    edit(data)
    with pytest.raises(VehicleError, match=message):
        parse_vehicle(data, "test.json")


def test_unknown_vehicle_name_lists_the_shipped_ones():
    assert {"f450", "crazyflie"} <= set(shipped_vehicles())
    with pytest.raises(VehicleError, match="crazyflie"):
        load_vehicle("no_such_vehicle")


def test_a_vehicle_file_by_path(tmp_path):
    data = _raw("crazyflie")
    data["mass_kg"]["value"] = 0.032
    path = tmp_path / "heavier.json"
    path.write_text(json.dumps(data))
    v = load_vehicle(path)
    assert (v.name, v.mass) == ("crazyflie", 0.032)
    bad = tmp_path / "bad.json"
    bad.write_text("{")
    with pytest.raises(VehicleError, match="not valid JSON"):
        load_vehicle(bad)
    with pytest.raises(VehicleError, match="cannot read vehicle file"):
        load_vehicle(tmp_path / "missing.json")
