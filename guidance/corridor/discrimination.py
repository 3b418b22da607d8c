"""Quadratic discrimination as a well-posed SDP (thesis 5.2, Algorithm 1).

Symbols (thesis -> code)
    X = {x_i}, N vehicle extreme points; Y = {y_j}, M obstacle points      (5.2)
    f(x) = x^T P x + q^T x + r                                            (5.3)
    z = [P11 P22 P33 P12 P13 P23 q1 q2 q3 r]                              (5.11)
    f(y) = lift(y) . z, lift(y) = [y1^2, y2^2, y3^2, 2y1y2, 2y1y3, 2y2y3, y1, y2, y3, 1]  (5.13)
    P - eps I >= 0 (the thesis fixes eps = 1)                             (5.15)

The problem solved here (all points relative to the vehicle position, metres)::

    minimise    trace P                       (a large ellipsoid: its axes are sqrt(k/lambda_i))
    subject to  f(x_i) <= -1,  i = 1..N      (vehicle points strictly inside; fixes the scale)
                f(y_j) >=  0,  j = 1..M      (obstacle points, and virtual points on the local box)
                P >= eps I

Departures from the thesis
    Taken literally, (5.16)-(5.22) minimise gamma = min_j f(y_j) >= 0 with P >= I: gamma goes
    to 0, every separating ellipsoid is optimal, and solvers return axes from 1.2 m to 46 m on
    the same cloud. Fixing the scale with f(x_i) <= -1 and minimising trace P makes the optimum
    unique and large in the free space; the virtual box points bound it where there are no
    obstacles. eps is 0.01 (1/m^2 per unit of f), not 1, so long thin free space is allowed.
    We solve with Clarabel's own API (no per-call modelling); ``solve_cvxpy`` states the same
    problem in cvxpy for the SCS fallback and as the reference the tests and benchmark compare
    against. Algorithm 1 puts every point in the SDP; ``separate_with_cuts`` starts from the
    nearest points (overall and per direction) and adds violated ones until none is left, which
    gives the same optimum (the dropped constraints are inactive) at a fraction of the cost.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse

from guidance.corridor.kernels import lowest_per_direction

SQRT2 = np.sqrt(2.0)
N_Z = 10
EPS_P = 0.01


@dataclass(frozen=True)
class QuadraticSolution:
    ok: bool
    P: np.ndarray
    q: np.ndarray
    r: float
    status: str
    solver: str


def lift(points: np.ndarray) -> np.ndarray:
    """(5.13): rows lift(y) with f(y) = lift(y) . z, for points (K, 3)."""
    y = np.atleast_2d(points)
    y1, y2, y3 = y[:, 0], y[:, 1], y[:, 2]
    return np.stack(
        [
            y1 * y1,
            y2 * y2,
            y3 * y3,
            2 * y1 * y2,
            2 * y1 * y3,
            2 * y2 * y3,
            y1,
            y2,
            y3,
            np.ones(len(y)),
        ],
        axis=1,
    )


def unpack(z: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """(5.11) z -> P, q, r."""
    P = np.array([[z[0], z[3], z[4]], [z[3], z[1], z[5]], [z[4], z[5], z[2]]])
    return P, np.array(z[6:9]), float(z[9])


# svec of P for Clarabel's PSD triangle cone: upper triangle by columns, off-diagonals * sqrt 2:
# [P11, sqrt2 P12, P22, sqrt2 P13, sqrt2 P23, P33] in terms of z.
_SVEC_OF_Z = np.zeros((6, N_Z))
for row, (col, scale) in enumerate(
    [(0, 1.0), (3, SQRT2), (1, 1.0), (4, SQRT2), (5, SQRT2), (2, 1.0)]
):
    _SVEC_OF_Z[row, col] = scale
_SVEC_I = np.array([1.0, 0.0, 1.0, 0.0, 0.0, 1.0])
_TRACE = np.array([1.0, 1.0, 1.0, 0, 0, 0, 0, 0, 0, 0])


def solve_clarabel(
    X: np.ndarray, Y: np.ndarray, eps: float = EPS_P, max_iter: int | None = None
) -> QuadraticSolution:
    """The SDP above with Clarabel: min c.z s.t. A z + s = b, s in R+^(N+M) x S+^3.

    ``max_iter``: Clarabel's iteration cap (None: its default)."""
    import clarabel

    Lx, Ly = lift(X), lift(Y)
    A = np.vstack([Lx, -Ly, -_SVEC_OF_Z])
    b = np.concatenate([-np.ones(len(Lx)), np.zeros(len(Ly)), -eps * _SVEC_I])
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    if max_iter is not None:
        settings.max_iter = int(max_iter)
    solver = clarabel.DefaultSolver(
        sparse.csc_matrix((N_Z, N_Z)),
        _TRACE,
        sparse.csc_matrix(A),
        b,
        [clarabel.NonnegativeConeT(len(Lx) + len(Ly)), clarabel.PSDTriangleConeT(3)],
        settings,
    )
    sol = solver.solve()
    status = str(sol.status).split(".")[-1]
    z = np.asarray(sol.x, float)
    ok = status in ("Solved", "AlmostSolved") and bool(np.all(np.isfinite(z)))
    P, q, r = unpack(z) if ok else (np.full((3, 3), np.nan), np.full(3, np.nan), float("nan"))
    return QuadraticSolution(ok, P, q, r, status, "clarabel")


