"""Threat flights (issue 14): the observer scenes flown on the SITL through the daemon's core.

Per scene (world / goal), side by side: the shortest path (no cover: the baseline planner,
w_obs 0), wall cover (the thesis's proximity cost) and sight cover at several planner weights
w_seen (and the MPC's exposure weight w_exposure off, or at 50 against the default 200),
each flown by ``service.sitl_flight.fly_sitl`` (DaemonCore on the simulator's clock, the
world's observers). Exposure of the flown track up to arrival (the whole flight if it never
arrives), from the exact visibility fields (guidance.visibility.trajectory_exposure,
DetectionModel defaults):

    seen_s        seconds in sight of at least one observer     frac  of the flight time
    E_seen_s      expected seconds in sight over a suspected observer's draw (= seen_s without)
    Lambda        expected integrated detection rate (what the planner prices)
    P             probability of detection: 1 - exp(-Lambda), or a suspected observer's mixture
    longest_s     longest continuous exposure                    over  time to goal / shortest - 1

A world with a suspected observer (common/world.py: candidates sharing a group) adds, per
candidate, a flight planned as if the sentry stood there for certain ("sight if only X": that
candidate alone, weight 1), measured against the whole mixture: the hedge's value.

Writes benchmarks/results/threat_flights.json, threat_flights_<scene>.png (top view: boxes,
observers, the flown paths) and threat_flights_pareto.png (seconds seen against time to goal).

    python -m benchmarks.run threat-flights    (--quick: two scenes; --scene NAME: one, its rows
                                                replacing its old ones in the results file)
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
SCENES = (("lwall_open_side", "beyond"), ("lwall_watched", "north_east"), ("crossfire", "east"),
          ("doorway", "inner"), ("clutter_room", "far_end"), ("suspected", "beyond"))  # fmt: skip
QUICK = ("lwall_open_side", "crossfire")
MAX_TIME = 30.0  # s of simulated time from the goal being set


@dataclass(frozen=True)
class Mode:
    """One way to fly: ``cover`` (none / wall / sight), the planner's w_seen (None: the
    default W_SEEN) and the MPC's w_exposure (None: the settings' default); ``only``: hide from
    that one observer (by name) as if it were certain, not from the world's observers."""

    label: str
    cover: str
    w_seen: float | None = None
    w_exposure: float | None = None
    only: str | None = None

    def observers(self, world) -> tuple:
        """Whom the daemon hides from in this flight."""
        if self.only is None:
            return world.observers
        (o,) = (o for o in world.observers if o.name == self.only)
        return (replace(o, weight=1.0, group=None),)

    def settings(self):
        from guidance.planner import CoverMode
        from guidance.stack import StackSettings

        s = StackSettings(cover=CoverMode(self.cover))
        if self.cover == "none":
            return replace(s, w_obs=0.0, planner=s.planner.baseline())
        if self.w_seen is not None:
            cost = replace(s.planner.cost, w_seen=self.w_seen)
            s = replace(s, planner=replace(s.planner, cost=cost))
        if self.w_exposure is not None:
            s = replace(s, w_exposure=self.w_exposure)
        return s


MODES = (
    Mode("shortest", "none"),
    Mode("wall", "wall"),
    Mode("sight w10", "sight", w_seen=10.0),
    Mode("sight w30", "sight", w_seen=30.0),
    Mode("sight w100", "sight", w_seen=100.0),
    Mode("sight w30 no MPC pull", "sight", w_seen=30.0, w_exposure=0.0),
    Mode("sight w10 MPC pull 50", "sight", w_seen=10.0, w_exposure=50.0),
)


def scene_modes(world) -> tuple[Mode, ...]:
    """MODES, and with a suspected observer one "sight if only X" flight per candidate."""
    single = tuple(Mode(f"sight if only {o.name}", "sight", only=o.name)
                   for o in world.observers if o.group is not None)
    return MODES + single


def until_arrival(f) -> int:
    """Samples of flight ``f`` up to its arrival (all of them if it never arrived)."""
    if f.time_to_goal is None:
        return len(f.time_s)
    return int(np.searchsorted(f.time_s, f.time_to_goal, side="right"))


