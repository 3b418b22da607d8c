"""Motion primitives on the integrator chain (6.4), (6.7), and the exact lattice they induce.

Symbols (thesis -> code)
    x = [p, v] (ACC) or [p, v, a] (JRK)   state of the chain (6.7), NED m, m/s, m/s^2
    u                                     the held input: acceleration (ACC) or jerk (JRK)
    tau                                   primitive duration, s (section 6.3, "time interval tau")
    U                                     the input set: {-u_max, 0, u_max}^3 by default (27)
    J_q = int |u|^2 dt = |u|^2 tau        smoothness of one primitive (6.8)

A primitive holds u for tau from x0, so (exactly, no integration error)
    p(t) = p0 + v0 t + a0 t^2/2 + j t^3/6,   v(t) = v0 + a0 t + j t^2/2,   a(t) = a0 + j t
(ACC: a0 = u, j = 0; JRK: j = u).

The lattice. With u = u_max * k_u (k_u integer per axis) every state reached from a lattice
state is again a lattice state, keyed by integers:
    ACC: dv = a_max tau,  dp = a_max tau^2 / 2;   k_v' = k_v + k_u,   k_p' = k_p + 2 k_v + k_u
    JRK: da = j_max tau, dv = j_max tau^2 / 2, dp = j_max tau^3 / 6;
         k_a' = k_a + k_u,  k_v' = k_v + 2 k_a + k_u,  k_p' = k_p + 3 k_v + 3 k_a + k_u
with p = anchor + dp k_p, v = dv k_v, a = da k_a. Integer keys make the graph a fixed graph
(A*, brute-force Dijkstra and LPA* all search the same one), never a rounding of float states.

Departures from the thesis / MPL
    MPL keys states by rounding them. We keep the lattice exact. A moving start (v0 not on
    the velocity lattice) gets one special first step: its accelerations are shifted by
    -r/tau (r = v0 - dv round(v0/dv), |r/tau| <= a_max/2) so the first step lands v on the
    lattice; every shifted first step ends on one common position lattice whose anchor is
    p0 + v0 tau - r tau / 2. Shifted inputs beyond a_max are dropped (at least 2 per axis
    remain). The JRK option needs a start whose v and a are on its lattice (hover).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np

from guidance.errors import InvalidInputError
from guidance.validate import as_array, check_fields, positive


class ControlSpace(Enum):
    ACC = "acc"  # piecewise-constant acceleration, state [p, v]
    JRK = "jrk"  # piecewise-constant jerk, state [p, v, a]


@dataclass(frozen=True)
class Limits:
    """Dynamic limits. v_max bounds |v| (2-norm); a_max and j_max bound each axis.

    v_max m/s, a_max m/s^2, j_max m/s^3 (used by JRK only).
    """

    v_max: float = 2.0
    a_max: float = 2.0
    j_max: float = 10.0

    def __post_init__(self) -> None:
        check_fields(self, positive=("v_max", "a_max", "j_max"))


@dataclass(frozen=True)
class PrimitiveSet:
    """The inputs U of one control space and the lattice steps they induce.

    k_u     (M, 3) integer input multipliers, u = u_max * k_u
    u       (M, 3) inputs, m/s^2 (ACC) or m/s^3 (JRK)
    tau     s
    dp, dv, da   lattice steps (m, m/s, m/s^2; da = 0 for ACC)
    """

    control: ControlSpace
    limits: Limits
    tau: float
    k_u: np.ndarray
    u: np.ndarray
    dp: float
    dv: float
    da: float

    @property
    def order(self) -> int:
        """Number of position derivatives in the state (q of (6.8))."""
        return 2 if self.control is ControlSpace.ACC else 3

    @property
    def u_max(self) -> float:
        return self.limits.a_max if self.control is ControlSpace.ACC else self.limits.j_max

    @property
    def reach(self) -> float:
        """Upper bound on how far (m) one primitive travels: v_max tau."""
        return self.limits.v_max * self.tau


def make_primitives(
    control: ControlSpace = ControlSpace.ACC,
    limits: Limits | None = None,
    tau: float = 0.5,
    n_per_axis: int = 3,
) -> PrimitiveSet:
    """The input set {-u_max .. u_max}^3 with ``n_per_axis`` (odd) levels per axis.

    With n_per_axis = 3 that is MPL's 27 primitives. More levels (5, 7) refine the inputs;
    the lattice step then shrinks with them so keys stay exact.
    """
    limits = limits or Limits()
    tau = positive("tau", tau)
    if not isinstance(control, ControlSpace):
        raise InvalidInputError(f"control: expected a ControlSpace, got {control!r}")
    if int(n_per_axis) != n_per_axis or n_per_axis < 3 or n_per_axis % 2 == 0:
        raise InvalidInputError(f"n_per_axis: expected an odd integer >= 3, got {n_per_axis!r}")
    half = (int(n_per_axis) - 1) // 2
    levels = np.arange(-half, half + 1)
    k_u = np.stack(np.meshgrid(levels, levels, levels, indexing="ij"), axis=-1).reshape(-1, 3)
    if control is ControlSpace.ACC:
        unit = limits.a_max / half
        dv, dp, da = unit * tau, unit * tau**2 / 2.0, 0.0
    else:
        unit = limits.j_max / half
        da, dv, dp = unit * tau, unit * tau**2 / 2.0, unit * tau**3 / 6.0
    return PrimitiveSet(
        control=control,
        limits=limits,
        tau=tau,
        k_u=k_u.astype(np.int64),
        u=k_u * unit,
        dp=dp,
        dv=dv,
        da=da,
    )


def lattice_step(prims: PrimitiveSet, k_p, k_v, k_a, k_u):
    """Integer successor keys (numpy, broadcasting) of lattice keys under inputs k_u."""
    if prims.control is ControlSpace.ACC:
        return k_p + 2 * k_v + k_u, k_v + k_u, k_a
    return k_p + 3 * k_v + 3 * k_a + k_u, k_v + 2 * k_a + k_u, k_a + k_u


def lattice_unstep(prims: PrimitiveSet, k_p, k_v, k_a, k_u):
    """Inverse of ``lattice_step``: the predecessor keys that reach (k_p, k_v, k_a) under k_u."""
    if prims.control is ControlSpace.ACC:
        k_v0 = k_v - k_u
        return k_p - 2 * k_v0 - k_u, k_v0, k_a
    k_a0 = k_a - k_u
    k_v0 = k_v - 2 * k_a0 - k_u
    return k_p - 3 * k_v0 - 3 * k_a0 - k_u, k_v0, k_a0


def evaluate(p0, v0, a0, j, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """State of the chain at times t (K,) from (p0, v0, a0) (3,) under constant jerk j (3,).

    ACC primitives are the case j = 0, a0 = u. Returns p, v, a of shape (K, 3).
    """
    t = np.atleast_1d(np.asarray(t, float))[:, None]
    p = p0 + v0 * t + a0 * t**2 / 2.0 + j * t**3 / 6.0
    v = v0 + a0 * t + j * t**2 / 2.0
    a = a0 + j * t
    return p, v, a


@dataclass(frozen=True)
class StartStep:
    """The first step from a (possibly moving) start: inputs, lattice anchor, first keys.

    u       (M', 3) held inputs of the first step (ACC: shifted accelerations)
    anchor  (3,) NED m, position of lattice key k_p = 0
    k_p, k_v, k_a   (M', 3) integer keys of the states the first step ends in
    """

    u: np.ndarray
    anchor: np.ndarray
    k_p: np.ndarray
    k_v: np.ndarray
    k_a: np.ndarray
    on_lattice: bool  # True when the start itself is lattice key (0, 0, 0)


def start_step(prims: PrimitiveSet, p0, v0, a0=None) -> StartStep:
    """First-step inputs and the lattice anchor for a start state (p0, v0[, a0])."""
    p0 = as_array("start position", p0, (3,))
    v0 = as_array("start velocity", v0, (3,))
    a0 = np.zeros(3) if a0 is None else as_array("start acceleration", a0, (3,))
    zero = np.zeros_like(prims.k_u)
    if prims.control is ControlSpace.JRK:
        kv, ka = v0 / prims.dv, a0 / prims.da
        if np.any(np.abs(kv - np.round(kv)) > 1e-9) or np.any(np.abs(ka - np.round(ka)) > 1e-9):
            raise InvalidInputError(
                "start: the JRK lattice needs a start velocity and acceleration on its lattice "
                f"(multiples of {prims.dv:.4g} m/s and {prims.da:.4g} m/s^2); "
                "use ACC for a moving start"
            )
        k_v0 = np.round(kv).astype(np.int64)
        k_a0 = np.round(ka).astype(np.int64)
        k_p, k_v, k_a = lattice_step(prims, zero, k_v0 + zero, k_a0 + zero, prims.k_u)
        return StartStep(
            u=prims.u.copy(), anchor=p0.copy(), k_p=k_p, k_v=k_v, k_a=k_a, on_lattice=True
        )
    k_v0 = np.round(v0 / prims.dv)
    r = v0 - prims.dv * k_v0
    if not np.any(np.abs(r) > 1e-12):
        k_p, k_v, k_a = lattice_step(prims, zero, k_v0.astype(np.int64) + zero, zero, prims.k_u)
        return StartStep(
            u=prims.u.copy(), anchor=p0.copy(), k_p=k_p, k_v=k_v, k_a=k_a, on_lattice=True
        )
    tau = prims.tau
    u = prims.u - r / tau
    keep = np.all(np.abs(u) <= prims.limits.a_max * (1 + 1e-12), axis=1)
    anchor = p0 + v0 * tau - r * tau / 2.0
    k_u = prims.k_u[keep]
    # p1 = p0 + v0 tau + u tau^2/2 = anchor + dp k_u (since u_max tau^2/2 = dp per unit k_u).
    k_v = k_v0.astype(np.int64) + k_u
    return StartStep(
        u=u[keep], anchor=anchor, k_p=k_u.copy(), k_v=k_v, k_a=np.zeros_like(k_u), on_lattice=False
    )
