"""The stacked QP (2.13)-(2.22), (2.36)-(2.37) of an ``MpcProblem``, and its OSQP form.

Symbols (thesis -> code)
    z (2.13)          [u_0, x_1, u_1, x_2, ..., u_{T-1}, x_T], length T (m + n)
    H, g (2.17),(2.20) ``H``, ``g``: objective z' H z + g' z (+ ``constant``, the reference terms)
    P, h (2.18),(2.21) hard rows P z <= h (stage-0 rows with no u part dropped)
    C, b (2.19),(2.22) dynamics C z = b
    P~, h~ (2.36)     soft rows, penalised by soft_weight * sum max(0, P~ z - h~) (2.37)

The OSQP form  minimise 1/2 v' P v + q' v  subject to  l <= A v <= u  uses v = [z, s]: the
exact penalty (2.37) becomes slack variables s >= 0 appended after z, one per soft row,
with P~ z - s <= h~ and cost soft_weight * sum(s). Its optimal value plus ``constant`` equals
``MpcProblem.cost`` at the optimum.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from guidance.errors import InvalidInputError


@dataclass(frozen=True, eq=False)
class StackedQP:
    """(2.14)-(2.22) plus the soft rows (2.36); matrices are scipy CSC."""

    H: sp.csc_matrix
    g: np.ndarray
    constant: float
    P: sp.csc_matrix
    h: np.ndarray
    C: sp.csc_matrix
    b: np.ndarray
    P_soft: sp.csc_matrix
    h_soft: np.ndarray
    soft_weight: float
    T: int
    n: int
    m: int

    def split(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(u (T, m), x (T, n)) from z (or from a longer vector starting with z)."""
        return split_z(z, self.T, self.n, self.m)


