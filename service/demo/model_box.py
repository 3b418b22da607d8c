"""``tacguide demo --plant model``: the box-room scenario of thesis section 4.3 on the linear
model in one process, three ways (plain goal tracking, obstacle attraction, attraction with the
capped goal pull), with a picture: DIR/box_scenario.json and DIR/box_scenario.png. ``make
pictures`` draws the README's docs/box_scenario.png with it.
"""

from __future__ import annotations

import json
from pathlib import Path


def run_model(args) -> int:
    """The box room on the linear model, three ways (the demo before the processes)."""
    from guidance.scenarios.box import BoxScenarioConfig, Controller, run_box_scenario

    out = Path(args.out)
    config = BoxScenarioConfig(controller=Controller(args.controller))
    result = run_box_scenario(config, progress=lambda line: print(line, flush=True))
    json_path, png_path = out / "box_scenario.json", out / "box_scenario.png"
    json_path.write_text(json.dumps(result.to_json(), indent=1))
    plot_box_scenario(result, png_path)
    print(f"wrote {json_path} and {png_path}")
    print("mean distance to the nearest wall (m):")
    for behaviour, run in result.runs.items():
        reached = "reached" if run.reached else "NOT reached"
        print(f"  {behaviour.value:8s} {run.mean_wall_distance:.3f}   (goal {reached}"
              + (f" at {run.time_to_goal:.2f} s)" if run.reached else ")"))
    return 0 if all(r.reached and not r.left_room for r in result.runs.values()) else 1


LABELS = {"goal": "(a) goal tracking", "attract": "(b) obstacle attraction",
          "capped": "(c) attraction + capped goal"}


def plot_box_scenario(result, path: Path) -> None:
    """Top view (north up, east right) of the room, its hard margin and the three paths."""
    from matplotlib.patches import Rectangle

    from service.draw import pyplot

    plt = pyplot()

    lo, hi = result.world.bounds.min, result.world.bounds.max
    margin = result.config.hard_margin
    fig, ax = plt.subplots(figsize=(6, 6))
    ax.add_patch(Rectangle((lo[1], lo[0]), hi[1] - lo[1], hi[0] - lo[0], fill=False, lw=3,
                           color="0.2", label="walls"))
    ax.add_patch(Rectangle((lo[1] + margin, lo[0] + margin), hi[1] - lo[1] - 2 * margin,
                           hi[0] - lo[0] - 2 * margin, fill=False, ls="--", color="0.6",
                           label=f"hard limit ({margin:.2f} m)"))
    for behaviour, run in result.runs.items():
        name = LABELS.get(behaviour.value, behaviour.value)
        label = f"{name}: mean {run.mean_wall_distance:.2f} m"
        ax.plot(run.pos_ned[:, 1], run.pos_ned[:, 0], lw=2, label=label)
    ax.plot(result.start_ned[1], result.start_ned[0], "ko", label="start")
    ax.plot(result.goal_ned[1], result.goal_ned[0], "k*", ms=14, label="goal")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_aspect("equal")
    ax.set_title(f"Box room (thesis 4.3), {result.config.controller.value} MPC")
    ax.legend(loc="center", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
