"""Cover-weight study (issue 14; thesis ch. 8's orthogonal-array study) on generated scenes.

Scenes from guidance.scenarios.generator (L-walls with the route 1.3 m past a leg, rooms with
doors, clutter; two observers each), TRAINING seeds 0.. and HELD-OUT seeds 1000.. (disjoint).
On the training scenes: the previous defaults (fitted to the shipped scenes), the code's
current defaults, and the L27 array over rho_c, f_max, d_thr, rho_T' (cost_study LEVELS) plus
the Taguchi confirmation run; the weights are chosen there (widest margin on the targets,
guidance.scenarios.cover_study). On the held-out scenes: the references and the chosen weights
only, and the sight cost at three w_seen (exposure against time to goal). Then the shipped
L-wall cage's goals with the references and the chosen weights. Writes
benchmarks/results/cover_study.json and cover_study.png.

    python -m benchmarks.run cover-study [--quick] [--budget N] [--seeds N] [--train-seeds N]
        [--levels base|strong|held|held_strong]   (cover_study.LEVEL_SETS; results tagged)
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
KINDS = ("lwall", "room", "clutter")
TRAIN_SEED0, HELD_SEED0 = 0, 1000
W_SEENS = (3.0, 10.0, 30.0)
# The defaults before the studies (fitted to the shipped scenes, on the 3D distance)
PREVIOUS = dict(rho_t=10.0, rho_c=9.0, f_max=1.0, d_thr=2.0, k=1.0, sides_only=False)
RHO_T_SCALE = 1.4  # rho_t <= 14: see gate


def problems(seeds, say):
    from guidance.scenarios.cover_runs import make_problem
    from guidance.scenarios.generator import scene_set

    scenes = scene_set(KINDS, seeds, observers=2)
    say(f"  {len(scenes)} scenes, seeds {list(seeds)}")
    return [make_problem(s.world, s.start, s.goal, s.spec.kind.value) for s in scenes]


def sight_study(held, say, now):
    from guidance.planner import CoverMode, PlannerConfig, cover_cost
    from guidance.scenarios.cover_runs import evaluate
    from guidance.scenarios.cover_study import summarize

    costs = [cover_cost(CoverMode.SIGHT, w) for w in W_SEENS]
    res = []
    for n, prob in enumerate(held):
        say(f"  sight {n + 1}/{len(held)}: {prob.name}, w_seen {list(W_SEENS)}")
        res.append((prob, evaluate(prob, costs, PlannerConfig(), now)))
    return [(w, summarize(res, i)) for i, w in enumerate(W_SEENS)]


def shipped(cands, say) -> dict:
    """The L-wall cage's goals with each candidate (cover_study.cage_checks)."""
    from guidance.scenarios.cover_runs import cage_checks

    out = {}
    for c in cands:
        out[c.name] = chk = cage_checks(c.cost)
        for goal in ("open", "hidden", "behind"):
            f = chk[goal]
            if "time_ratio" not in f:
                say(f"  lwall_cage {goal:<6} {c.name:<9} {f['status']}")
                continue
            say(f"  lwall_cage {goal:<6} {c.name:<9} time x {f['time_ratio']:.2f}, cover "
                f"{f['cover_s']:.2f} s (shortest {f['base_cover_s']:.2f} s)"
                f"{', over the wall' if f['over_the_wall'] else ''}")
        say(f"  lwall_cage {c.name}: {'behaves' if chk['ok'] else 'does NOT behave'}")
    return out


def gate(cost) -> dict:
    """The shipped cage's behaviours (cover_runs.cage_checks); ``scale_kept`` (rho_t within
    RHO_T_SCALE of the previous) is reported, no longer required: it guarded the exposure
    weight's trade against rho_t, which cost.cover_cost now keeps apart from the wall weights'
    scale (SIGHT at SIGHT_RHO_T, BOTH's w_seen scaled by rho_t / SIGHT_RHO_T)."""
    from guidance.scenarios.cover_runs import cage_checks

    out = cage_checks(cost)
    out["scale_kept"] = bool(cost.rho_t <= RHO_T_SCALE * PREVIOUS["rho_t"])
    return out


