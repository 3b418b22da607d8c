"""The demo's pictures, from the tlogs: one per scene (top and side views) and an overview.

    scene_picture(meta, scene_dir)            scene_dir/<scene>.png (service.draw.top_side)
    overview(metas_and_dirs, path)            the four scenes' top views side by side

Drawn: the world's boxes (a walled room's walls are the frame), the flown tactical path (blue)
and the baseline's (orange), start and goal, and the world's observers (purple). The global plan
is not drawn: the daemon's log records that a plan was made, not its path.
"""

from __future__ import annotations

from pathlib import Path

from common.world import load_world
from service.demo.metrics import Track
from service.draw import Marker, pyplot, top_side
from service.draw import Track as Drawn

COLOURS = {"tactical": "tab:blue", "baseline": "tab:orange"}


def _tracks(meta: dict, scene_dir: Path) -> list[Drawn]:
    out = []
    for kind, f in meta["flights"].items():
        m = f.get("metrics", {})
        label = kind + (f": cover {100 * m['cover_fraction']:.0f} %, mean "
                        f"{m['mean_obstacle_distance_m']:.2f} m" if m else "")
        if "exposure" in m:
            label += f", seen {m['exposure']['time_visible']:.1f} s"
        out.append(Drawn(Track.from_tlog(scene_dir / f["tlog"]).pos_ned,
                         COLOURS.get(kind, "k"), label))
    return out


def _markers(world, meta) -> list[Marker]:
    seen = [Marker(o.position, "tab:purple", "observer" if i == 0 else None)
            for i, o in enumerate(world.observers)]
    return [Marker(world.start, "k", "start"), Marker(meta["goal_ned"], "tab:red", "goal"),
            *seen]


def scene_picture(meta: dict, scene_dir: Path) -> Path:
    world = load_world(scene_dir / meta["world"])
    path = scene_dir / meta["picture"]
    top_side(world, _tracks(meta, scene_dir), _markers(world, meta), path, title=meta["title"])
    return path


def overview(scenes: list[tuple[dict, Path]], path: Path) -> Path:
    from matplotlib.patches import Rectangle

    plt = pyplot()
    fig, axes = plt.subplots(1, len(scenes), figsize=(4.2 * len(scenes), 4.6), squeeze=False)
    for ax, (meta, scene_dir) in zip(axes[0], scenes, strict=True):
        world = load_world(scene_dir / meta["world"])
        for box in world.obstacles:
            size = box.max - box.min
            ax.add_patch(Rectangle((box.min[1], box.min[0]), size[1], size[0], color="0.6"))
        for t in _tracks(meta, scene_dir):
            ax.plot(t.pos_ned[:, 1], t.pos_ned[:, 0], color=t.color, label=t.label)
        for m in _markers(world, meta):
            ax.plot(m.p_ned[1], m.p_ned[0], "o", color=m.color)
        lo, hi = world.bounds.min, world.bounds.max
        ax.set(xlim=(lo[1], hi[1]), ylim=(lo[0], hi[0]), xlabel="east (m)", ylabel="north (m)",
               title=meta["scene"])
        ax.set_aspect("equal")
        ax.legend(loc="upper right", fontsize=6)
    fig.suptitle("tacguide demo: the daemon flying the SITL, tactical (blue) and baseline "
                 "(orange), from the tlogs")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
