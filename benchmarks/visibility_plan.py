"""The planner and the MPC with the exposure cost, for benchmarks/bench_visibility.py.

    python -m benchmarks.bench_visibility --plan-only [--repeats 10]

The planner with and without the exposure cost (``--plan``, or ``--plan-only``), side by side
in one run on ``lwall_watched`` (start to ``north_east``, epsilon 2, 27 ACC primitives): cover
none / wall / sight / both at the default w_seen, and "priced" (both at w_seen = 1e-9: the
wall search paying for the exposure samples, the term's cost per edge alone; since the effort
tables and the lattice term (relaxed_lattice.py) join h with the exposure term it also
searches with them, so compare it per expansion, not per plan). Repeats are
interleaved so that the machine's load falls on all alike. Per mode: the search time (median,
best), expansions, time per expansion, and the plan's exposure (trajectory_exposure at
0.02 s, against the shortest path); and the rate field's build time on a fresh map (once per
map and observer set, outside the search); per mode also the graph's build (the heuristic
field, the effort tables, the lattice term) apart from the search, ``heuristic_ms_median``,
and their sum against the wall mode's (``*_over_wall_total``: the build is paid per plan).
And ``worlds``: the
four modes on lwall_watched, lwall_open_side, crossfire, doorway and clutter_room (first goal,
median of min(repeats, 5)): expansions, search and build time, cost, time to goal, seen seconds
and Lambda (docs/decisions.md, "Plan time with both cover costs"). And ``cold_replan``: the
whole plan call for wall / sight / both, first on a fresh map and as a replan from a later
moving start on a warm map (``plan_cold_replan``). Written under "planner" in visibility.json.
The MPC with the exposure term (``--plan``): the stack's tick on the lwall_watched closed loop
(guidance.scenarios.watched, sight cover) with w_exposure 0 and the default, and the tactical
cost's build alone (T = 20, with and without the exposure field); under "mpc".
"""

from __future__ import annotations

import time

import numpy as np

from common.world import load_world
from guidance.fmpc.tactical import TacticalCost
from guidance.model import N_STATE, POS
from guidance.obstacle_map import ObstacleMap
from guidance.planner import CoverMode, PlannerConfig, cover_cost, plan
from guidance.scenarios.watched import fly_watched
from guidance.stack.settings import StackSettings, tracking_weights
from guidance.visibility import (
    DetectionModel,
    Visibility,
    rate_field,
    smooth_rate,
    trajectory_exposure,
)


def timed(fn, repeats: int) -> tuple[float, float, object]:
    out = fn()  # warm-up (and compile)
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t0)
    return float(min(ts)), float(np.median(ts)), out


