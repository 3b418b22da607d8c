"""The parameter study of the planner's cover weights (thesis ch. 8's Taguchi study; issue 14).

    design(budget)                    -> [Candidate]  orthogonal array over the wall weights
    neighbours(cand)                  -> [Candidate]  the finer grid round a choice (d_thr, rho_T')
    summarize(figures_per_scene, i)   -> Summary       the targets' figures of candidate i
    taguchi_best(cands, summaries)    -> Candidate     the best level of each factor (main effects)
    choose(summaries)                 -> int           the candidate with the widest target margin
    pareto(x, y)                      -> bool mask     not dominated (x smaller, y larger better)

Factors (CoverCost names, cost.py): rho_c, f_max, d_thr, and the time weight of the searched
form rho_T' = rho_t - rho_c f_max (cost.py (b)); the array sets rho_T', so every row is a valid
CoverCost (rho_t = rho_T' + rho_c f_max), k = 1. rho_c and f_max enter the cost only through
their product (F = f_max (1 - d/d_thr)^k), so they are two factors of one product: the main
effects show it. The arrays: L9 = rows (i, j, i+j, i+2j) mod 3 (strength 2); L27 = (a, b, c,
a+b+c) mod 3 (strength 3: every pair and triple of factors at every level combination).

The plans themselves are guidance.scenarios.cover_runs's (make_problem, evaluate, run_study).
Figures of a plan (``cover_runs.PlanFigures``): time to goal (the plan's duration, s),
seconds and fraction within ``COVER_WITHIN`` m of an obstacle (planner.cover_time), and with
observers the integrated detection rate (guidance.visibility.exposure).
Targets (issue 14), each over a scene set:
    cover    median over scenes of cover_s / cover_s(shortest) >= 2   (0/0 counts as 1, x/0 inf)
    lwall    on every LWALL scene (route past a leg at 1.3 m) and every user scene
             (``tacguide tune``; kinds ROUTE_KINDS): cover fraction >= 0.3 and time to goal
             <= 1.3 x the shortest path's
    search   every plan within EXPANSION_LIMIT expansions (deterministic, unlike its time)
``margin`` is the smallest relative slack of the three (>= 0: all met); candidates with a failed
plan get -inf; ``route_margin`` the same without the cover ratio. The choice (training scenes
only): those meeting all, else those meeting all but the cover ratio, then the gate's checks
(the shipped cage), then the margin. The cover ratio is also reported over the scenes where
doubling fits in TARGET_LWALL_TIME_RATIO x the time (the shortest path's share within
COVER_WITHIN at most FEASIBLE_SHARE = 0.65) and with "in cover" read from a wall's sides
(cover_field.py).

Level sets (``LEVEL_SETS``): "base" and "strong" with the linear potential (k 1) on the side
distance; "held" with F of (6.11) flat within about 1 m (k 0.3, d_thr 1-1.3 m) on the banded
distance (``top_band`` 0.5 m, cover_field.py) over rewards 2-4 x the base's. A table's ``k`` and
``top_band`` hold for all its rows.

Refinement (``neighbours``): the array's levels are 0.6 m apart in d_thr and 0.5-1 apart in
rho_T', and the shipped cage's open goal has a 4.5 s plan (1.2 x the shortest, by the demo's
window) only in a band between them (d_thr 1.5-1.8 m at rho_T' 2-2.5 with rho_c f_max 11.25;
docs/decisions.md "Demo scene 2 under 1.3x"): the choice's neighbours on a finer grid, rho_c
and f_max kept, are planned and judged as the array's rows, and the choice is made again.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from guidance.errors import InvalidInputError
from guidance.planner import CoverCost

COVER_WITHIN = 1.0  # m, "in cover" (tacguide plan's figure)
TARGET_COVER_RATIO = 2.0
TARGET_LWALL_FRACTION = 0.3
TARGET_LWALL_TIME_RATIO = 1.3
ROUTE_KINDS = ("lwall", "user")
FEASIBLE_SHARE = TARGET_LWALL_TIME_RATIO / TARGET_COVER_RATIO  # 0.65: see Summary
EXPANSION_LIMIT = 50_000  # per plan: the stack plans off the tick, but not for seconds
FACTORS = ("rho_c", "f_max", "d_thr", "rho_time")
FIXED = ("k", "top_band")  # a level table's one value for all its rows, when it names one
LEVELS = {
    "rho_c": (9.0, 12.0, 18.0),
    "f_max": (1.0, 1.25, 1.5),
    "d_thr": (1.4, 2.0, 2.6),  # m
    "rho_time": (0.5, 1.0, 2.0),
    "k": 1.0,
    "top_band": 0.0,
}
# With the side distance (cover_field.py) a strong reward no longer takes the cage's hidden goal
# over the wall, so the study also spans stronger rewards (``--levels strong``)
LEVELS_STRONG = {
    "rho_c": (18.0, 36.0, 72.0),
    "f_max": (1.0, 1.25, 1.5),
    "d_thr": (1.2, 1.4, 1.7),  # m
    "rho_time": (0.5, 1.0, 2.0),
    "k": 1.0,
    "top_band": 0.0,
}
# The held-out entry's shape (docs/decisions.md "Held-out cover x 2"): the potential flat within
# about 1 m (k 0.3, d_thr 1-1.3 m: where "in cover" is counted) and a low top's cover up to
# 0.5 m below (cover_field.py, D_b), over stronger rewards; ``k`` and ``top_band`` are fixed
# entries of the table (cost_of), not factors of the array
LEVELS_HELD = {**LEVELS, "rho_c": (18.0, 27.0, 36.0), "d_thr": (1.0, 1.1, 1.3),  # m
               "k": 0.3, "top_band": 0.5}  # f_max and rho_T' the base's
# the held array's rho_c main effect rose to its top level (36): the same shape further up
LEVELS_HELD_STRONG = {**LEVELS_HELD, "rho_c": (36.0, 54.0, 72.0)}
LEVEL_SETS = {"base": LEVELS, "strong": LEVELS_STRONG, "held": LEVELS_HELD,
              "held_strong": LEVELS_HELD_STRONG}
# the refinement's offsets from the choice (``neighbours``): d_thr m, rho_T' per s
REFINE_D_THR = (-0.1, 0.0, 0.1, 0.2)
REFINE_RHO_TIME = (-0.5, 0.0, 0.5, 1.0, 1.5)

# The study's choice with the side distance (python -m benchmarks.run cover-study: L27-04's
# neighbour d_thr + 0.2, rho_T' + 1.5, the only set whose cage open goal is within 1.3 x by the
# demo's window; docs/decisions.md "Demo scene 2 under 1.3x"): CoverCost's default. Before it,
# L27-04 itself (12.25, 9, 1.25, 1.4: 1.37 x by the window); the 3D-distance study chose (23.5,
# 18, 1.25, 2), which took the hidden goal over the wall; the strong array's best quadruples rho_t.
RECOMMENDED_WALL = CoverCost(rho_t=13.75, rho_c=9.0, f_max=1.25, d_thr=1.6, k=1.0)
# The "held" array's choice (python -m benchmarks.run cover-study --levels held: L27-24): every
# target met on the training scenes (cover x 2.36, route 62 % at 1.14 x, cage o/h/b), not on the
# held-out ones (cover x 1.78); its rho_t is 3.4 x the default's, so it is not the default
# (docs/decisions.md "Held-out cover x 2")
HELD_STUDY_WALL = CoverCost(rho_t=47.0, rho_c=36.0, f_max=1.25, d_thr=1.3, k=0.3, top_band=0.5)


@dataclass(frozen=True)
class Candidate:
    """One weight set: ``levels`` (index per factor, None: not from the array), its cost."""

    name: str
    cost: CoverCost
    levels: tuple[int, ...] | None = None

    def to_dict(self) -> dict:
        c = self.cost
        return {"name": self.name, "rho_c": c.rho_c, "f_max": c.f_max, "d_thr": c.d_thr,
                "rho_t": c.rho_t, "rho_time": c.rho_time, "k": c.k, "w_seen": c.w_seen,
                "sides_only": c.sides_only, "top_band": c.top_band,
                "levels": None if self.levels is None else list(self.levels)}


def l9() -> np.ndarray:
    """The L9(3^4) orthogonal array, rows (i, j, i+j, i+2j) mod 3."""
    return np.array([[i, j, (i + j) % 3, (i + 2 * j) % 3] for i in range(3) for j in range(3)])


def l27() -> np.ndarray:
    """A strength-3 OA(27, 4, 3): rows (a, b, c, a+b+c) mod 3."""
    return np.array([[a, b, c, (a + b + c) % 3] for a in range(3) for b in range(3)
                     for c in range(3)])


def cost_of(levels: Sequence[int], base: CoverCost | None = None,
            table: dict | None = None) -> CoverCost:
    """The CoverCost at one level index per factor (rho_t = rho_T' + rho_c f_max) of ``table``
    (default LEVELS)."""
    table = table or LEVELS
    v = {f: table[f][int(i)] for f, i in zip(FACTORS, levels, strict=True)}
    base = replace(base or CoverCost(), **{f: table[f] for f in FIXED if f in table})
    return replace(base, rho_c=v["rho_c"], f_max=v["f_max"], d_thr=v["d_thr"],
                   rho_t=v["rho_time"] + v["rho_c"] * v["f_max"])


def design(budget: int = 27, table: dict | None = None) -> list[Candidate]:
    """The array's candidates over ``table`` (default LEVELS): L27 when budget >= 27, else the
    first ``budget`` rows of L9 (2 <= budget; a cut L9 is no longer orthogonal)."""
    if isinstance(budget, bool) or not isinstance(budget, (int, np.integer)) or budget < 2:
        raise InvalidInputError(f"budget: expected an integer >= 2, got {budget!r}")
    rows = l27() if budget >= 27 else l9()[:budget]
    tag = "L27" if budget >= 27 else "L9"
    return [Candidate(f"{tag}-{n + 1:02d}", cost_of(r, table=table), tuple(int(x) for x in r))
            for n, r in enumerate(rows)]


def neighbours(cand: Candidate, d_thr_steps: Sequence[float] = REFINE_D_THR,
               rho_time_steps: Sequence[float] = REFINE_RHO_TIME) -> list[Candidate]:
    """The finer grid round ``cand`` (module docstring, Refinement): d_thr + each d_thr step and
    rho_T' + each rho_time step, rho_c, f_max and k kept; ``cand`` itself and grid points with
    d_thr <= 0 or rho_T' < 0 left out."""
    c = cand.cost
    out = []
    for dd in d_thr_steps:
        for dr in rho_time_steps:
            d_thr, rho_time = round(c.d_thr + dd, 6), round(c.rho_time + dr, 6)
            if (dd == 0.0 and dr == 0.0) or d_thr <= 0.0 or rho_time < 0.0:
                continue
            cost = replace(c, d_thr=d_thr, rho_t=rho_time + c.rho_c * c.f_max)
            out.append(Candidate(f"{cand.name}+d{dd:+g}+t{dr:+g}", cost))
    return out


def cover_ratio(cover_s: float, base_s: float) -> float:
    """cover_s / base_s, with 0/0 = 1 (as the shortest path) and x/0 = inf."""
    if base_s > 1e-9:
        return cover_s / base_s
    return float("inf") if cover_s > 1e-9 else 1.0


@dataclass(frozen=True)
class Summary:
    """A candidate's figures over a scene set (see the module doc)."""

    n_scenes: int
    all_ok: bool
    median_cover_ratio: float
    median_time_ratio: float
    max_time_ratio: float
    lwall_min_fraction: float | None
    lwall_median_fraction: float | None
    lwall_max_time_ratio: float | None
    lwall_median_time_ratio: float | None
    median_exposure_ratio: float | None
    median_plan_s: float | None
    max_plan_s: float | None
    max_expansions: int
    margin: float
    per_scene: list = field(default_factory=list)
    route_margin: float = float("-inf")  # the margin of every target but the cover ratio's
    # the median cover ratio over the scenes where doubling fits in 1.3 x the time (the
    # shortest path's share within COVER_WITHIN at most FEASIBLE_SHARE), and their count
    median_cover_ratio_feasible: float | None = None
    n_feasible: int = 0
    # the same ratio with "in cover" as within COVER_WITHIN of a wall's SIDE (cover_field.py:
    # a box's top below the vehicle does not count), for comparison; not a target
    median_side_ratio: float | None = None

    def meets(self) -> bool:
        return self.margin >= 0.0

    def to_dict(self) -> dict:
        """Plain data; infinities as the strings "inf" / "-inf" (strict JSON has none)."""
        return _finite(asdict(self))


def _finite(x):
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_finite(v) for v in x]
    if isinstance(x, float) and not np.isfinite(x):
        return str(x)
    return x


