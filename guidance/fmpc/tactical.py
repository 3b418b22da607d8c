"""The tactical cost: goal tracking, obstacle attraction and a capped goal pull (thesis 4.2).

Each tick this turns (goal, the previous predicted trajectory, the obstacle points) into
the per-stage cost data of an ``MpcProblem`` (per-stage ``Q``, ``Qf`` and ``x_ref``), so the
fast MPC itself stays a pure QP solver.

Symbols (thesis -> code)
    z_goal (4.1)-(4.2)   ``goal_ned`` (3,) or (T, 3), the goal position per stage; the goal
                         state is that position with zero attitude, velocity and rates
    H on z_g (4.2)       ``Q`` (stages x_1..x_{T-1}) and ``Qf`` (x_T): the goal weights
    z_obs (4.3)-(4.4)    ``obstacle_ned`` (T, 3): nearest obstacle point of each predicted stage
                         position, from the map's KD-tree, held constant within a solve
    H-bar (4.3)          ``w_obs`` * S'S, S the position selector: w_obs ||p_t - p_obs,t||^2
                         (``Attraction.POINT``), or w_obs S'NS with N = n n', n the unit normal
                         (p_t - p_obs,t)/||.||: w_obs (n'(p_t - p_obs,t))^2 (``Attraction.SURFACE``)
    gamma (4.9)          ``gamma`` (m): radius beyond which the goal pull is capped
    s_t                  ``goal_scale`` (T,): the reweighting factor min(1, gamma / ||e_t||)

The obstacle points are those nearest the previous plan's stage positions and are held
constant within a solve, as the thesis does; the hard and soft constraints of the problem
(a room box, later the corridor) keep the vehicle from touching what attracts it.

One quadratic per stage. Goal tracking plus attraction is a sum of two quadratics in x_t,
    (x - x_g)' W (x - x_g) + w (p - o)' N (p - o) = (x - c)' (W + w S'NS) (x - c) + const,
(N = I for POINT, n n' for SURFACE) with the combined reference c = x_g + delta,
(W + w S'NS) delta = w S'N(o - g). The right side lies in the range of W + w S'NS (which
contains the range of S'NS), so delta exists even when W is only semidefinite; with W's
position block decoupled from the other states delta is a 3x3 (pseudo-)solve in position
only, otherwise a 12x12 pseudo-inverse. The constant is dropped (it does not move the
minimiser).

Departures from the thesis
    (4.9) taken literally caps z_g itself: outside the radius ||z_g|| = gamma whatever z is,
    so (for an isotropic H) the goal term is constant there and its pull vanishes far from
    the goal; the thesis's stated intent (section 4.3) is a pull of bounded magnitude. We
    implement that intent as a Huber-like cost on the position error e_t = p_t - g_t: e'We
    within gamma, linear growth beyond. It stays a QP each tick through the half-quadratic
    (IRLS) majorizer: beyond gamma, the goal position weight becomes W * gamma / ||e_t|| at
    the previous plan's e_t, whose gradient there, 2 gamma W e_t / ||e_t||, has the capped
    magnitude (exactly 2 q gamma for W = q I, the gradient of the Huber cost
    ``huber_goal_cost``). The cap is per stage and on position only (the thesis norms the
    whole stacked z); velocity and attitude weights are kept, so they still damp the motion
    far from the goal.

    ``Attraction.SURFACE`` is our addition. A point cloud samples the surface, and the
    isotropic pull of (4.3) toward a sample point also anchors the vehicle along the surface
    (to the sample nearest the previous plan), which stalls wall following once the goal's
    pull along the wall falls below 2 w_obs times half the sample spacing (box scenario, 5 cm
    samples: stuck 8 cm short of the first corner, never turning it; see
    tests/guidance/test_box_scenario.py). The normal-only quadratic has the same value and
    gradient as (4.3) at the plan's position (it is the squared distance to the tangent
    plane, as in point-to-plane ICP) and no tangential anchor. POINT stays the default.

    Across the plan (``TacticalWeights.across``, our addition; the stack turns it on). When the
    goal term follows a moving reference (a global plan that already seeks cover, section 6.4:
    the MPC's attraction "refines" it), N_t becomes P_t N_t P_t, P_t = I - t_t t_t' with t_t the
    unit direction the reference travels at stage t (central differences of the stage
    references): the attraction pulls across the plan, never along it, so it shapes the route
    and leaves the plan its timing. Measured (docs/decisions.md, opengoal): leaving the L-wall's
    end for the open goal, the full pull held the SITL 0.85 s behind its plan; across, 0.15 s
    (the baseline's 0.05 s). A reference that does not move (a fixed goal, the plain FMPC of chapter
    4, a hold) has P_t = I: (4.3) as the thesis writes it.

    The thesis's (4.8) uses diag(d~)^2 for the soft term; that belongs to the solver
    (guidance.fmpc.solver), not to this cost.

Exposure (issue 14, not in the thesis). Keeping out of the observers' sight adds, per stage,
w_e lambda_b(p_t): lambda_b the blurred detection rate (guidance.visibility.smooth, 1/s) and
w_e = w_exposure (per stage; the stack passes its per-detection weight times dt, so the sum
over the horizon approximates w int lambda dt, the planner's term). lambda_b is not convex;
its quadratic model at the plan's position pb_t is Gauss-Newton on lambda = r^2, r = sqrt(lambda):
r(p) ~ r(pb) + J'(p - pb), J = grad / (2 sqrt(lambda)), so

    w_e lambda(p) ~ w_e lambda + w_e grad'(p - pb) + (p - pb)' M (p - pb),
    M = w_e grad grad' / (4 lambda)                                                     (e)

(value and gradient exact at pb; the Hessian 2M is the Gauss-Newton one, PSD and of rank
one, along the gradient only: a pull down the slope, never along the shadow's edge). Its
unconstrained minimiser along the gradient is the Newton step of r to zero, 2 lambda / |grad|
down the slope. Folded like the attraction: W_t += S'MS and W delta = r with
r = S'(M (pb - g) - w_e grad / 2). Stages where lambda_b < ``EXPOSURE_FLOOR`` (deep shadow:
nothing to gain) or the gradient vanishes (in full view on a plateau) get no term.

The pull is capped, as the goal's is in (4.9): near an observer the rate's slope grows as
1/r^3 and an uncapped w_e |grad| drove the SITL into the cage's edge and floor, past its hard
rows, where no solve was usable again (the daemon braked 200 ticks in a row, lwall_watched,
w_exposure 200). A stage whose w_e |grad| exceeds ``exposure_pull_max`` has its whole term
scaled down to that pull (M and the gradient alike: the model stays the scaled rate's).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np
from scipy.spatial import cKDTree

from guidance.errors import InvalidInputError
from guidance.model import POS
from guidance.obstacle_map import ObstacleMap
from guidance.validate import as_array
from guidance.visibility.smooth import SmoothRate

EXPOSURE_FLOOR = 1e-9  # 1/s: below this blurred rate a stage has no exposure term


class Attraction(Enum):
    """Shape of the attraction quadratic (see the module docstring)."""

    POINT = "point"  # (4.3): w ||p - p_obs||^2
    SURFACE = "surface"  # w (n'(p - p_obs))^2, n the unit normal at the plan's position


@dataclass(frozen=True)
class TacticalWeights:
    """Knobs of the tactical cost.

    w_obs             weight of the attraction w_obs ||p_t - p_obs,t||^2 (4.3); 0 disables it
                      (same units as the goal position weight: cost per m^2)
    gamma             m, radius of the capped goal pull (4.9); inf disables the cap
    attraction_range  m, obstacle points farther than this from a stage position do not attract
    attraction        Attraction.POINT (thesis (4.3)) or Attraction.SURFACE
    w_exposure        weight of the exposure term w_e lambda_b(p_t) per stage (cost per unit
                      of rate, 1/s); 0 or no exposure field disables it (module docstring (e))
    exposure_pull_max the largest pull w_e |grad lambda_b| a stage may feel (cost per m; inf:
                      uncapped)
    across            True: the attraction acts across each stage reference's direction of
                      travel only (module docstring, "Across the plan")
    """

    w_obs: float = 0.0
    gamma: float = float("inf")
    attraction_range: float = float("inf")
    attraction: Attraction = Attraction.POINT
    w_exposure: float = 0.0
    exposure_pull_max: float = float("inf")
    across: bool = False

    def __post_init__(self) -> None:
        for name in ("w_obs", "w_exposure"):
            v = getattr(self, name)
            ok = isinstance(v, (int, float, np.floating)) and np.isfinite(v) and v >= 0.0
            if not ok:
                raise InvalidInputError(f"{name}: must be a finite number >= 0, got {v!r}")
            object.__setattr__(self, name, float(v))
        for name in ("gamma", "attraction_range", "exposure_pull_max"):
            v = float(getattr(self, name))
            if np.isnan(v) or v <= 0.0:
                raise InvalidInputError(
                    f"{name}: must be > 0 (inf allowed), got {getattr(self, name)!r}")
            object.__setattr__(self, name, v)
        try:
            object.__setattr__(self, "attraction", Attraction(self.attraction))
        except ValueError:
            raise InvalidInputError(f"attraction: expected one of {[a.value for a in Attraction]}, "
                                    f"got {self.attraction!r}") from None


@dataclass(frozen=True)
class TacticalTerms:
    """The per-stage cost data of one tick, plus what it was built from.

    Q             (T-1, n, n) weights of x_1..x_{T-1}      -> MpcProblem.Q
    Qf            (n, n) weight of x_T                    -> MpcProblem.Qf
    x_ref         (T, n) combined references of x_1..x_T  -> MpcProblem.x_ref
    goal_ned      (T, 3) m, goal position of each stage
    plan_pos_ned  (T, 3) m, predicted positions the terms were linearised at
    obstacle_ned  (T, 3) m, attracting obstacle point per stage (NaN: none)
    obstacle_distance (T,) m, distance from plan_pos_ned to it (inf: none)
    goal_scale    (T,) IRLS factor s_t in (0, 1] on the goal position weight
    exposure_rate (T,) 1/s, blurred rate lambda_b at plan_pos_ned (zeros: no exposure term)
    exposure_grad (T, 3) its gradient there, 1/(s m)
    """

    Q: np.ndarray
    Qf: np.ndarray
    x_ref: np.ndarray
    goal_ned: np.ndarray
    plan_pos_ned: np.ndarray
    obstacle_ned: np.ndarray
    obstacle_distance: np.ndarray
    goal_scale: np.ndarray
    exposure_rate: np.ndarray | None = None
    exposure_grad: np.ndarray | None = None

    def stage_weight(self, t: int) -> np.ndarray:
        """Weight matrix of x_{t+1} (t = 0..T-1): Q[t] for t < T-1, Qf for the last."""
        return self.Q[t] if t < len(self.Q) else self.Qf


def huber_goal_cost(e: np.ndarray, q: float, gamma: float) -> float:
    """The capped-pull cost the reweighting majorizes, for isotropic weight W = q I.

    q ||e||^2 within gamma; q (2 gamma ||e|| - gamma^2) beyond (continuous, C^1), so the
    gradient magnitude never exceeds 2 q gamma.
    """
    r = float(np.linalg.norm(e))
    return q * r * r if r <= gamma else q * (2.0 * gamma * r - gamma * gamma)


def across_projector(goal_ned: np.ndarray) -> np.ndarray:
    """(T, 3, 3) projectors I - t t' off each stage reference's direction of travel t (the
    identity where the reference does not move)."""
    T = len(goal_ned)
    P = np.broadcast_to(np.eye(3), (T, 3, 3)).copy()
    if T < 2:
        return P
    d = np.gradient(goal_ned, axis=0)
    length = np.linalg.norm(d, axis=1)
    moving = length > 1e-9
    t = d[moving] / length[moving, None]
    P[moving] -= t[:, :, None] * t[:, None, :]
    return P


def shift_plan(x_prev: np.ndarray) -> np.ndarray:
    """Previous tick's x_1..x_T re-indexed for this tick: old x_{t+1} predicts new x_t.

    The last stage is repeated (the cost linearisation only needs positions).
    """
    return np.concatenate([x_prev[1:], x_prev[-1:]], axis=0)


class TacticalCost:
    """Builds per-stage Q, Qf, x_ref from goal weights, a goal, a plan and obstacle points.

    Q, Qf       (n, n) goal-tracking weights (symmetric PSD) of the stages and the terminal
    weights     TacticalWeights
    obstacles   an ObstacleMap, an (K, 3) array of obstacle points (NED m), or None
    pos         slice of the position in the state (default: guidance.model.POS)
    exposure    the blurred detection rate (guidance.visibility.SmoothRate) the exposure term
                follows, or None (no term whatever ``weights.w_exposure``)

    With an ObstacleMap the cost follows the map: each query compares the map's ``version``
    with the one its KD-tree came from and takes the map's new tree when it moved.
    """

    def __init__(self, Q, Qf, weights: TacticalWeights, obstacles=None, *,
                 pos: slice = POS, exposure: SmoothRate | None = None) -> None:
        Q = as_array("Q", Q, (None, None))
        n = Q.shape[0]
        Qf = as_array("Qf", Qf, (n, n))
        for name, W in (("Q", Q), ("Qf", Qf)):
            if W.shape != (n, n) or not np.allclose(W, W.T, atol=1e-12 * max(1.0, np.abs(W).max())):
                raise InvalidInputError(f"{name}: expected a symmetric ({n}, {n}) matrix")
            if np.linalg.eigvalsh(W).min() < -1e-10 * max(1.0, np.abs(W).max()):
                raise InvalidInputError(f"{name}: must be positive semidefinite")
        if not isinstance(weights, TacticalWeights):
            kind = type(weights).__name__
            raise InvalidInputError(f"weights: expected TacticalWeights, got {kind}")
        idx = np.arange(n)[pos]
        if len(idx) != 3:
            raise InvalidInputError(f"pos: expected a slice of 3 state entries, got {pos!r}")
        if exposure is not None and not isinstance(exposure, SmoothRate):
            raise InvalidInputError(
                f"exposure: expected a SmoothRate or None, got {type(exposure).__name__}")
        self.Q, self.Qf, self.weights, self.n = Q, Qf, weights, n
        self.exposure = exposure
        self._pos = idx
        self._map = obstacles if isinstance(obstacles, ObstacleMap) else None
        self._map_version = self._map.version if self._map is not None else None
        self._tree, self._points = _as_tree(obstacles)
        other = np.setdiff1d(np.arange(n), idx)
        self._decoupled = all(np.all(W[np.ix_(idx, other)] == 0.0) for W in (Q, Qf))
        # Position blocks positive definite: every stage's block stays so (s_t > 0), and the
        # 3x3 systems are solved directly rather than by pseudo-inverse.
        self._pos_definite = all(np.linalg.eigvalsh(W[np.ix_(idx, idx)]).min() > 0.0
                                 for W in (Q, Qf))

    # ------------------------------------------------------------------ queries
    def nearest_obstacles(self, pos_ned: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distance (T,) and nearest obstacle point (T, 3); inf / NaN where none attracts."""
        T = len(pos_ned)
        dist, point = np.full(T, np.inf), np.full((T, 3), np.nan)
        if self._map is not None and self._map.version != self._map_version:
            self._map_version = self._map.version
            self._tree, self._points = _as_tree(self._map)
        if self._tree is None or self.weights.w_obs == 0.0:
            return dist, point
        d, i = self._tree.query(pos_ned)
        near = d <= self.weights.attraction_range
        dist[near], point[near] = d[near], self._points[i[near]]
        return dist, point

    def goal_scale(self, plan_pos_ned: np.ndarray, goal_ned: np.ndarray) -> np.ndarray:
        """IRLS factor s_t = min(1, gamma / ||p_t - g_t||) of the capped pull (4.9)."""
        err = np.linalg.norm(plan_pos_ned - goal_ned, axis=1)
        gamma = self.weights.gamma
        return np.where(err > gamma, gamma / np.maximum(err, np.finfo(float).tiny), 1.0)

    # ------------------------------------------------------------------ the tick
    def terms(self, x0, goal_ned, T: int, previous_x=None) -> TacticalTerms:
        """Cost data of one tick.

        x0          (n,) current state
        goal_ned    (3,) fixed goal or (T, 3) per-stage (moving) reference, NED m
        T           horizon
        previous_x  the previous tick's predicted x_1..x_T (MpcSolution.x, (T, n)); it is
                    shifted one stage (shift_plan). None (first tick): x0 at every stage.
        """
        if not isinstance(T, int | np.integer) or T < 1:
            raise InvalidInputError(f"T: expected an integer >= 1, got {T!r}")
        x0 = as_array("x0", x0, (self.n,))
        goal = as_array("goal_ned", goal_ned)
        if goal.shape == (3,):
            goal = np.broadcast_to(goal, (T, 3)).copy()
        elif goal.shape != (T, 3):
            raise InvalidInputError(f"goal_ned: expected shape (3,) or ({T}, 3), got {goal.shape}")
        if previous_x is None:
            plan = np.broadcast_to(x0[self._pos], (T, 3)).copy()
        else:
            prev = as_array("previous_x", previous_x, (T, self.n))
            plan = shift_plan(prev)[:, self._pos]
        return self._build(goal, plan)

    def _build(self, goal: np.ndarray, plan: np.ndarray) -> TacticalTerms:
        T, n, p = len(goal), self.n, self._pos
        dist, obs = self.nearest_obstacles(plan)
        w = np.where(np.isfinite(dist), self.weights.w_obs, 0.0)
        s = self.goal_scale(plan, goal)
        W = np.concatenate([np.broadcast_to(self.Q, (T - 1, n, n)), self.Qf[None]], axis=0)
        # Scale the goal position block by s_t (and the position cross terms by sqrt(s_t)):
        # a congruence D W D, so each stage stays symmetric PSD.
        d = np.ones((T, n))
        d[:, p] = np.sqrt(s)[:, None]
        W = W * d[:, :, None] * d[:, None, :]
        attracted = w > 0.0
        N = np.zeros((T, 3, 3))
        if self.weights.attraction is Attraction.POINT:
            N[attracted] = np.eye(3)
        else:
            normal = plan[attracted] - obs[attracted]
            length = np.linalg.norm(normal, axis=1, keepdims=True)
            normal /= np.maximum(length, np.finfo(float).tiny)
            N[attracted] = normal[:, :, None] * normal[:, None, :]
        if self.weights.across:
            P = across_projector(goal)
            N = P @ N @ P
        extra = w[:, None, None] * N  # attraction w S'NS
        gap = np.where(attracted[:, None], obs - goal, 0.0)
        rhs_p = w[:, None] * np.einsum("tij,tj->ti", N, gap)
        lam, grad, M, r_exp = self.exposure_model(plan, goal)
        extra += M
        rhs_p += r_exp
        W[np.ix_(np.arange(T), p, p)] += extra
        x_ref = np.zeros((T, n))
        x_ref[:, p] = goal
        if np.any(rhs_p != 0.0):
            rhs = np.zeros((T, n))
            rhs[:, p] = rhs_p
            x_ref += self._solve_delta(W, rhs)
        return TacticalTerms(Q=W[:-1].copy(), Qf=W[-1].copy(), x_ref=x_ref, goal_ned=goal,
                             plan_pos_ned=plan, obstacle_ned=obs, obstacle_distance=dist,
                             goal_scale=s, exposure_rate=lam, exposure_grad=grad)

    def exposure_model(self, plan: np.ndarray, goal: np.ndarray):
        """The exposure term's quadratic model (e) at the plan's positions (T, 3):
        (lambda_b (T,), grad (T, 3), M (T, 3, 3), r (T, 3)), the stage adding
        (p - g)'M(p - g) - 2 (p - g)'r to the cost (up to a constant); zeros where off."""
        T = len(plan)
        lam, grad = np.zeros(T), np.zeros((T, 3))
        M, r = np.zeros((T, 3, 3)), np.zeros((T, 3))
        w_e = self.weights.w_exposure
        if self.exposure is None or w_e == 0.0:
            return lam, grad, M, r
        lam, grad = self.exposure.at(plan)
        on = (lam >= EXPOSURE_FLOOR) & np.any(grad != 0.0, axis=1)
        g = grad[on]
        pull = w_e * np.linalg.norm(g, axis=1)
        w = w_e * np.minimum(1.0, self.weights.exposure_pull_max / pull)  # the cap, per stage
        M[on] = w[:, None, None] * g[:, :, None] * g[:, None, :] / (4.0 * lam[on, None, None])
        r[on] = np.einsum("tij,tj->ti", M[on], plan[on] - goal[on]) - 0.5 * w[:, None] * g
        return lam, grad, M, r

    def _solve_delta(self, W: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        """delta_t with W_t delta_t = rhs_t (combined reference shift, see module docstring)."""
        p = self._pos
        if self._decoupled:
            delta = np.zeros_like(rhs)
            Wpp, b = W[:, p][:, :, p], rhs[:, p]
            if self._pos_definite:
                delta[:, p] = np.linalg.solve(Wpp, b[..., None])[..., 0]
            else:
                delta[:, p] = np.einsum("tij,tj->ti", np.linalg.pinv(Wpp, hermitian=True), b)
            return delta
        return np.einsum("tij,tj->ti", np.linalg.pinv(W, hermitian=True), rhs)

    def apply(self, problem, x0, goal_ned, previous_x=None):
        """``problem`` with this tick's Q, Qf and x_ref: returns (MpcProblem, TacticalTerms)."""
        terms = self.terms(x0, goal_ned, problem.T, previous_x)
        return problem.replace(Q=terms.Q, Qf=terms.Qf, x_ref=terms.x_ref), terms


def _as_tree(obstacles) -> tuple[cKDTree | None, np.ndarray]:
    if obstacles is None:
        return None, np.zeros((0, 3))
    if isinstance(obstacles, ObstacleMap):
        return obstacles.tree, obstacles.points
    pts = as_array("obstacles", obstacles, (None, 3))
    return (cKDTree(pts) if len(pts) else None), pts