def plan_exposure(repeats: int) -> dict:
    """Plan time and exposure per cover mode on lwall_watched (see the module docstring)."""
    world = load_world("lwall_watched")
    omap = ObstacleMap.from_world(world)
    obs, goal = tuple(world.observers), world.goal("north_east")
    rate_field(ObstacleMap.from_world(world), obs, DetectionModel())  # warm-up (numba load)
    fresh = ObstacleMap.from_world(world)
    fresh.distance  # noqa: B018 (built before the clock starts)
    t0 = time.perf_counter()
    rate_field(fresh, obs, DetectionModel())
    t_rate = time.perf_counter() - t0
    modes = [CoverMode.NONE, CoverMode.WALL, CoverMode.SIGHT, CoverMode.BOTH, "priced"]
    cfgs = {m: PlannerConfig(cost=cover_cost(m), observers=obs) for m in modes[:4]}
    # the wall search, paying for the exposure samples at a weight too small to steer it:
    # the per-edge price of the term alone
    cfgs["priced"] = PlannerConfig(cost=cover_cost(CoverMode.BOTH, 1e-9), observers=obs)
    times: dict = {m: [] for m in modes}
    builds: dict = {m: [] for m in modes}
    res = {m: plan(omap, world.start, goal, cfgs[m]) for m in modes}  # warm-up (and compile)
    for r in range(repeats):
        for m in modes[r % len(modes) :] + modes[: r % len(modes)]:
            out = plan(omap, world.start, goal, cfgs[m], now=time.perf_counter)
            times[m].append(out.plan_time)
            builds[m].append(out.heuristic_time)
    vis = Visibility.of(omap, obs)
    samples = {}
    for m in modes:
        t = res[m].trajectory.times(0.02)
        samples[m] = (t, res[m].trajectory.sample(t)[0])
    rows = []
    for m in modes:
        e = trajectory_exposure(vis, DetectionModel(), *samples[m], samples[CoverMode.NONE])
        med = float(np.median(times[m]))
        rows.append({
            "cover": getattr(m, "value", m), "w_seen": cfgs[m].cost.w_seen,
            "rho_c": cfgs[m].cost.rho_c,
            "plan_ms_median": 1e3 * med, "plan_ms_best": 1e3 * float(min(times[m])),
            "heuristic_ms_median": 1e3 * float(np.median(builds[m])),
            "expansions": res[m].expansions, "us_per_expansion": 1e6 * med / res[m].expansions,
            "exposure": e.to_dict(),
        })  # fmt: skip
    by = {r["cover"]: r for r in rows}
    return {
        "scene": "lwall_watched", "goal": "north_east", "repeats": repeats,
        "rate_field_ms": 1e3 * t_rate, "rows": rows,
        "sight_over_wall_plan_time": by["sight"]["plan_ms_median"] / by["wall"]["plan_ms_median"],
        "both_over_wall_plan_time": by["both"]["plan_ms_median"] / by["wall"]["plan_ms_median"],
        "sight_over_wall_us_per_expansion": by["sight"]["us_per_expansion"]
        / by["wall"]["us_per_expansion"],
        "priced_over_wall_plan_time": by["priced"]["plan_ms_median"]
        / by["wall"]["plan_ms_median"],
        **{f"{m}_over_wall_total": total(by[m]) / total(by["wall"]) for m in ("sight", "both")},
        "worlds": plan_worlds(min(repeats, 5)),
        "cold_replan": plan_cold_replan(min(repeats, 5)),
    }  # fmt: skip


def total(row: dict) -> float:
    """ms of one plan: the search and the graph's build (heuristic, tables, lattice term)."""
    return row["plan_ms_median"] + row["heuristic_ms_median"]


PLAN_WORLDS = ("lwall_watched", "lwall_open_side", "crossfire", "doorway", "clutter_room")


def plan_worlds(repeats: int) -> list[dict]:
    """Per world and cover mode: search and build time, plan cost, time and exposure."""
    modes = [CoverMode.NONE, CoverMode.WALL, CoverMode.SIGHT, CoverMode.BOTH]
    rows = []
    for name in PLAN_WORLDS:
        world = load_world(name)
        omap, obs = ObstacleMap.from_world(world), tuple(world.observers)
        goal = world.goal(next(iter(world.goals)))
        vis = Visibility.of(omap, obs)
        cfgs = {m: PlannerConfig(cost=cover_cost(m), observers=obs) for m in modes}
        res = {m: plan(omap, world.start, goal, cfgs[m]) for m in modes}
        times: dict = {m: [] for m in modes}
        builds: dict = {m: [] for m in modes}
        for r in range(repeats):
            for m in modes[r % 4 :] + modes[: r % 4]:
                out = plan(omap, world.start, goal, cfgs[m], now=time.perf_counter)
                times[m].append(out.plan_time)
                builds[m].append(out.heuristic_time)
        t = res[CoverMode.NONE].trajectory.times(0.02)
        shortest = (t, res[CoverMode.NONE].trajectory.sample(t)[0])
        for m in modes:
            traj = res[m].trajectory
            t = traj.times(0.02)
            e = trajectory_exposure(vis, DetectionModel(), t, traj.sample(t)[0], shortest)
            rows.append({
                "world": name, "cover": m.value, "expansions": res[m].expansions,
                "plan_ms_median": 1e3 * float(np.median(times[m])),
                "heuristic_ms_median": 1e3 * float(np.median(builds[m])),
                "cost": res[m].cost.total, "time_to_goal_s": res[m].cost.time,
                "seen_s": e.time_visible, "integrated_rate": e.integrated_rate,
            })  # fmt: skip
    return rows