def fly_scene(world_name: str, goal: str, modes=None, progress=print) -> list[dict]:
    """Fly every mode on one scene; rows of metrics plus the flown track (north, east)."""
    from common.world import load_world
    from guidance.obstacle_map import ObstacleMap
    from guidance.visibility import DetectionModel, Visibility
    from guidance.visibility.exposure import trajectory_exposure
    from service.sitl_flight import fly_sitl

    world = load_world(world_name)
    omap = ObstacleMap.from_world(world, resolution=0.1, vehicle_radius=0.35)
    vis, model = Visibility.of(omap, world.observers), DetectionModel()
    rows, reference = [], None
    for mode in scene_modes(world) if modes is None else modes:
        t0 = time.perf_counter()
        f = fly_sitl(world, goal, mode.settings(), observers=mode.observers(world),
                     max_time=MAX_TIME)  # fmt: skip
        n = until_arrival(f)
        t, p = f.time_s[:n], f.pos_ned[:n]
        if reference is None and f.reached:
            reference = (t, p)  # the first mode, the shortest path, is the reference
        e = trajectory_exposure(vis, model, t, p, reference=reference)
        row = {
            "scene": world_name, "goal": goal, "mode": mode.label, "cover": mode.cover,
            "w_seen": mode.w_seen, "w_exposure": mode.w_exposure, "reached": f.reached,
            "time_to_goal_s": f.time_to_goal, "collisions": f.collisions,
            "min_clearance_m": f.min_clearance, "seen_s": e.time_visible,
            "expected_seen_s": e.expected_seen,
            "fraction_time_seen": e.fraction_time, "fraction_length_seen": e.fraction_length,
            "integrated_rate": e.integrated_rate, "p_detect": e.p_detect,
            "longest_exposure_s": e.longest_exposure, "time_overhead": e.time_overhead,
            "length_overhead": e.length_overhead, "statuses": f.statuses,
            "track_ne": np.round(f.pos_ned[:, :2], 3).tolist(),
        }  # fmt: skip
        rows.append(row)
        progress(f"  {world_name:15s} {mode.label:22s} {_arrival(row):>9s}  seen "
                 f"{_seen(row)} ({100 * row['fraction_time_seen']:3.0f} %)  Lambda "
                 f"{row['integrated_rate']:6.3f}  P {row['p_detect']:.2f}  longest "
                 f"{row['longest_exposure_s']:4.2f} s  collisions {row['collisions']}  "
                 f"[{time.perf_counter() - t0:.1f} s]")  # fmt: skip
    return rows


def _arrival(r) -> str:
    return f"{r['time_to_goal_s']:.1f} s" if r["reached"] else "not reached"


def _seen(r) -> str:
    """Seconds seen, and the expectation over a suspected observer's draw where it differs."""
    e = r.get("expected_seen_s", r["seen_s"])
    return f"{r['seen_s']:.2f} s" + ("" if abs(e - r["seen_s"]) < 5e-3 else f" (E {e:.2f} s)")


def table(rows) -> str:
    """The markdown table of every flight (no tracks)."""
    head = ("| scene | mode | reached | time to goal | overhead | collisions | min clearance | "
            "seen | seen % time | Lambda | P(detect) | longest |")  # fmt: skip
    out = [head, "|" + " --- |" * 12]
    for r in rows:
        over = "" if r["time_overhead"] is None else f"{100 * r['time_overhead']:+.0f} %"
        t = f"{r['time_to_goal_s']:.1f} s" if r["reached"] else "never"
        out.append(f"| {r['scene']} | {r['mode']} | {'yes' if r['reached'] else 'no'} | {t} | "
                   f"{over} | {r['collisions']} | {r['min_clearance_m']:.2f} m | "
                   f"{_seen(r)} | {100 * r['fraction_time_seen']:.0f} % | "
                   f"{r['integrated_rate']:.3f} | {r['p_detect']:.3f} | "
                   f"{r['longest_exposure_s']:.2f} s |")  # fmt: skip
    return "\n".join(out)


def results_json(rows) -> str:
    """The results file: one line per flight (its track makes a row long)."""
    body = ",\n".join(json.dumps(r) for r in rows)
    return (f'{{"max_time_s": {MAX_TIME}, "exposure": "up to arrival", "rows": [\n{body}\n]}}\n')


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="bench_threat_flights")
    ap.add_argument("--quick", action="store_true", help=f"two scenes only: {', '.join(QUICK)}")
    ap.add_argument("--scene", choices=[s[0] for s in SCENES],
                    help="fly this scene only; its rows replace its old ones in the results")
    args = ap.parse_args(argv or [])
    scenes = [s for s in SCENES if (not args.quick or s[0] in QUICK)
              and args.scene in (None, s[0])]  # fmt: skip
    print(f"threat flights: {len(scenes)} scenes x {len(MODES)}+ modes on the SITL through the "
          "daemon's core (the first flight compiles or loads the kernels)", flush=True)
    rows = []
    for world_name, goal in scenes:
        rows += fly_scene(world_name, goal, progress=lambda s: print(s, flush=True))
    RESULTS.mkdir(parents=True, exist_ok=True)
    out, kept = RESULTS / "threat_flights.json", []
    if args.scene is not None and out.exists():
        kept = [r for r in json.loads(out.read_text())["rows"] if r["scene"] != args.scene]
    out.write_text(results_json(kept + rows))
    for world_name, goal in scenes:
        _draw_scene(world_name, goal, [r for r in rows if r["scene"] == world_name],
                    RESULTS / f"threat_flights_{world_name}.png")  # fmt: skip
    flown = {r["scene"] for r in kept + rows}
    _draw_pareto([s for s in SCENES if s[0] in flown], kept + rows,
                 RESULTS / "threat_flights_pareto.png")  # fmt: skip
    print(table(rows), flush=True)
    bad = [r for r in rows if not r["reached"] or r["collisions"]]
    print(f"threat flights: {len(rows) - len(bad)}/{len(rows)} reached with no collision",
          flush=True)  # fmt: skip
    return 0


