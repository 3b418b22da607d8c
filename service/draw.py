"""Pictures of flights and plans: matplotlib off-screen, and the top and side views of a world.

    pyplot()                       matplotlib.pyplot on the Agg backend (no display needed)
    Track(pos_ned, color, label)   one path (K, 3) NED m; dashed for a plan
    Marker(p_ned, color, label)    one point (3,) NED m
    top_side(world, tracks, markers, path, title=...)
                                   top view (east right, north up) and side view (north,
                                   height -z) of the world's boxes with the tracks, to a PNG
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from common.world import World


def pyplot():
    """``matplotlib.pyplot`` drawing off-screen (Agg), for files only."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


@dataclass(frozen=True)
class Track:
    pos_ned: np.ndarray  # (K, 3) m
    color: str
    label: str | None = None
    dashed: bool = False


@dataclass(frozen=True)
class Marker:
    p_ned: np.ndarray  # (3,) m
    color: str
    label: str | None = None


def top_side(world: World, tracks: Sequence[Track], markers: Sequence[Marker], path,
             *, title: str) -> None:
    """Draw the world's boxes, ``tracks`` and ``markers`` (top view) to the PNG ``path``."""
    from matplotlib.patches import Rectangle

    plt = pyplot()
    fig, (top, side) = plt.subplots(1, 2, figsize=(12, 5))
    lo, hi = world.bounds.min, world.bounds.max
    for box in world.obstacles:
        size = box.max - box.min
        top.add_patch(Rectangle((box.min[1], box.min[0]), size[1], size[0], color="0.6"))
        side.add_patch(Rectangle((box.min[0], -box.max[2]), size[0], size[2], color="0.6"))
    for t in tracks:
        p, style = np.atleast_2d(t.pos_ned), "--" if t.dashed else "-"
        top.plot(p[:, 1], p[:, 0], style, color=t.color, label=t.label)
        side.plot(p[:, 0], -p[:, 2], style, color=t.color)
    for m in markers:
        top.plot(m.p_ned[1], m.p_ned[0], "o", color=m.color, label=m.label)
    for ax in (top, side):
        ax.set_aspect("equal")
    top.set(xlim=(lo[1], hi[1]), ylim=(lo[0], hi[0]), xlabel="east y (m)", ylabel="north x (m)",
            title=title)
    side.set(xlim=(lo[0], hi[0]), ylim=(-hi[2], -lo[2]), xlabel="north x (m)",
             ylabel="height -z (m)", title="side view")
    side.legend(*top.get_legend_handles_labels(), loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
