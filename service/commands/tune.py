"""``tacguide tune``: the cover-weight study (guidance.scenarios.cover_study) on a user's scene.

    tacguide tune --world FILE [--start x,y,z] [--goal x,y,z | --goal-name NAME]
                  [--observer N,E,D[,RANGE] ...] [--budget N] [--png FILE] [--json FILE]
                  [--radius R] [--resolution RES]

NED metres. Plans the shortest path and the wall cost at each weight set of the study's
orthogonal array (``--budget`` sets: 27 = the L27, fewer = the first rows of the L9) from the
start to the goal, prints a table (time to goal and time within 1 m of cover against the
shortest path, exposure with observers) and the recommended weights: the widest margin on
the issue's targets (cover >= 2 x the shortest path's, >= 30 % of the time within 1 m,
<= 1.3 x its time to goal). ``--png``: the Pareto front of cover against time to goal.

``table`` and ``draw_pareto`` are shared with benchmarks/bench_cover_study.py.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from service.errors import fail


def register(sub) -> None:
    p = sub.add_parser(
        "tune",
        help="find cover weights for your own scene (a parameter study)",
        description="Run the cover-weight study (orthogonal array over rho_c, f_max, d_thr, "
        "rho_t) on a world file and recommend weights; NED metres.",
    )
    p.add_argument("--world", required=True, help="world JSON file or shipped world name")
    p.add_argument("--start", help="x,y,z start (default: the world's start)")
    p.add_argument("--goal", help="x,y,z goal")
    p.add_argument("--goal-name", help="a named goal of the world")
    p.add_argument(
        "--observer", action="append", default=[], metavar="N,E,D[,RANGE]",
        help="an observer (NED m, optional range m); repeatable; replaces the world's",
    )
    p.add_argument("--budget", type=int, default=9,
                   help="weight sets to try (27: the full L27 array; default 9: the L9)")
    p.add_argument("--png", help="draw the Pareto front here")
    p.add_argument("--json", help="write the study's figures here")
    p.add_argument("--radius", type=float, default=0.25, help="vehicle radius, m")
    p.add_argument("--resolution", type=float, default=0.1, help="map voxel size, m")
    p.set_defaults(func=_run)


def _run(args) -> int:
    from service.compile_notice import compile_notice

    with compile_notice("tune"):
        return _tune(args)


def _tune(args) -> int:
    from dataclasses import replace

    from common.world import WorldError, load_world
    from guidance.errors import GuidanceError
    from guidance.planner import CoverCost, PlannerConfig
    from guidance.scenarios.cover_runs import figures, make_problem, run_study
    from guidance.scenarios.cover_study import RECOMMENDED_WALL, Candidate
    from service.commands.observer_flags import parse_observer
    from service.commands.plan import endpoints

    try:
        world = load_world(args.world)
        start, goal = endpoints(world, args, sole_goal=True)
        if args.budget < 2:
            raise ValueError(f"--budget: at least 2 weight sets, got {args.budget}")
        if args.observer:
            world = replace(world, observers=tuple(parse_observer(x) for x in args.observer))
    except (ValueError, WorldError) as exc:
        return fail(str(exc))
    say = _progress()
    try:
        prob = make_problem(world, start, goal, "user", args.radius, args.resolution)
        say(f"tune: {world.name}, the shortest path first")
        base = figures(prob, CoverCost().baseline(), PlannerConfig())
        if not base.ok:
            return fail(f"no plan ({base.status}) from {start.tolist()} to {goal.tolist()}",
                        code=1)
        say(f"tune: {args.budget} weight sets of the study's array, the default and the "
            "generated scenes' choice")
        result = run_study([prob], budget=args.budget, config=PlannerConfig(),
                           now=time.perf_counter, progress=say,
                           references=[Candidate("default", CoverCost())] + (
                               [] if RECOMMENDED_WALL == CoverCost()
                               else [Candidate("study", RECOMMENDED_WALL)]))
    except (GuidanceError, WorldError) as exc:
        return fail(str(exc))
    for line in table(result.candidates, result.train, result.chosen):
        print(line)
    best = result.candidates[result.chosen]
    c, s = best.cost, result.train[result.chosen]
    verdict = "meets the targets" if s.meets() else "best found, but misses a target"
    print(f"recommended ({best.name}, {verdict}): CoverCost(rho_t={c.rho_t:g}, "
          f"rho_c={c.rho_c:g}, f_max={c.f_max:g}, d_thr={c.d_thr:g}, k={c.k:g})")
    if args.json:
        Path(args.json).write_text(json.dumps(
            {"world": world.name, "start": start.tolist(), "goal": goal.tolist(),
             **result.to_dict()}, indent=1))
    if args.png:
        draw_pareto(result.candidates, result.train, result.chosen, args.png,
                    f"tacguide tune: {world.name}")
    return 0


def _progress():
    t0 = time.perf_counter()

    def say(msg: str) -> None:
        print(f"[{time.perf_counter() - t0:6.1f} s] {msg}", flush=True)

    return say


def _f(x, spec: str = ".2f") -> str:
    if x is None:
        return "-"
    if isinstance(x, float) and not np.isfinite(x):
        return "inf" if x > 0 else "-inf"
    return format(x, spec)


def table(candidates, summaries, chosen: int | None = None) -> list[str]:
    """The study's table, one line per candidate (``*``: the chosen one)."""
    head = (f"  {'weights':<9} {'rho_c':>6} {'f_max':>5} {'d_thr':>5} {'rho_t':>6} "
            f"{'cover x':>7} {'time x':>6} {'route %':>7} {'route t x':>9} {'seen x':>6} "
            f"{'max exp':>7} {'margin':>6}")
    lines = [head]
    for i, (cand, s) in enumerate(zip(candidates, summaries, strict=True)):
        c = cand.cost
        frac = None if s.lwall_min_fraction is None else 100 * s.lwall_min_fraction
        lines.append(
            f"{'*' if i == chosen else ' '} {cand.name:<9} {c.rho_c:>6g} {c.f_max:>5g} "
            f"{c.d_thr:>5g} {c.rho_t:>6g} {_f(s.median_cover_ratio):>7} "
            f"{_f(s.median_time_ratio):>6} {_f(frac, '.0f'):>7} "
            f"{_f(s.lwall_max_time_ratio):>9} {_f(s.median_exposure_ratio):>6} "
            f"{s.max_expansions:>7d} {_f(s.margin):>6}")
    lines.append("  cover x: median over scenes of the time within 1 m of cover / the shortest "
                 "path's; route %: least share of time within 1 m on a route past a wall; "
                 "t x: time to goal / the shortest path's (median; route: worst); seen x: "
                 "median integrated detection rate / the shortest path's")
    return lines