def _med(xs):
    xs = [x for x in xs if x is not None]
    return float(np.median(xs)) if xs else None


def summarize(results: Sequence[tuple], i: int) -> Summary:
    """Candidate i's ``Summary`` over (problem, evaluate(...)) pairs (guidance.scenarios.
    cover_runs)."""
    rows, ok = [], True
    for prob, ev in results:
        b, p = ev["baseline"], ev["plans"][i]
        ok &= p.ok and b.ok
        if not (p.ok and b.ok):
            rows.append({"scene": prob.name, "kind": prob.kind, "status": p.status})
            continue
        expo = None
        if p.exposure is not None and b.exposure is not None:
            expo = p.exposure / b.exposure if b.exposure > 1e-12 else None
        rows.append({"scene": prob.name, "kind": prob.kind, "status": p.status,
                     "cover_ratio": cover_ratio(p.cover_s, b.cover_s),
                     "time_ratio": p.time_s / b.time_s, "cover_fraction": p.cover_fraction,
                     "cover_s": p.cover_s, "base_cover_s": b.cover_s, "time_s": p.time_s,
                     "base_time_s": b.time_s, "exposure_ratio": expo, "plan_s": p.plan_s,
                     "expansions": p.expansions,
                     "side_ratio": None if p.side_s is None or b.side_s is None
                     else cover_ratio(p.side_s, b.side_s)})
    good = [r for r in rows if "time_ratio" in r]
    lw = [r for r in good if r["kind"] in ROUTE_KINDS]
    cr = _med([r["cover_ratio"] for r in good]) if good else 0.0
    lw_frac = min(r["cover_fraction"] for r in lw) if lw else None
    lw_time = max(r["time_ratio"] for r in lw) if lw else None
    max_exp = max((p_["expansions"] for p_ in rows if "expansions" in p_), default=0)
    margins = [EXPANSION_LIMIT / max(max_exp, 1) - 1.0]
    if lw:
        margins += [lw_frac / TARGET_LWALL_FRACTION - 1.0,
                    TARGET_LWALL_TIME_RATIO / lw_time - 1.0]
    route_margin = float(min(margins)) if ok else float("-inf")
    margins.append(cr / TARGET_COVER_RATIO - 1.0)
    feasible = [r["cover_ratio"] for r in good if r["base_cover_s"] <= FEASIBLE_SHARE
                * r["base_time_s"]]
    plan_s = [r["plan_s"] for r in good if r["plan_s"] is not None]
    return Summary(
        n_scenes=len(rows), all_ok=bool(ok), median_cover_ratio=cr,
        median_time_ratio=_med([r["time_ratio"] for r in good]) or float("nan"),
        max_time_ratio=max((r["time_ratio"] for r in good), default=float("nan")),
        lwall_min_fraction=lw_frac,
        lwall_median_fraction=_med([r["cover_fraction"] for r in lw]),
        lwall_max_time_ratio=lw_time,
        lwall_median_time_ratio=_med([r["time_ratio"] for r in lw]),
        median_exposure_ratio=_med([r["exposure_ratio"] for r in good]),
        median_plan_s=_med(plan_s), max_plan_s=max(plan_s) if plan_s else None,
        max_expansions=int(max_exp),
        margin=float(min(margins)) if ok else float("-inf"), per_scene=rows,
        route_margin=route_margin, median_cover_ratio_feasible=_med(feasible),
        n_feasible=len(feasible),
        median_side_ratio=_med([r["side_ratio"] for r in good]))


