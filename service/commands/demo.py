"""``tacguide demo``: the thesis scenes flown by the deployed system, judged from its recordings.

    tacguide demo [--scene NAME|all] [--out DIR] [--no-baseline] [--jobs N]
    tacguide demo --plant model [--out DIR] [--controller fast|clarabel|osqp]

For each scene (service/demo/scenes.py) the SITL and the daemon fly as separate processes over
loopback UDP, tactical and baseline (``--cover none``); each flight's figures are recomputed from
its tlog and logs into DIR/<scene>/metrics.json with a picture; a summary table at the end.
Exit status 1 when a flight did not reach its goal or collided. ``--plant model`` is the former
demo: the box room on the linear model in one process, three ways (service/demo/model_box.py).
"""

from __future__ import annotations

import sys
from pathlib import Path


def register(sub) -> None:
    p = sub.add_parser(
        "demo", help="fly the thesis scenes: SITL + daemon processes, judged from the tlogs",
        description="Fly the box room and the three L-wall scenes with `tacguide sitl` and "
        "`tacguide run` as separate processes over loopback UDP, tactical and baseline; write "
        "DIR/<scene>/metrics.json, the tlogs, the logs and a picture per scene.")
    p.add_argument("--scene", default="all", metavar="NAME|all",
                   help="box_room, lwall_open, lwall_hidden, lwall_behind or all (default: "
                   "those four); lwall_watched, lwall_open_side: out of an observer's sight "
                   "(issue 14)")
    p.add_argument("--out", default="out", metavar="DIR", help="output directory (default: out)")
    p.add_argument("--no-baseline", action="store_true", help="fly the tactical flights only")
    p.add_argument("--jobs", type=int, default=2, metavar="N",
                   help="flights side by side (default 2: one per core on a 2-core machine)")
    p.add_argument("--plant", default="sitl", choices=["sitl", "model"],
                   help="sitl (default): the processes; model: the box room on the linear model")
    p.add_argument("--controller", default="fast", choices=["fast", "clarabel", "osqp"],
                   help="with --plant model: the MPC solver closing the loop (default: fast)")
    p.set_defaults(func=_run)


def _run(args) -> int:
    from service.demo.runner import run_demo, summary_table
    from service.demo.scenes import SCENES, SceneError, scene_named
    from service.errors import fail

    try:
        scenes = list(SCENES) if args.scene == "all" else [scene_named(args.scene)]
    except SceneError as exc:
        return fail(str(exc))
    if args.jobs < 1:
        return fail(f"--jobs {args.jobs}: expected at least 1")
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        print(f"tacguide demo: cannot create --out {str(out)!r}: {exc.strerror}", file=sys.stderr)
        return 2
    if args.plant == "model":
        from service.demo.model_box import run_model

        return run_model(args)
    results = run_demo(scenes, out, baseline=not args.no_baseline, jobs=args.jobs)
    print(summary_table(results))
    for meta, d in results:
        print(f"{d / 'metrics.json'}" + ("" if "error" in meta else f"  {d / meta['picture']}"))
    if (out / "demo_overview.png").exists():
        print(f"overview: {out / 'demo_overview.png'}")
    ok = all("error" not in m and all(f["metrics"]["reached"] and not f["metrics"]["collisions"]
                                      for f in m["flights"].values()) for m, _ in results)
    return 0 if ok else 1