COLD_WORLDS = (("lwall_watched", "north_east"), ("crossfire", None))


def plan_cold_replan(repeats: int) -> list[dict]:
    """Per world and cover mode (wall / sight / both), the whole ``plan`` call (build, search,
    trajectory; median of ``repeats``, modes interleaved): ``cold``, the first plan on a fresh
    map (its distance field built before the clock: the labels, side distance, rate field and
    minimum filters are in the figure), and ``replan``, on the map of a plan already made, from
    the wall plan's state at 1 s (moving) to the same goal: what the daemon pays as the vehicle
    flies (the map's layers kept, ObstacleMap.memo; the lattice term and the search anew, the
    lattice being anchored at the start)."""
    modes = [CoverMode.WALL, CoverMode.SIGHT, CoverMode.BOTH]
    rows = []
    for name, gname in COLD_WORLDS:
        world = load_world(name)
        obs = tuple(world.observers)
        goal = world.goal(gname or next(iter(world.goals)))
        cfgs = {m: PlannerConfig(cost=cover_cost(m), observers=obs) for m in modes}
        warm = ObstacleMap.from_world(world)
        first = {m: plan(warm, world.start, goal, cfgs[m]) for m in modes}  # compile, layers
        seg = first[CoverMode.WALL].trajectory.sample(np.array([1.0]))
        p1, v1 = seg[0][0], seg[1][0]
        cold: dict = {m: [] for m in modes}
        replan: dict = {m: [] for m in modes}
        exp: dict = {}
        for r in range(repeats):
            for m in modes[r % 3 :] + modes[: r % 3]:
                fresh = ObstacleMap.from_world(world)
                fresh.distance  # noqa: B018 (built before the clock starts)
                t0 = time.perf_counter()
                plan(fresh, world.start, goal, cfgs[m])
                cold[m].append(time.perf_counter() - t0)
                t0 = time.perf_counter()
                out = plan(warm, p1, goal, cfgs[m], start_v=v1)
                replan[m].append(time.perf_counter() - t0)
                exp[m] = out.expansions
        for m in modes:
            rows.append({
                "world": name, "cover": m.value,
                "cold_ms_median": 1e3 * float(np.median(cold[m])),
                "replan_ms_median": 1e3 * float(np.median(replan[m])),
                "replan_expansions": exp[m],
            })  # fmt: skip
        wall = rows[-3]
        for row in rows[-3:]:
            row["cold_over_wall"] = row["cold_ms_median"] / wall["cold_ms_median"]
            row["replan_over_wall"] = row["replan_ms_median"] / wall["replan_ms_median"]
    return rows


def mpc_exposure(repeats: int) -> dict:
    """The MPC's tick with and without the exposure term (see the module docstring)."""
    flights = {}
    for name, w in (("no_term", 0.0), ("term", None)):
        fly_watched(CoverMode.SIGHT, w)  # warm-up
        r = fly_watched(CoverMode.SIGHT, w)
        flights[name] = {
            "w_exposure": r.w_exposure, "tick_ms": vars(r.run.tick_stats),
            "solve_ms": vars(r.run.solve_stats), "time_to_goal_s": r.run.time_to_goal,
            "time_visible_s": r.exposure.time_visible,
            "integrated_rate": r.exposure.integrated_rate,
        }  # fmt: skip
    world = load_world("lwall_watched")
    s = StackSettings(vehicle_radius=0.25, cover=CoverMode.SIGHT)
    omap = ObstacleMap.from_world(world, vehicle_radius=0.25, surface_spacing=0.05)
    Q, Qf, _ = tracking_weights(s)
    smooth = smooth_rate(omap, world.observers, DetectionModel(), s.exposure_blur)
    costs = {
        "no_term": TacticalCost(Q, Qf, s.tactical_weights(), omap),
        "term": TacticalCost(Q, Qf, s.tactical_weights(), omap, exposure=smooth),
    }
    rng = np.random.default_rng(0)
    prev = np.zeros((s.T, N_STATE))
    prev[:, POS] = world.observers[0].position + rng.uniform(-1.0, 1.0, (s.T, 3))
    x0, goal = prev[0].copy(), world.goal("north_east")
    build = {}
    for name, c in costs.items():
        best, med, _ = timed(lambda c=c: c.terms(x0, goal, s.T, prev), max(repeats, 50))
        build[name] = {"ms_best": 1e3 * best, "ms_median": 1e3 * med}
    return {"flights": flights, "cost_build": build}


