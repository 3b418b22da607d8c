"""The vehicle's surroundings: aerodynamic drag, wind with gusts, and the floor.

Symbols
    F (3.5)     aerodynamic force, FRD: F = -D v_air_frd, D = diag(drag_linear), N
    v_air       velocity relative to the air: R^T (v_ned - w_ned(t)), m/s
    w_ned(t)    wind, NED: steady + gusts, m/s
    M (3.7)     aerodynamic moment: taken as zero (drag acts at A), the thesis's hover value

Departures from the thesis: the thesis sets F = M = 0 at hover and does not model them
elsewhere; we add linear body-axis drag (the dominant rotor-induced drag at low speed) so
that wind pushes the vehicle and speeds stay bounded. The floor is a constraint, not a
force: see ``ground_contact``.

Gusts are a sum of sinusoids whose amplitudes follow a Dryden-like spectrum
1 / (1 + (L 2 pi f / V)^2), with seeded random phases: a pure function of t, so RK4 may
sample it anywhere and replays are exact.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit

from sitl.attitude import euler_from_quat, quat_from_euler, sub, to_frd
from sitl.floor import floor_height  # noqa: F401  (here with the rest of the surroundings)


class WindError(ValueError):
    """A wind parameter is impossible."""


@dataclass
class Wind:
    """Steady wind plus seeded gusts, NED m/s.

    steady_ned      (3,) mean wind, m/s (the direction the air moves towards)
    gust_std        (3,) standard deviation of the gust per NED axis, m/s
    length_scale    Dryden turbulence length L, m
    airspeed_ref    speed used to turn L into a corner frequency, m/s
    n_modes         sinusoids per axis
    seed            the gusts' random phases and frequencies
    """

    steady_ned: np.ndarray = field(default_factory=lambda: np.zeros(3))
    gust_std: np.ndarray = field(default_factory=lambda: np.zeros(3))
    length_scale: float = 10.0
    airspeed_ref: float = 3.0
    n_modes: int = 24
    seed: int = 0

    def __post_init__(self) -> None:
        self.steady_ned = np.asarray(self.steady_ned, float).reshape(3)
        self.gust_std = np.broadcast_to(np.asarray(self.gust_std, float), (3,)).copy()
        if not np.all(np.isfinite(self.steady_ned)):
            raise WindError(f"steady_ned: expected 3 finite numbers, got {self.steady_ned}")
        if np.any(self.gust_std < 0) or not np.all(np.isfinite(self.gust_std)):
            raise WindError(f"gust_std: expected finite numbers >= 0, got {self.gust_std}")
        if self.length_scale <= 0 or self.airspeed_ref <= 0 or self.n_modes < 1:
            raise WindError("length_scale, airspeed_ref and n_modes must be > 0")
        rng = np.random.default_rng(self.seed)
        f = np.geomspace(0.01, 5.0, self.n_modes)  # Hz
        f = f * np.exp(rng.uniform(-0.1, 0.1, (3, self.n_modes)))  # jitter: no exact period
        spectrum = 1.0 / (1.0 + (self.length_scale * 2 * np.pi * f / self.airspeed_ref) ** 2)
        weight = spectrum * np.gradient(np.log(f), axis=1) * f  # density per log-frequency bin
        amp = np.sqrt(2.0 * weight / weight.sum(axis=1, keepdims=True))  # unit total variance
        self._omega = 2 * np.pi * f
        self._amp = amp * self.gust_std[:, None]
        self._phase = rng.uniform(0, 2 * np.pi, (3, self.n_modes))
        self._gusty = bool(np.any(self.gust_std > 0))

    def velocity_ned(self, t: float) -> np.ndarray:
        """Wind velocity at time t (s), NED m/s."""
        if not self._gusty:
            return self.steady_ned.copy()
        return _gust_sum(float(t), self.steady_ned, self._amp, self._omega, self._phase)


@njit(cache=True)
def _gust_sum(
    t: float, steady: np.ndarray, amp: np.ndarray, omega: np.ndarray, phase: np.ndarray
) -> np.ndarray:
    """steady + sum_k amp_k sin(omega_k t + phase_k), per axis."""
    out = steady.copy()
    for a in range(3):
        for k in range(amp.shape[1]):
            out[a] += amp[a, k] * np.sin(omega[a, k] * t + phase[a, k])
    return out


@njit(cache=True)
def drag_force_frd(q, vel_ned, wind_ned, drag_linear: np.ndarray):
    """F of (3.5): linear drag on the body-axis air velocity, FRD N (3-tuples in and out)."""
    v_air_frd = to_frd(q, sub(vel_ned, wind_ned))
    return (
        -drag_linear[0] * v_air_frd[0],
        -drag_linear[1] * v_air_frd[1],
        -drag_linear[2] * v_air_frd[2],
    )


@njit(cache=True)
def ground_contact(
    x: np.ndarray, floor_z: float, normal_load: float, friction: float, mass: float, dt: float
) -> bool:
    """Project the state onto the floor (in place); True while touching it.

    The floor (z = floor_z, NED down) is a unilateral constraint on the reference point A:
    never below it (no sinking), and an inelastic stop (v_z -> 0) on impact. While the
    vehicle is pressed onto the floor (normal_load > 0 N: weight exceeds the upward thrust)
    its legs hold it level with its yaw kept, its angular rate is stopped, and Coulomb
    friction (friction * normal_load) decelerates the horizontal velocity.
    State layout as sitl/physics.py: pos 0:3, vel_ned 3:6, q 6:10, omega 10:13.
    """
    if x[2] < floor_z:
        return False
    x[2] = floor_z
    if x[5] > 0.0:
        x[5] = 0.0
    if normal_load > 0.0:
        euler = euler_from_quat(x[6:10])
        x[6:10] = quat_from_euler(0.0, 0.0, euler[2])
        x[10:13] = 0.0
        speed = np.sqrt(x[3] * x[3] + x[4] * x[4])
        dv = friction * normal_load / mass * dt
        if speed <= dv:
            x[3] = 0.0
            x[4] = 0.0
        else:
            x[3] *= 1.0 - dv / speed
            x[4] *= 1.0 - dv / speed
    return True