def main(argv: list[str] | None = None) -> int:
    from guidance.planner import CoverCost, PlannerConfig
    from guidance.scenarios.cover_runs import run_study
    from guidance.scenarios.cover_study import FEASIBLE_SHARE, LEVEL_SETS, Candidate
    from service.commands.tune import draw_pareto, table

    ap = argparse.ArgumentParser(prog="bench_cover_study")
    ap.add_argument("--quick", action="store_true", help="L9, one seed per kind each side")
    ap.add_argument("--budget", type=int, default=None, help="weight sets (27: L27)")
    ap.add_argument("--seeds", type=int, default=None, help="seeds per kind, each side")
    ap.add_argument("--train-seeds", type=int, default=None,
                    help="training seeds per kind (default: --seeds); held-out keeps --seeds")
    ap.add_argument("--levels", choices=sorted(LEVEL_SETS), default="base",
                    help="the array's levels (cover_study.LEVELS / LEVELS_STRONG)")
    args = ap.parse_args(argv)
    budget = args.budget or (9 if args.quick else 27)
    n = args.seeds or (1 if args.quick else 4)
    t0 = time.perf_counter()

    def say(msg: str) -> None:
        print(f"[{time.perf_counter() - t0:6.1f} s] {msg}", flush=True)

    train_seeds = range(TRAIN_SEED0, TRAIN_SEED0 + (args.train_seeds or n))
    held_seeds = range(HELD_SEED0, HELD_SEED0 + n)
    assert not set(train_seeds) & set(held_seeds)
    say("cover study: training scenes")
    train = problems(train_seeds, say)
    say("held-out scenes")
    held = problems(held_seeds, say)
    refs = [Candidate("previous", CoverCost(**PREVIOUS))]
    if CoverCost() != refs[0].cost:
        refs.append(Candidate("default", CoverCost()))
    # the shortest path of every comparison: rho_c = 0 at the previous rho_t, whatever the
    # defaults (the previous runs' baseline; a larger rho_t makes it more aggressive)
    base_cfg = PlannerConfig(cost=CoverCost(**PREVIOUS))
    result = run_study(train, held, budget=budget, config=base_cfg, now=time.perf_counter,
                       progress=say,
                       references=refs, gate=gate, levels=LEVEL_SETS[args.levels], refine=True)
    say("sight cost on the held-out scenes")
    sight = sight_study(held, say, time.perf_counter)
    chosen = result.candidates[result.chosen]
    say("shipped scenes")
    ship = shipped(refs + [Candidate("chosen", chosen.cost)], say)

    print("training scenes (cage: the shipped L-wall goals open / hidden / behind that behave):")
    cage = ["".join("ohb"[j] if g[goal].get("behaves") else "-"
                    for j, goal in enumerate(("open", "hidden", "behind")))
            for g in result.gate]
    for line, tag in zip(table(result.candidates, result.train, result.chosen),
                         ["cage"] + cage + [""], strict=False):
        print(f"{line} {tag}")
    names = list(result.held_out)
    print("held-out scenes:")
    held_cands = [next(c for c in refs if c.name == k) if k != "chosen" else
                  Candidate("chosen", chosen.cost) for k in names]
    for line in table(held_cands, [result.held_out[k] for k in names]):
        print(line)
    print("sight cost (rho_c = 0) on the held-out scenes:")
    for w, s in sight:
        print(f"  w_seen {w:>4g}: exposure x {s.median_exposure_ratio:.2f}, "
              f"time x {s.median_time_ratio:.2f} (median), max {s.max_time_ratio:.2f}")
    c = chosen.cost
    h = result.held_out["chosen"]
    print(f"chosen {chosen.name}: rho_c {c.rho_c:g}, f_max {c.f_max:g}, d_thr {c.d_thr:g}, "
          f"rho_t {c.rho_t:g}; held-out: cover x {h.median_cover_ratio:.2f} (target >= 2), "
          f"route share >= {h.lwall_min_fraction:.2f} (>= 0.3), route time x <= "
          f"{h.lwall_max_time_ratio:.2f} (<= 1.3): {'met' if h.meets() else 'NOT met'}")
    for k, s in result.held_out.items():
        print(f"held-out {k}: cover x {s.median_cover_ratio:.2f} over all, "
              f"{s.median_cover_ratio_feasible:.2f} over the {s.n_feasible} scenes where the "
              f"shortest path's share within 1 m is <= {FEASIBLE_SHARE:.2f}; within 1 m of "
              f"a wall's side: {s.median_side_ratio:.2f}")

    RESULTS.mkdir(exist_ok=True)
    out = {"budget": budget, "train_seeds": list(train_seeds), "held_seeds": list(held_seeds),
           "kinds": list(KINDS), **result.to_dict(),
           "sight": [{"w_seen": w, **s.to_dict()} for w, s in sight], "shipped": ship,
           "elapsed_s": time.perf_counter() - t0}
    tag = ("" if args.levels == "base" else f"_{args.levels}") + (
        f"_train{args.train_seeds}" if args.train_seeds else "")
    out["levels"] = args.levels
    (RESULTS / f"cover_study{tag}.json").write_text(json.dumps(out, indent=1, default=_json))
    draw_pareto(result.candidates, result.train, result.chosen, RESULTS / f"cover_study{tag}.png",
                "cover-weight study: training (array), held-out (diamonds)",
                held=result.held_out, sight=sight)
    say(f"wrote {RESULTS / f'cover_study{tag}.json'} and cover_study{tag}.png")
    return 0


def _json(x):
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    return str(x)


if __name__ == "__main__":
    import sys

    sys.exit(main())