def choose(summaries: Sequence[Summary], gate_scores: Sequence[int] | None = None) -> int:
    """The index that meets the targets (margin >= 0) and, among those, passes the most gate
    checks (``gate_scores``, e.g. the shipped scenes' behaviours); then the widest margin, the
    shorter median time to goal, the first. With none meeting them all: those that meet every
    target but the cover ratio (route_margin >= 0) first, by gate checks, then margin."""
    if not summaries:
        raise InvalidInputError("summaries: nothing to choose from")
    gate_scores = list(gate_scores) if gate_scores is not None else [0] * len(summaries)
    key = [(s.margin >= 0.0, s.route_margin >= 0.0, g if s.route_margin >= 0.0 else 0, s.margin,
            -(s.median_time_ratio if np.isfinite(s.median_time_ratio) else 9e9))
           for s, g in zip(summaries, gate_scores, strict=True)]
    return max(range(len(key)), key=lambda j: key[j])


def main_effects(cands: Sequence[Candidate], summaries: Sequence[Summary]) -> dict:
    """Mean margin (clipped to [-1, 3], failed plans as -1) per level of each factor, over the
    candidates that came from the array."""
    out = {}
    for f_i, f in enumerate(FACTORS):
        means = []
        for lev in range(3):
            m = [float(np.clip(s.margin, -1.0, 3.0)) for c, s in zip(cands, summaries,
                                                                     strict=True)
                 if c.levels is not None and c.levels[f_i] == lev]
            means.append(float(np.mean(m)) if m else None)
        out[f] = means
    return out


def taguchi_best(cands: Sequence[Candidate], summaries: Sequence[Summary],
                 table: dict | None = None) -> Candidate:
    """The confirmation run: the best level of each factor (of ``table``) by its main
    effect."""
    eff = main_effects(cands, summaries)
    levels = tuple(int(np.nanargmax([np.nan if m is None else m for m in eff[f]]))
                   for f in FACTORS)
    return Candidate("taguchi", cost_of(levels, table=table), levels)


def pareto(x, y) -> np.ndarray:
    """Mask of the points (x_i, y_i) no other point beats: x no larger and y no smaller, one of
    them strictly (x: time ratio, lower is better; y: cover, higher is better)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    keep = np.ones(len(x), bool)
    for i in range(len(x)):
        better = (x <= x[i]) & (y >= y[i]) & ((x < x[i]) | (y > y[i]))
        keep[i] = not better.any()
    return keep