@dataclass(frozen=True, eq=False)
class QpForm:
    """minimise 1/2 v' P v + q' v  s.t.  l <= A v <= u, with v = [z (2.13), soft slacks].

    Rows of A, in order: T n dynamics equalities (l = u = b), hard rows (l = -inf),
    soft rows P~ z - s <= h~ (l = -inf), slack bounds s >= 0 (u = +inf).
    """

    P: sp.csc_matrix
    q: np.ndarray
    A: sp.csc_matrix
    l: np.ndarray
    u: np.ndarray
    constant: float
    T: int
    n: int
    m: int
    n_slack: int

    @property
    def n_z(self) -> int:
        return self.T * (self.m + self.n)

    def split(self, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(u (T, m) = u_0..u_{T-1}, x (T, n) = x_1..x_T) from a QP solution v."""
        return split_z(v, self.T, self.n, self.m)

    def objective(self, v: np.ndarray) -> float:
        """1/2 v' P v + q' v + constant: ``MpcProblem.cost`` of a feasible v with minimal slacks."""
        v = np.asarray(v, dtype=np.float64)
        return float(0.5 * v @ (self.P @ v) + self.q @ v + self.constant)


def split_z(z: np.ndarray, T: int, n: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    z = np.asarray(z, dtype=np.float64)
    if z.ndim != 1 or z.shape[0] < T * (n + m):
        raise InvalidInputError(f"z: expected a vector of length >= {T * (n + m)}, got {z.shape}")
    Z = z[: T * (n + m)].reshape(T, m + n)
    return Z[:, :m].copy(), Z[:, m:].copy()


def _u_col(t: int, n: int, m: int) -> int:
    return t * (m + n)


def _x_col(t: int, n: int, m: int) -> int:
    """Column of x_t in z, t = 1..T."""
    return (t - 1) * (m + n) + m


def _block(rows: list, cols: list, vals: list, M: np.ndarray, r0: int, c0: int) -> None:
    i, j = np.nonzero(M)
    rows.append(i + r0)
    cols.append(j + c0)
    vals.append(M[i, j])


def _coo(rows: list, cols: list, vals: list, shape: tuple[int, int]) -> sp.csc_matrix:
    if rows:
        r, c, v = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
    else:
        r = c = np.zeros(0, dtype=int)
        v = np.zeros(0)
    return sp.csc_matrix((v, (r, c)), shape=shape)


def _rows(problem, x0: np.ndarray, soft: bool) -> tuple[sp.csc_matrix, np.ndarray]:
    """Stage rows for t = 0..T-1 then terminal rows, as (P, h) on z."""
    n, m, T = problem.n, problem.m, problem.T
    Fx, Fu, f = problem.stage_rows(soft=soft)
    Ff, ff = (problem.Ff_soft, problem.ff_soft) if soft else (problem.Ff, problem.ff)
    rows, cols, vals, h = [], [], [], []
    r0 = 0
    for t in range(T):
        keep = np.arange(Fx.shape[1])
        rhs = np.array(f[t], dtype=np.float64)
        if t == 0:
            keep = np.flatnonzero(np.any(Fu[0] != 0.0, axis=1))
            rhs = (rhs - Fx[0] @ x0)[keep]
        else:
            _block(rows, cols, vals, Fx[t][keep], r0, _x_col(t, n, m))
        _block(rows, cols, vals, Fu[t][keep], r0, _u_col(t, n, m))
        h.append(rhs)
        r0 += keep.size
    _block(rows, cols, vals, Ff, r0, _x_col(T, n, m))
    h.append(ff)
    r0 += Ff.shape[0]
    return _coo(rows, cols, vals, (r0, T * (n + m))), np.concatenate(h)


def stack(problem, x0: np.ndarray) -> StackedQP:
    """Build (2.14)-(2.22) and (2.36) for the start state x0 (n,)."""
    n, m, T = problem.n, problem.m, problem.T
    N = T * (n + m)
    Qs, Rs = problem.Q_stages(), problem.R_stages()
    rows, cols, vals = [], [], []
    g = np.zeros(N)
    constant = 0.0
    for t in range(T):
        cu = _u_col(t, n, m)
        _block(rows, cols, vals, Rs[t], cu, cu)
        ur = problem.u_ref[t]
        g[cu : cu + m] = -2.0 * Rs[t] @ ur + problem.r[t]
        constant += float(ur @ Rs[t] @ ur)
        cx = _x_col(t + 1, n, m)
        _block(rows, cols, vals, Qs[t + 1], cx, cx)
        xr = problem.x_ref[t]
        g[cx : cx + n] = -2.0 * Qs[t + 1] @ xr + problem.q[t]
        constant += float(xr @ Qs[t + 1] @ xr)
    H = _coo(rows, cols, vals, (N, N))

    rows, cols, vals = [], [], []
    eye = np.eye(n)
    b = np.tile(problem.w, T)
    for t in range(T):
        _block(rows, cols, vals, eye, t * n, _x_col(t + 1, n, m))
        _block(rows, cols, vals, -problem.B, t * n, _u_col(t, n, m))
        if t > 0:
            _block(rows, cols, vals, -problem.A, t * n, _x_col(t, n, m))
    b[:n] += problem.A @ x0
    C = _coo(rows, cols, vals, (T * n, N))

    P, h = _rows(problem, x0, soft=False)
    P_soft, h_soft = _rows(problem, x0, soft=True)
    return StackedQP(H=H, g=g, constant=constant, P=P, h=h, C=C, b=b, P_soft=P_soft,
                     h_soft=h_soft, soft_weight=problem.soft_weight, T=T, n=n, m=m)


def to_qp(problem, x0: np.ndarray) -> QpForm:
    """The exact QP (hard rows, exact soft penalty as slacks) in OSQP form."""
    S = stack(problem, x0)
    N = S.H.shape[0]
    k = S.P_soft.shape[0]
    P = sp.block_diag([2.0 * S.H, sp.csc_matrix((k, k))], format="csc")
    q = np.concatenate([S.g, np.full(k, S.soft_weight)])
    zero = sp.csc_matrix
    A = sp.vstack(
        [
            sp.hstack([S.C, zero((S.C.shape[0], k))]),
            sp.hstack([S.P, zero((S.P.shape[0], k))]),
            sp.hstack([S.P_soft, -sp.identity(k)]),
            sp.hstack([zero((k, N)), sp.identity(k)]),
        ],
        format="csc",
    )
    inf = np.inf
    lo = np.concatenate([S.b, np.full(S.P.shape[0], -inf), np.full(k, -inf), np.zeros(k)])
    hi = np.concatenate([S.b, S.h, S.h_soft, np.full(k, inf)])
    return QpForm(P=P, q=q, A=A, l=lo, u=hi, constant=S.constant, T=S.T, n=S.n, m=S.m, n_slack=k)