def solve_cvxpy(
    X: np.ndarray, Y: np.ndarray, solver: str = "CLARABEL", eps: float = EPS_P, **solver_options
) -> QuadraticSolution:
    """The same SDP stated in cvxpy (``solver`` "CLARABEL" or "SCS")."""
    import cvxpy as cp

    P = cp.Variable((3, 3), symmetric=True)
    q = cp.Variable(3)
    r = cp.Variable()
    z = cp.hstack([P[0, 0], P[1, 1], P[2, 2], P[0, 1], P[0, 2], P[1, 2], q, r])
    cons = [lift(X) @ z <= -1.0, lift(Y) @ z >= 0.0, P - eps * np.eye(3) >> 0]
    prob = cp.Problem(cp.Minimize(cp.trace(P)), cons)
    try:
        prob.solve(solver=solver, **solver_options)
    except cp.error.SolverError as exc:
        return QuadraticSolution(
            False,
            np.full((3, 3), np.nan),
            np.full(3, np.nan),
            float("nan"),
            f"solver error: {exc}",
            solver.lower(),
        )
    ok = prob.status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) and P.value is not None
    if ok and prob.status == cp.OPTIMAL_INACCURATE:
        # SCS says "inaccurate" after its iteration cap whatever the iterate (after one
        # iteration: P indefinite, obstacle points 2 m inside): keep it only if it separates
        # to the cut loop's tolerance (``separate_with_cuts``, f(y) >= -1e-6).
        zv, tol = z.value, 1e-6
        ok = bool(np.all(lift(X) @ zv <= -1.0 + tol) and np.all(lift(Y) @ zv >= -tol)
                  and np.linalg.eigvalsh(P.value)[0] >= eps - tol)
    if not ok:
        return QuadraticSolution(
            False,
            np.full((3, 3), np.nan),
            np.full(3, np.nan),
            float("nan"),
            str(prob.status),
            solver.lower(),
        )
    return QuadraticSolution(
        True, np.array(P.value), np.array(q.value), float(r.value), str(prob.status), solver.lower()
    )


def solve(
    X: np.ndarray, Y: np.ndarray, clarabel_max_iter: int | None = None, scs_max_iters: int = 20000
) -> QuadraticSolution:
    """Clarabel first; if it fails, SCS through cvxpy (the caps: for tests to make them fail)."""
    first = solve_clarabel(X, Y, max_iter=clarabel_max_iter)
    if first.ok:
        return first
    second = solve_cvxpy(X, Y, "SCS", eps_abs=1e-7, eps_rel=1e-7, max_iters=scs_max_iters)
    if second.ok:
        return second
    return QuadraticSolution(
        False,
        first.P,
        first.q,
        first.r,
        f"clarabel: {first.status}; scs: {second.status}",
        "clarabel+scs",
    )


def quadratic_at(P: np.ndarray, q: np.ndarray, r: float, T: np.ndarray) -> np.ndarray:
    """f (5.3) at the columns of T (3, K)."""
    return ((P @ T) * T).sum(axis=0) + q @ T + r


def separate_with_cuts(
    X: np.ndarray,
    T: np.ndarray,
    Y_virtual: np.ndarray,
    near: np.ndarray,
    k_cut: int = 32,
    tol: float = 1e-6,
    max_rounds: int = 20,
    n_side: int = 4,
) -> tuple[QuadraticSolution, int]:
    """Solve on the points ``near`` (column indices into T (3, M), e.g. the nearest K) and the
    nearest point in each of 6 n_side^2 direction bins around the vehicle; then add violated
    points (f(y) < -tol) as cuts, the most violated per direction bin (up to ``k_cut``, so the
    cuts spread over the cloud instead of crowding one spot), and re-solve until none violate.

    Returns the solution and the number of re-solves. The final f separates every column
    (f(y) >= -tol) unless the solution is not ok.
    """
    active = np.zeros(T.shape[1], dtype=bool)
    active[near] = True
    d2 = (T * T).sum(axis=0)
    first = lowest_per_direction(T, d2, np.ones(T.shape[1], dtype=np.bool_), n_side)
    active[first[first >= 0]] = True
    for rounds in range(max_rounds + 1):
        sol = solve(X, np.concatenate([T[:, active].T, Y_virtual]))
        if not sol.ok:
            return sol, rounds
        f = quadratic_at(sol.P, sol.q, sol.r, T)
        violated = (f < -tol) & ~active
        if not violated.any():
            return sol, rounds
        worst = lowest_per_direction(T, f, violated, n_side)
        worst = worst[worst >= 0]
        worst = worst[np.argsort(f[worst])[:k_cut]]
        active[worst] = True
    return QuadraticSolution(
        False, sol.P, sol.q, sol.r, f"still violated after {max_rounds} cut rounds", sol.solver
    ), max_rounds
