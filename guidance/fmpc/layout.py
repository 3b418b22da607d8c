"""MpcProblem -> the stage arrays of ``kernels`` (one (T+1, n+m) layout, module docstring there).

Built once per problem; ``FastMPC`` rebuilds only the groups whose arrays changed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from guidance.fmpc.problem import MpcProblem


@dataclass
class StageRows:
    """Padded sparse rows per stage t = 0..T (index T: terminal rows)."""

    idx: np.ndarray  # (T+1, L, K) int64, columns of Y[t]
    val: np.ndarray  # (T+1, L, K)
    nnz: np.ndarray  # (T+1, L) int64, 0 = inactive row
    h: np.ndarray  # (T+1, L) right-hand sides f_t (x_0 enters through Y[0, :n])


def dynamics_triplets(problem: MpcProblem) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """G = [A B] as (row, col, value) of its nonzeros: x_{t+1} = G [x_t; u_t] + w."""
    G = np.hstack([problem.A, problem.B])
    i, j = np.nonzero(G)
    return i.astype(np.int64), j.astype(np.int64), G[i, j].copy()


def cost_hessian(problem: MpcProblem) -> np.ndarray:
    """Hc (T+1, n+m, n+m) = 2H per stage: 2 Q_t on x_t (t = 1..T, Qf at T), 2 R_t on u_t."""
    n, m, T = problem.n, problem.m, problem.T
    Hc = np.zeros((T + 1, n + m, n + m))
    Hc[:, :n, :n] = 2.0 * problem.Q_stages()
    Hc[:T, n:, n:] = 2.0 * problem.R_stages()
    return Hc


def cost_gradient(problem: MpcProblem, Hc: np.ndarray) -> np.ndarray:
    """gc (T+1, n+m) = g of (2.20) with the references of (4.1): -2 Q xr + q, -2 R ur + r."""
    n, T = problem.n, problem.T
    gc = np.zeros((T + 1, Hc.shape[1]))
    gc[1:, :n] = -np.einsum("tij,tj->ti", Hc[1:, :n, :n], problem.x_ref) + problem.q
    gc[:T, n:] = -np.einsum("tij,tj->ti", Hc[:T, n:, n:], problem.u_ref) + problem.r
    return gc


def stage_rows(problem: MpcProblem, soft: bool) -> StageRows:
    """Hard (or soft) rows in the padded sparse layout; stage-0 rows without u part inactive."""
    n, m, T = problem.n, problem.m, problem.T
    Fx, Fu, f = problem.stage_rows(soft=soft)
    Ff, ff = (problem.Ff_soft, problem.ff_soft) if soft else (problem.Ff, problem.ff)
    l, k = f.shape[1], Ff.shape[0]
    L = max(l, k, 1)
    F = np.zeros((T + 1, L, n + m))
    F[:T, :l, :n] = Fx
    F[:T, :l, n:] = Fu
    F[0, ~np.any(Fu[0] != 0.0, axis=1)] = 0.0  # x_0 is data: those rows are constants
    F[T, :k, :n] = Ff
    h = np.ones((T + 1, L))
    h[:T, :l] = f
    h[T, :k] = ff
    idx, val, nnz = sparse_rows(F)
    return StageRows(idx=idx, val=val, nnz=nnz, h=h)


def sparse_rows(F: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(S, R, C) stage matrices -> padded row lists (idx, val, nnz) of their nonzeros."""
    mask = F != 0.0
    nnz = mask.sum(axis=2).astype(np.int64)
    K = max(int(nnz.max()), 1) if nnz.size else 1
    order = np.argsort(~mask, axis=2, kind="stable")[:, :, :K]
    val = np.take_along_axis(F, order, axis=2)
    return order.astype(np.int64), np.ascontiguousarray(val), nnz