def print_mpc(m: dict) -> None:
    for name, f in m["flights"].items():
        print(
            f"MPC {name:7s} w_exposure {f['w_exposure']:5.0f}: tick {f['tick_ms']['median']:.2f}"
            f" ms median / {f['tick_ms']['p90']:.2f} p90, solve {f['solve_ms']['median']:.2f}"
            f" ms median; seen {f['time_visible_s']:.2f} s, Lambda "
            f"{f['integrated_rate']:.3f}, time to goal {f['time_to_goal_s']}"
        )
    for name, b in m["cost_build"].items():
        print(
            f"tactical cost build (T = 20) {name:7s}: {b['ms_median']:.3f} ms median, "
            f"{b['ms_best']:.3f} best"
        )


def print_planner(p: dict) -> None:
    print(f"rate field (sweep + ball + rate, fresh map): {p['rate_field_ms']:.1f} ms")
    for r in p["rows"]:
        e = r["exposure"]
        print(
            f"cover {r['cover']:6s} w_seen {r['w_seen']:5.1g} plan {r['plan_ms_median']:6.1f} ms "
            f"median / {r['plan_ms_best']:6.1f} best (build {r['heuristic_ms_median']:5.1f} ms), "
            f"{r['expansions']:5d} expansions "
            f"({r['us_per_expansion']:5.1f} us each); T {e['duration']:.2f} s, seen "
            f"{e['time_visible']:.2f} s, Lambda {e['integrated_rate']:.3f}, "
            f"P {e['p_detect']:.2f}"
        )
    for r in p.get("worlds", []):
        print(
            f"{r['world']:15s} {r['cover']:5s} {r['expansions']:6d} expansions, search "
            f"{r['plan_ms_median']:7.1f} ms, build {r['heuristic_ms_median']:5.1f} ms; cost "
            f"{r['cost']:6.2f}, T {r['time_to_goal_s']:4.1f} s, seen {r['seen_s']:4.2f} s, "
            f"Lambda {r['integrated_rate']:.3f}"
        )
    for r in p.get("cold_replan", []):
        print(
            f"{r['world']:15s} {r['cover']:5s} first plan on a fresh map {r['cold_ms_median']:6.1f}"
            f" ms ({r['cold_over_wall']:.2f} x wall), replan from the state at 1 s "
            f"{r['replan_ms_median']:6.1f} ms ({r['replan_over_wall']:.2f} x wall, "
            f"{r['replan_expansions']} expansions)"
        )
    print(
        f"search + build sight / wall {p['sight_over_wall_total']:.2f}, both / wall "
        f"{p['both_over_wall_total']:.2f}"
    )
    print(
        f"plan time sight / wall {p['sight_over_wall_plan_time']:.2f}, both / wall "
        f"{p['both_over_wall_plan_time']:.2f}, per expansion sight / wall "
        f"{p['sight_over_wall_us_per_expansion']:.2f}; the wall search priced with the "
        f"exposure samples / without {p['priced_over_wall_plan_time']:.2f}"
    )