def draw_pareto(candidates, summaries, chosen, path, title, held=None, sight=None) -> None:
    """Cover against time to goal per candidate (Pareto front joined), the route panel, and
    optionally ``held`` {name: Summary} (held-out) and ``sight`` [(w_seen, Summary)]."""
    from guidance.scenarios.cover_study import (
        TARGET_LWALL_FRACTION,
        TARGET_LWALL_TIME_RATIO,
        pareto,
    )
    from service.draw import pyplot

    plt = pyplot()
    n = 3 if sight else 2
    fig, axes = plt.subplots(1, n, figsize=(5.2 * n, 4.4))
    panels = [
        ("mean time to goal / shortest", "median share of time within 1 m of cover",
         lambda s: (_per_scene(s, "time_ratio", np.mean), _per_scene(s, "cover_fraction"))),
        ("worst route time to goal / shortest", "least route share within 1 m of cover",
         lambda s: (s.lwall_max_time_ratio, s.lwall_min_fraction)),
    ]
    for ax, (xl, yl, xy) in zip(axes, panels, strict=False):
        pts = [(i, *xy(s)) for i, s in enumerate(summaries) if s.all_ok]
        pts = [(i, x, y) for i, x, y in pts if x is not None and y is not None]
        if pts:
            idx, x, y = (np.array(v) for v in zip(*pts, strict=True))
            front = pareto(x, y)
            ax.scatter(x, y, c="0.6", s=18, label="weight sets (training)")
            order = np.argsort(x[front])
            ax.plot(x[front][order], y[front][order], "-o", c="tab:blue", ms=4,
                    label="Pareto front")
            for i, xi, yi in pts:
                if i == chosen or candidates[i].levels is None:
                    ax.annotate(candidates[i].name, (xi, yi), fontsize=7)
            if chosen in list(idx):
                j = list(idx).index(chosen)
                ax.scatter([x[j]], [y[j]], marker="*", s=160, c="tab:red", zorder=5,
                           label="chosen (training)")
        for name, s in (held or {}).items():
            hx, hy = xy(s)
            if hx is not None and hy is not None:
                ax.scatter([hx], [hy], marker="D", s=40, zorder=6, label=f"{name} (held-out)")
        ax.set_xlabel(xl)
        ax.set_ylabel(yl)
        ax.grid(alpha=0.3)
    axes[1].axhline(TARGET_LWALL_FRACTION, ls="--", c="k", lw=0.8)
    axes[1].axvline(TARGET_LWALL_TIME_RATIO, ls="--", c="k", lw=0.8)
    axes[0].legend(fontsize=7)
    if sight:
        ax = axes[2]
        xs = [s.median_time_ratio for _, s in sight]
        ys = [s.median_exposure_ratio for _, s in sight]
        ax.plot(xs, ys, "-o", c="tab:green")
        for (w, _), xi, yi in zip(sight, xs, ys, strict=True):
            ax.annotate(f"w_seen {w:g}", (xi, yi), fontsize=7)
        ax.set_xlabel("median time to goal / shortest")
        ax.set_ylabel("median exposure / shortest path's")
        ax.set_title("sight cost (held-out scenes)", fontsize=9)
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _per_scene(s, key, stat=np.median):
    xs = [r[key] for r in s.per_scene if key in r]
    return float(stat(xs)) if xs else None