def _draw_scene(world_name, goal, rows, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Rectangle, Wedge

    from common.world import load_world

    world = load_world(world_name)
    fig, ax = plt.subplots(figsize=(5.5, 9))
    for b in world.obstacles:  # east on x, north on y: a map seen from above
        ax.add_patch(Rectangle((b.min[1], b.min[0]), b.max[1] - b.min[1], b.max[0] - b.min[0],
                               color="0.55", alpha=0.5 + 0.4 * min(1.0, -b.min[2] / 3.0)))
    for o in world.observers:
        ax.plot(o.position[1], o.position[0], "r*", ms=14 if o.group is None else 8 + 12 * o.weight)
        label = o.name if o.group is None else f"{o.name} (p {o.weight:g})"
        ax.annotate(label, (o.position[1], o.position[0]), color="r", fontsize=8,
                    xytext=(4, 4), textcoords="offset points")  # fmt: skip
        if o.fov_direction is not None:
            mid = np.degrees(np.arctan2(o.fov_direction[0], o.fov_direction[1]))
            half = np.degrees(o.fov_half_angle)
            ax.add_patch(Wedge((o.position[1], o.position[0]), o.range or 4.0, mid - half,
                               mid + half, color="r", alpha=0.12))  # fmt: skip
        elif o.range is not None:
            ax.add_patch(Circle((o.position[1], o.position[0]), o.range, color="r", alpha=0.12))
    for r in rows:
        ne = np.array(r["track_ne"])
        ax.plot(ne[:, 1], ne[:, 0], lw=1.6 if r["cover"] == "sight" else 2.2,
                ls="--" if r["cover"] == "none" else "-",
                label=f"{r['mode']}: {_arrival(r)}, seen {_seen(r)}, P {r['p_detect']:.2f}")
    start, g = world.start, world.goal(goal)
    ax.plot(start[1], start[0], "ko")
    ax.plot(g[1], g[0], "kx", ms=10, mew=2)
    lo, hi = world.bounds.min, world.bounds.max
    ax.set_xlim(lo[1], hi[1])
    ax.set_ylim(lo[0], hi[0])
    ax.set_aspect("equal")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_title(f"{world_name} to {goal}: SITL through the daemon's core", fontsize=9)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.07), ncol=1)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _draw_pareto(scenes, rows, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = min(3, len(scenes))
    rows_n = -(-len(scenes) // cols)
    fig, axes = plt.subplots(rows_n, cols, figsize=(4.6 * cols, 4 * rows_n), squeeze=False)
    for ax in axes.flat[len(scenes):]:
        ax.axis("off")
    for ax, (world_name, goal) in zip(axes.flat, scenes, strict=False):
        rs = [r for r in rows if r["scene"] == world_name and r["reached"]]
        for r in rs:
            marker = {"none": "s", "wall": "^"}.get(r["cover"], "o")
            y = r.get("expected_seen_s", r["seen_s"])
            ax.plot(r["time_to_goal_s"], y, marker, ms=8, label=r["mode"])
            ax.annotate(r["mode"], (r["time_to_goal_s"], y), fontsize=7,
                        xytext=(4, 2), textcoords="offset points")  # fmt: skip
        ax.set_ylim(bottom=0.0)
        ax.set_xlabel("time to goal (s)")
        ax.set_ylabel("seconds in sight up to arrival (expected)")
        ax.set_title(f"{world_name} / {goal}", fontsize=9)
        ax.grid(alpha=0.3)
    fig.suptitle("Exposure against time to goal (SITL through the daemon's core)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


if __name__ == "__main__":
    import sys

    sys.exit(main(sys.argv[1:]))
