"""Vehicle parameters: the data of thesis chapter 3, loaded from JSON files with units and sources.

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

A data file (``sitl/params/<name>.json``) holds each quantity as
``"mass_kg": {"value": 1.2, "source": "...", "guessed": true}``; the unit is in the key.
Rotor spin directions are +1 when the spin vector points along body +z (FRD down, i.e.
clockwise seen from above); they set the sign of each rotor's yaw torque and gyroscopic term.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from guidance.model import VehicleParams


class VehicleParamsError(ValueError):
    """A vehicle parameter file is missing, malformed, or physically impossible."""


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
        raise VehicleParamsError(f"layout: expected one of {LAYOUTS}, got {layout!r}")
    angle0 = 0.0 if layout == "plus" else np.pi / 4
    angles = angle0 + np.arange(4) * np.pi / 2  # measured from +x towards +y (clockwise from above)
    return np.column_stack([arm_length * np.cos(angles), arm_length * np.sin(angles), np.zeros(4)])


@dataclass(frozen=True, eq=False)
class QuadParams:
    """Everything the nonlinear model (3.1)-(3.13) needs; SI units, FRD body axes."""

    name: str
    mass: float
    inertia: np.ndarray  # (3, 3)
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
        for name in (
            "mass",
            "arm_length",
            "k_thrust",
            "c_torque",
            "rotor_inertia",
            "motor_time_constant",
            "omega_max",
            "g",
        ):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not np.isfinite(v) or v <= 0:
                raise VehicleParamsError(f"{name}: must be a finite number > 0, got {v!r}")
            object.__setattr__(self, name, float(v))
        for name in ("collision_radius", "ground_friction"):
            v = float(getattr(self, name))
            if not np.isfinite(v) or v < 0:
                raise VehicleParamsError(f"{name}: must be a finite number >= 0, got {v!r}")
            object.__setattr__(self, name, v)
        inertia = np.asarray(self.inertia, float)
        if inertia.shape == (3,):
            inertia = np.diag(inertia)
        if inertia.shape != (3, 3) or not np.all(np.isfinite(inertia)):
            raise VehicleParamsError(
                f"inertia: expected 3 principal moments or a 3x3 matrix, got {self.inertia!r}"
            )
        if not np.allclose(inertia, inertia.T) or np.any(np.linalg.eigvalsh(inertia) <= 0):
            raise VehicleParamsError("inertia: must be symmetric positive definite")
        object.__setattr__(self, "inertia", inertia)
        for name, n in (("drag_linear", 3), ("r_C", 3), ("rotor_directions", 4)):
            arr = np.asarray(getattr(self, name), float)
            if arr.shape != (n,) or not np.all(np.isfinite(arr)):
                raise VehicleParamsError(
                    f"{name}: expected {n} finite numbers, got {getattr(self, name)!r}"
                )
            object.__setattr__(self, name, arr)
        if np.any(self.drag_linear < 0):
            raise VehicleParamsError(
                f"drag_linear: coefficients must be >= 0, got {self.drag_linear.tolist()}"
            )
        if set(np.abs(self.rotor_directions).tolist()) != {1.0} or self.rotor_directions.sum() != 0:
            raise VehicleParamsError(
                "rotor_directions: expected two +1 and two -1 (balanced yaw torques), "
                f"got {self.rotor_directions.tolist()}"
            )
        rotor_positions(self.layout, self.arm_length)  # checks the layout name
        if np.any(np.linalg.eigvalsh(self.inertia_about_C) <= 0):
            raise VehicleParamsError(
                f"r_C: {self.r_C.tolist()} m is too far from A for this inertia "
                "(the inertia about the centre of mass would not be positive)"
            )
        if self.hover_thrust_fraction >= 0.95:
            raise VehicleParamsError(
                f"the rotors cannot lift the vehicle: hover needs "
                f"{self.hover_thrust_fraction:.2f} of the maximum thrust "
                "(check k_thrust, omega_max, mass)"
            )

    # --- derived quantities ---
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
        """Maximum collective thrust, N."""
        return 4.0 * self.max_rotor_thrust

    @property
    def hover_thrust_fraction(self) -> float:
        """m g over the maximum collective thrust: what PX4 calls MPC_THR_HOVER."""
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

    def to_vehicle_params(self) -> VehicleParams:
        """The linear model's parameters (guidance.model), principal moments only."""
        return VehicleParams(mass=self.mass, inertia=tuple(np.diag(self.inertia)), g=self.g)


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def parse_vehicle(data: dict, source: str = "<vehicle>") -> QuadParams:
    """Build QuadParams from a decoded parameter file, checking every key."""
    if not isinstance(data, dict):
        raise VehicleParamsError(f"{source}: the top level must be a JSON object")
    unknown = set(data) - _TOP_KEYS
    if unknown:
        raise VehicleParamsError(
            f"{source}: unknown key(s) {sorted(unknown)}; allowed: {sorted(_TOP_KEYS)}"
        )
    kwargs: dict = {}
    for key, (name, shape) in _QUANTITIES.items():
        if key not in data:
            if key in _OPTIONAL:
                continue
            raise VehicleParamsError(f"{source}: missing '{key}'")
        entry = data[key]
        if not isinstance(entry, dict) or "value" not in entry:
            raise VehicleParamsError(
                f"{source}: '{key}' must be an object with 'value' and 'source'"
            )
        extra = set(entry) - {"value", "source", "guessed"}
        if extra:
            raise VehicleParamsError(f"{source}: '{key}' has unknown key(s) {sorted(extra)}")
        try:
            value = np.asarray(entry["value"], float)
        except (TypeError, ValueError):
            raise VehicleParamsError(
                f"{source}: '{key}' value must be numeric, got {entry['value']!r}"
            ) from None
        ok_shape = value.shape == shape or (name == "inertia" and value.shape == (3, 3))
        if not ok_shape:
            raise VehicleParamsError(
                f"{source}: '{key}' expected shape {shape or 'scalar'}, got {value.shape}"
            )
        kwargs[name] = float(value) if shape == () else value
    try:
        return QuadParams(
            name=str(data.get("name", Path(source).stem)),
            layout=str(data.get("layout", "plus")),
            description=str(data.get("description", "")),
            **kwargs,
        )
    except VehicleParamsError as exc:
        raise VehicleParamsError(f"{source}: {exc}") from None


def load_vehicle(name_or_path: str | Path = "f450") -> QuadParams:
    """Load a shipped vehicle by name ("f450", "crazyflie") or a parameter file by path."""
    path = Path(name_or_path)
    if not path.exists() and path.suffix == "" and path.parent == Path("."):
        shipped = resources.files("sitl") / "params" / f"{path.name}.json"
        if shipped.is_file():
            return parse_vehicle(json.loads(shipped.read_text()), f"{path.name}.json")
        raise VehicleParamsError(
            f"no vehicle file {str(path)!r} and no shipped vehicle of that name; "
            f"shipped: {shipped_vehicles()}"
        )
    try:
        text = path.read_text()
    except OSError as exc:
        raise VehicleParamsError(
            f"cannot read vehicle file {str(path)!r}: {exc.strerror}"
        ) from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise VehicleParamsError(f"{path}: not valid JSON (line {exc.lineno}: {exc.msg})") from None
    return parse_vehicle(data, str(path))


def shipped_vehicles() -> list[str]:
    return sorted(
        p.name[:-5]
        for p in (resources.files("sitl") / "params").iterdir()
        if p.name.endswith(".json")
    )
