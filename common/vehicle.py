"""The vehicle description: the quantities of thesis chapter 3, from one JSON file per vehicle.

The SITL's physics (sitl/params.py) and the guidance's linear model (guidance.model.F450) are
both built from these files, so a vehicle is defined once.

Symbols (thesis -> field)
    m (3.5)            mass                 kg
    I (3.7)            inertia              (3, 3) kg m^2, about the reference point A, FRD axes
    l (3.10)           arm_length           m, rotor distance from A
    c_T (3.10)         c_torque             m, yaw torque per newton of rotor thrust
    k (3.11)           k_thrust             N s^2, T_i = k Omega_i^2
    I_P (3.7)          rotor_inertia        kg m^2, each rotor about its spin axis
    r_C (3.5)          r_C                  (3,) m, centre of mass relative to A, FRD
    Omega_P,i (3.7)    limited by omega_max rad/s; lag motor_time_constant s
    F (3.5)            drag_linear          (3,) N s/m, F = -diag(drag_linear) v_air_frd

A file (``common/vehicles/<name>.json``) holds each quantity as
``"mass_kg": {"value": 1.2, "source": "...", "guessed": true}``; the unit is in the key.
Rotor spin directions are +1 when the spin vector points along body +z (FRD down, i.e.
clockwise seen from above); they set the sign of each rotor's yaw torque and gyroscopic term.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from common.resources import check_object, load_json, shipped
from common.validate import check_fields


class VehicleError(ValueError):
    """A vehicle file is missing, malformed, or describes a vehicle that cannot fly."""


# key in the JSON file -> (field name, shape); every key carries its unit.
_QUANTITIES: dict[str, tuple[str, tuple[int, ...]]] = {
    "mass_kg": ("mass", ()),
    "inertia_kg_m2": ("inertia", (3,)),  # principal moments; a (3, 3) matrix is accepted too
    "arm_length_m": ("arm_length", ()),
    "k_thrust_N_s2": ("k_thrust", ()),
    "c_torque_m": ("c_torque", ()),
    "rotor_inertia_kg_m2": ("rotor_inertia", ()),
    "motor_time_constant_s": ("motor_time_constant", ()),
    "omega_max_rad_s": ("omega_max", ()),
    "drag_linear_N_s_m": ("drag_linear", (3,)),
    "r_C_m": ("r_C", (3,)),
    "rotor_directions": ("rotor_directions", (4,)),
    "collision_radius_m": ("collision_radius", ()),
    "ground_friction": ("ground_friction", ()),
    "g_m_s2": ("g", ()),
}
_OPTIONAL = {
    "r_C_m",
    "drag_linear_N_s_m",
    "g_m_s2",
    "ground_friction",
    "collision_radius_m",
    "rotor_directions",
}
_TOP_KEYS = {"name", "description", "layout"} | set(_QUANTITIES)
LAYOUTS = ("plus", "x")


def rotor_positions(layout: str, arm_length: float) -> np.ndarray:
    """(4, 3) rotor hub positions in FRD relative to A.

    "plus" is the thesis's (3.10): rotor 1 front (+x), 2 right (+y), 3 back, 4 left, which
    gives u2 = l (T4 - T2) and u3 = l (T1 - T3). "x" turns that pattern by 45 degrees
    (1 front-right, 2 back-right, 3 back-left, 4 front-left), keeping the cyclic order.
    """
    if layout not in LAYOUTS:
        raise VehicleError(f"layout: expected one of {LAYOUTS}, got {layout!r}")
    angle0 = 0.0 if layout == "plus" else np.pi / 4
    angles = angle0 + np.arange(4) * np.pi / 2  # measured from +x towards +y (clockwise from above)
    return np.column_stack([arm_length * np.cos(angles), arm_length * np.sin(angles), np.zeros(4)])


@dataclass(frozen=True, eq=False)
class Vehicle:
    """One quadrotor, SI units, FRD body axes (the symbols are the module docstring's).

    mass                 kg
    inertia              (3, 3) kg m^2 about A (three principal moments are accepted)
    arm_length           m, A to each rotor hub
    k_thrust             N s^2, rotor thrust T = k Omega^2
    c_torque             m, rotor yaw torque per newton of thrust
    rotor_inertia        kg m^2, one rotor about its spin axis
    motor_time_constant  s, first-order rotor-speed lag
    omega_max            rad/s, rotor speed limit
    drag_linear          (3,) N s/m, body-axis linear drag
    r_C                  (3,) m, centre of mass from A
    rotor_directions     (4,) +1 / -1 spin senses (two of each)
    layout               "plus" (the thesis's) or "x"
    collision_radius     m, the ball around A that must stay clear of obstacles
    ground_friction      Coulomb coefficient of the landing gear, dimensionless
    g                    m/s^2
    """

    name: str
    mass: float
    inertia: np.ndarray
    arm_length: float
    k_thrust: float
    c_torque: float
    rotor_inertia: float
    motor_time_constant: float
    omega_max: float
    drag_linear: np.ndarray = field(default_factory=lambda: np.zeros(3))
    r_C: np.ndarray = field(default_factory=lambda: np.zeros(3))
    rotor_directions: np.ndarray = field(default_factory=lambda: np.array([1.0, -1.0, 1.0, -1.0]))
    layout: str = "plus"
    collision_radius: float = 0.0
    ground_friction: float = 0.5
    g: float = 9.80665
    description: str = ""

    def __post_init__(self) -> None:
        check_fields(
            self, VehicleError,
            positive=("mass", "arm_length", "k_thrust", "c_torque", "rotor_inertia",
                      "motor_time_constant", "omega_max", "g"),
            non_negative=("collision_radius", "ground_friction"),
        )
        inertia = np.asarray(self.inertia, float)
        if inertia.shape == (3,):
            inertia = np.diag(inertia)
        if inertia.shape != (3, 3) or not np.all(np.isfinite(inertia)):
            raise VehicleError(
                f"inertia: expected 3 principal moments or a 3x3 matrix, got {self.inertia!r}"
            )
        if not np.allclose(inertia, inertia.T) or np.any(np.linalg.eigvalsh(inertia) <= 0):
            raise VehicleError("inertia: must be symmetric positive definite")
        object.__setattr__(self, "inertia", inertia)
        for name, n in (("drag_linear", 3), ("r_C", 3), ("rotor_directions", 4)):
            arr = np.asarray(getattr(self, name), float)
            if arr.shape != (n,) or not np.all(np.isfinite(arr)):
                raise VehicleError(
                    f"{name}: expected {n} finite numbers, got {getattr(self, name)!r}"
                )
            object.__setattr__(self, name, arr)
        if np.any(self.drag_linear < 0):
            raise VehicleError(
                f"drag_linear: coefficients must be >= 0, got {self.drag_linear.tolist()}"
            )
        if set(np.abs(self.rotor_directions).tolist()) != {1.0} or self.rotor_directions.sum() != 0:
            raise VehicleError(
                "rotor_directions: expected two +1 and two -1 (balanced yaw torques), "
                f"got {self.rotor_directions.tolist()}"
            )
        rotor_positions(self.layout, self.arm_length)  # checks the layout name
        about_c = self.inertia_about_C  # m |r_C|^2 overflows for an absurd r_C: not finite
        if not np.all(np.isfinite(about_c)) or np.any(np.linalg.eigvalsh(about_c) <= 0):
            raise VehicleError(
                f"r_C: {self.r_C.tolist()} m is too far from A for this inertia "
                "(the inertia about the centre of mass would not be positive)"
            )
        if self.hover_thrust_fraction >= 0.95:
            raise VehicleError(
                f"the rotors cannot lift the vehicle: hover needs "
                f"{self.hover_thrust_fraction:.2f} of the maximum thrust "
                "(check k_thrust, omega_max, mass)"
            )

    # --- derived quantities ---
    @property
    def principal_inertia(self) -> tuple[float, float, float]:
        """The diagonal of ``inertia``, kg m^2 (the linear model's moments)."""
        return tuple(float(v) for v in np.diag(self.inertia))

    @property
    def rotor_positions(self) -> np.ndarray:
        """(4, 3) rotor hubs in FRD relative to A, m."""
        return rotor_positions(self.layout, self.arm_length)

    @property
    def max_rotor_thrust(self) -> float:
        """k Omega_max^2, N."""
        return self.k_thrust * self.omega_max**2

    @property
    def max_thrust(self) -> float:
        """Maximum collective thrust 4 k Omega_max^2, N."""
        return 4.0 * self.max_rotor_thrust

    @property
    def hover_thrust_fraction(self) -> float:
        """m g / (4 k Omega_max^2): what PX4 calls MPC_THR_HOVER."""
        return self.mass * self.g / self.max_thrust

    @property
    def hover_rotor_speed(self) -> float:
        """Omega at which four rotors carry the weight, rad/s (3.11)."""
        return float(np.sqrt(self.mass * self.g / (4.0 * self.k_thrust)))

    @property
    def inertia_about_C(self) -> np.ndarray:
        """I + m [r_C]x [r_C]x: the parallel-axis theorem taking (3.7)'s I from A to C."""
        rx = _skew(self.r_C)
        return self.inertia + self.mass * rx @ rx


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _quantity(source: str, key: str, entry, shape: tuple[int, ...]):
    if not isinstance(entry, dict) or "value" not in entry:
        raise VehicleError(f"{source}: '{key}' must be an object with 'value' and 'source'")
    extra = set(entry) - {"value", "source", "guessed"}
    if extra:
        raise VehicleError(f"{source}: '{key}' has unknown key(s) {sorted(extra)}")
    try:
        value = np.asarray(entry["value"], float)
    except (TypeError, ValueError):
        value = None
    if value is None:
        raise VehicleError(f"{source}: '{key}' value must be numeric, got {entry['value']!r}")
    if not (value.shape == shape or (key == "inertia_kg_m2" and value.shape == (3, 3))):
        want = shape or "scalar"
        raise VehicleError(f"{source}: '{key}' expected shape {want}, got {value.shape}")
    return float(value) if shape == () else value


def parse_vehicle(data: dict, source: str = "<vehicle>") -> Vehicle:
    """Build a Vehicle from a decoded vehicle file, checking every key."""
    check_object(data, _TOP_KEYS, source, VehicleError)
    kwargs: dict = {}
    for key, (name, shape) in _QUANTITIES.items():
        if key in data:
            kwargs[name] = _quantity(source, key, data[key], shape)
        elif key not in _OPTIONAL:
            raise VehicleError(f"{source}: missing '{key}'")
    try:
        return Vehicle(
            name=str(data.get("name", Path(source).stem)),
            layout=str(data.get("layout", "plus")),
            description=str(data.get("description", "")),
            **kwargs,
        )
    except VehicleError as exc:
        raise VehicleError(f"{source}: {exc}") from None


def load_vehicle(name_or_path: str | Path = "f450") -> Vehicle:
    """Load a shipped vehicle by name ("f450", "crazyflie") or a vehicle file by path."""
    data, source = load_json(name_or_path, "vehicles", "vehicle", VehicleError)
    return parse_vehicle(data, source)


def shipped_vehicles() -> list[str]:
    return shipped("vehicles")
