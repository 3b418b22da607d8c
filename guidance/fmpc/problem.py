"""The MPC problem of thesis section 2.2, with the soft rows of 2.4 and the references of 4.2.

Symbols (thesis -> code)
    A, B, w_bar (2.1)        ``A`` (n, n), ``B`` (n, m), ``w`` (n,): x_{t+1} = A x_t + B u_t + w
    Q, R, q, r (2.3)         ``Q`` (n, n) or (T-1, n, n) on x_1..x_{T-1}; ``R`` (m, m) or (T, m, m)
                             on u_0..u_{T-1}; ``q`` (T, n) on x_1..x_T; ``r`` (T, m) on u_0..u_{T-1}
    Q_f (2.12)               ``Qf`` (n, n) on x_T
    F_x, F_u, f (2.5)        ``Fx`` (l, n) or (T, l, n), ``Fu`` (l, m) or (T, l, m),
                             ``f`` (l,) or (T, l): Fx_t x_t + Fu_t u_t <= f_t, t = 0..T-1
    F_f, f_f (2.6)           ``Ff`` (k, n), ``ff`` (k,): Ff x_T <= ff
    P~ z <= h~ (2.36)        the same layout with the suffix ``_soft``
    theta_exact (2.37)       ``soft_weight`` * sum max(0, p~_i z - h~_i)
    rho (2.39)               ``soft_rho``, smoothing of the penalty used by the barrier solver
    z_goal (4.1)             ``x_ref`` (T, n), ``u_ref`` (T, m)

Index map: ``x_ref[t-1]`` and ``q[t-1]`` belong to x_t (t = 1..T, so ``x_ref[T-1]`` is the terminal
reference); ``u_ref[t]``, ``r[t]``, ``R[t]`` belong to u_t (t = 0..T-1); a per-stage ``Q[t-1]``
weights x_t for t = 1..T-1 and ``Qf`` weights x_T; per-stage ``Fx[t]``, ``Fu[t]``, ``f[t]`` are
stage t. Rows whose coefficients are all zero are constants and are ignored by the solver.

Cost, in the thesis's convention (no 1/2), with the x_0 terms (constants) dropped:
    sum_{t=0}^{T-1} (u_t - ur_t)' R_t (u_t - ur_t) + r_t' u_t
  + sum_{t=1}^{T-1} (x_t - xr_t)' Q_t (x_t - xr_t) + q_t' x_t
  + (x_T - xr_T)' Qf (x_T - xr_T) + q_T' x_T  +  soft_weight * theta_exact.

Departures from the thesis
    - The cross weight S of (2.3) is not offered: the thesis fixes S = 0.
    - References (4.1) enter as x_ref/u_ref instead of a shifted z; the capped goal cost (4.9) and
      the cover term (4.3) belong to the tactical cost, which only writes Q, q, x_ref here.
    - At t = 0 the state x_0 is data, so a stage row with no u part is a constant: it is dropped
      (hard and soft alike), whether or not x_0 satisfies it. Rows with a u part keep
      f_0 - Fx_0 x_0 as their right-hand side (2.21).
    - The soft penalty carries a weight ``soft_weight`` (the thesis's (2.39) has weight 1).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from guidance.errors import InvalidInputError
from guidance.validate import as_array, positive

if TYPE_CHECKING:
    from guidance.fmpc.qp import QpForm, StackedQP

DEFAULT_SOFT_WEIGHT = 100.0  # cost per unit of violation (per metre for position rows)
DEFAULT_SOFT_RHO = 50.0  # 1 / unit of violation; the smoothing spans about 1/rho = 2 cm


def _check_symmetric_psd(name: str, M: np.ndarray, definite: bool) -> None:
    scale = max(1.0, float(np.max(np.abs(M)))) if M.size else 1.0
    asym = np.max(np.abs(M - np.swapaxes(M, -1, -2))) if M.size else 0.0
    if asym > 1e-9 * scale:
        raise InvalidInputError(f"{name}: must be symmetric (max |M - M'| = {asym:.3g})")
    eig_min = float(np.min(np.linalg.eigvalsh(M))) if M.size else 0.0
    if definite and eig_min <= 1e-12 * scale:
        raise InvalidInputError(
            f"{name}: must be positive definite (smallest eigenvalue {eig_min:.3g})")
    if not definite and eig_min < -1e-9 * scale:
        raise InvalidInputError(
            f"{name}: must be positive semidefinite (smallest eigenvalue {eig_min:.3g})")


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=np.float64, copy=True)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class MpcProblem:
    """A linear MPC problem (2.11) with affine drift, references and hard/soft polyhedral limits.

    Arrays are copied and made read-only on construction; use ``replace`` for new data.
    Units are the caller's (the quadrotor model uses SI, NED, FRD).
    """

    A: np.ndarray
    B: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    Qf: np.ndarray
    T: int
    Fx: np.ndarray | None = None
    Fu: np.ndarray | None = None
    f: np.ndarray | None = None
    Ff: np.ndarray | None = None
    ff: np.ndarray | None = None
    _: dataclasses.KW_ONLY
    w: np.ndarray | None = None
    x_ref: np.ndarray | None = None
    u_ref: np.ndarray | None = None
    q: np.ndarray | None = None
    r: np.ndarray | None = None
    Fx_soft: np.ndarray | None = None
    Fu_soft: np.ndarray | None = None
    f_soft: np.ndarray | None = None
    Ff_soft: np.ndarray | None = None
    ff_soft: np.ndarray | None = None
    soft_weight: float = DEFAULT_SOFT_WEIGHT
    soft_rho: float = DEFAULT_SOFT_RHO

    def __post_init__(self) -> None:
        self._validate(None)

    # ------------------------------------------------------------------ validation
    def _set(self, name: str, value) -> None:
        object.__setattr__(self, name, value)

    def _validate(self, changed: set[str] | None) -> None:
        """Normalise and check the fields in ``changed`` (all of them when None)."""

        def todo(*names: str) -> bool:
            return changed is None or any(n in changed for n in names)

        if todo("A", "B", "T"):
            changed = None  # the dimensions changed: everything is checked again
            A = as_array("A", self.A, (None, None))
            n = A.shape[0]
            if A.shape != (n, n) or n == 0:
                raise InvalidInputError(
                    f"A: expected a square (n, n) array with n >= 1, got {A.shape}")
            B = as_array("B", self.B, (n, None))
            if B.shape[1] == 0:
                raise InvalidInputError("B: expected shape (n, m) with m >= 1, got m = 0")
            if isinstance(self.T, bool) or not isinstance(self.T, int | np.integer) or self.T < 1:
                raise InvalidInputError(f"T: expected an integer horizon >= 1, got {self.T!r}")
            self._set("A", _frozen(A))
            self._set("B", _frozen(B))
            self._set("T", int(self.T))
        n, m, T = self.n, self.m, self.T

        if todo("Q"):
            Q = as_array("Q", self.Q)
            if Q.shape not in ((n, n), (T - 1, n, n)):
                raise InvalidInputError(
                    f"Q: expected shape ({n}, {n}) or ({T - 1}, {n}, {n}), got {Q.shape}")
            _check_symmetric_psd("Q", Q, definite=False)
            self._set("Q", _frozen(Q))
        if todo("Qf"):
            Qf = as_array("Qf", self.Qf, (n, n))
            _check_symmetric_psd("Qf", Qf, definite=False)
            self._set("Qf", _frozen(Qf))
        if todo("R"):
            R = as_array("R", self.R)
            if R.shape not in ((m, m), (T, m, m)):
                raise InvalidInputError(
                    f"R: expected shape ({m}, {m}) or ({T}, {m}, {m}), got {R.shape}")
            _check_symmetric_psd("R", R, definite=True)
            self._set("R", _frozen(R))

        vectors = (("w", (n,)), ("x_ref", (T, n)), ("u_ref", (T, m)), ("q", (T, n)), ("r", (T, m)))
        for name, shape in vectors:
            if todo(name):
                value = getattr(self, name)
                value = np.zeros(shape) if value is None else as_array(name, value, shape)
                self._set(name, _frozen(value))

        if todo("Fx", "Fu", "f"):
            Fx, Fu, f = self._stage_rows("Fx", "Fu", "f")
            self._set("Fx", Fx)
            self._set("Fu", Fu)
            self._set("f", f)
        if todo("Ff", "ff"):
            Ff, ff = self._terminal_rows("Ff", "ff")
            self._set("Ff", Ff)
            self._set("ff", ff)
        if todo("Fx_soft", "Fu_soft", "f_soft"):
            Fx, Fu, f = self._stage_rows("Fx_soft", "Fu_soft", "f_soft")
            self._set("Fx_soft", Fx)
            self._set("Fu_soft", Fu)
            self._set("f_soft", f)
        if todo("Ff_soft", "ff_soft"):
            Ff, ff = self._terminal_rows("Ff_soft", "ff_soft")
            self._set("Ff_soft", Ff)
            self._set("ff_soft", ff)
        if todo("soft_weight"):
            self._set("soft_weight", positive("soft_weight", self.soft_weight))
        if todo("soft_rho"):
            self._set("soft_rho", positive("soft_rho", self.soft_rho))

    def _stage_rows(self, nx: str, nu: str, nf: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        n, m, T = self.n, self.m, self.T
        Fx, Fu, f = getattr(self, nx), getattr(self, nu), getattr(self, nf)
        if Fx is None and Fu is None:
            if f is not None and np.size(f) > 0:
                raise InvalidInputError(f"{nf}: given without {nx} or {nu}")
            return _frozen(np.zeros((0, n))), _frozen(np.zeros((0, m))), _frozen(np.zeros(0))
        if f is None:
            raise InvalidInputError(f"{nf}: required when {nx} or {nu} is given")
        f = as_array(nf, f)
        if f.ndim not in (1, 2) or (f.ndim == 2 and f.shape[0] != T):
            raise InvalidInputError(f"{nf}: expected shape (l,) or ({T}, l), got {f.shape}")
        l = f.shape[-1]
        Fx = np.zeros((l, n)) if Fx is None else as_array(nx, Fx)
        Fu = np.zeros((l, m)) if Fu is None else as_array(nu, Fu)
        if Fx.shape not in ((l, n), (T, l, n)):
            raise InvalidInputError(
                f"{nx}: expected shape ({l}, {n}) or ({T}, {l}, {n}), got {Fx.shape}")
        if Fu.shape not in ((l, m), (T, l, m)):
            raise InvalidInputError(
                f"{nu}: expected shape ({l}, {m}) or ({T}, {l}, {m}), got {Fu.shape}")
        return _frozen(Fx), _frozen(Fu), _frozen(f)

    def _terminal_rows(self, nF: str, nf: str) -> tuple[np.ndarray, np.ndarray]:
        F, f = getattr(self, nF), getattr(self, nf)
        if F is None:
            if f is not None and np.size(f) > 0:
                raise InvalidInputError(f"{nf}: given without {nF}")
            return _frozen(np.zeros((0, self.n))), _frozen(np.zeros(0))
        F = as_array(nF, F, (None, self.n))
        if f is None:
            raise InvalidInputError(f"{nf}: required when {nF} is given")
        return _frozen(F), _frozen(as_array(nf, f, (F.shape[0],)))

    # ------------------------------------------------------------------ dimensions and stages
    @property
    def n(self) -> int:
        return self.A.shape[0]

    @property
    def m(self) -> int:
        return self.B.shape[1]

    @property
    def l(self) -> int:  # noqa: E743 (the thesis's symbol)
        """Hard stage rows per stage."""
        return self.f.shape[-1]

    @property
    def l_soft(self) -> int:
        return self.f_soft.shape[-1]

    def Q_stages(self) -> np.ndarray:
        """(T+1, n, n): the weight of x_t at index t; index 0 (x_0) is zero, index T is Qf."""
        out = np.zeros((self.T + 1, self.n, self.n))
        out[1 : self.T] = self.Q
        out[self.T] = self.Qf
        return out

    def R_stages(self) -> np.ndarray:
        """(T, m, m): the weight of u_t at index t."""
        return np.broadcast_to(self.R, (self.T, self.m, self.m)).copy()

    def stage_rows(self, soft: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(T, l, n), (T, l, m), (T, l): the stage rows of (2.5) (or the soft ones), per stage."""
        if soft:
            Fx, Fu, f = self.Fx_soft, self.Fu_soft, self.f_soft
        else:
            Fx, Fu, f = self.Fx, self.Fu, self.f
        T, l = self.T, f.shape[-1]
        return (
            np.broadcast_to(Fx, (T, l, self.n)),
            np.broadcast_to(Fu, (T, l, self.m)),
            np.broadcast_to(f, (T, l)),
        )

    # ------------------------------------------------------------------ public helpers
    def replace(self, **changes) -> MpcProblem:
        """A validated copy with ``changes`` applied (only the changed fields are checked again)."""
        names = {f.name for f in dataclasses.fields(self)} - {"_"}
        unknown = set(changes) - names
        if unknown:
            raise InvalidInputError(f"replace: unknown field(s) {sorted(unknown)}")
        new = object.__new__(MpcProblem)
        for name in names:
            object.__setattr__(new, name, changes.get(name, getattr(self, name)))
        # Constraint triples are normalised together: a change to one re-checks its partners.
        new._validate(set(changes))
        return new

    def stacked(self, x0) -> StackedQP:
        """The matrices H, g, P, h, C, b of (2.14)-(2.22) and P~, h~ of (2.36) for this x_0."""
        from guidance.fmpc.qp import stack

        return stack(self, as_array("x0", x0, (self.n,)))

    def to_qp(self, x0) -> QpForm:
        """The exact QP in OSQP form (see ``guidance.fmpc.qp.QpForm``)."""
        from guidance.fmpc.qp import to_qp

        return to_qp(self, as_array("x0", x0, (self.n,)))

    def cost(self, x0, u, x) -> float:
        """The objective above for a trajectory: u (T, m) = u_0..u_{T-1}, x (T, n) = x_1..x_T.

        The soft penalty is the exact form (2.37) times ``soft_weight``. Hard constraints and the
        dynamics are not checked.
        """
        n, m, T = self.n, self.m, self.T
        x0 = as_array("x0", x0, (n,))
        u = as_array("u", u, (T, m))
        x = as_array("x", x, (T, n))
        du = u - self.u_ref
        dx = x - self.x_ref
        Qs = self.Q_stages()[1:]
        J = float(np.einsum("ti,tij,tj->", du, self.R_stages(), du))
        J += float(np.einsum("ti,tij,tj->", dx, Qs, dx))
        J += float(np.sum(self.q * x) + np.sum(self.r * u))
        if self.l_soft or self.Ff_soft.shape[0]:
            xs = np.vstack([x0[None, :], x[:-1]])  # x_t for t = 0..T-1
            Fx, Fu, f = self.stage_rows(soft=True)
            viol = np.einsum("tli,ti->tl", Fx, xs) + np.einsum("tli,ti->tl", Fu, u) - f
            viol[0, ~np.any(Fu[0] != 0.0, axis=1)] = 0.0  # stage-0 state-only rows are dropped
            term = self.Ff_soft @ x[-1] - self.ff_soft
            excess = np.sum(np.maximum(viol, 0.0)) + np.sum(np.maximum(term, 0.0))
            J += self.soft_weight * float(excess)
        return J
