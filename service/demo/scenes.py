"""The demo's four scenes (issue 12; thesis figures 4.3, 6.3/7.1, 7.2, 7.3).

    Scene(name, world, goal_name, time_limit_s, title)
    SCENES                      box_room, lwall_open, lwall_hidden, lwall_behind, in that order
    scene_named(name) -> Scene  SceneError names the choices
    FLIGHTS                     ("tactical", "wall"), ("baseline", "none"): name, --cover

Each scene is flown twice by the same stack: tactical (the cover terms on) and the baseline
(``--cover none``: both cover terms off). The vehicle is the SITL's F450 with its 0.35 m radius
in the guidance too; the box room is ``box_room_f450`` for that, and the hidden goal is flown in
``lwall_cage_hidden`` (the long leg to the net's ceiling: over the 1.5 m leg is the cheaper plan at
that radius); their descriptions say why.
"""

from __future__ import annotations

from dataclasses import dataclass

REPO_WORLDS = "common/worlds"


class SceneError(ValueError):
    pass


@dataclass(frozen=True)
class Scene:
    name: str
    world: str  # a shipped world's name
    goal_name: str
    time_limit_s: float  # departure to arrival, or not reached
    title: str


SCENES = (
    Scene("box_room", "box_room_f450", "corner", 30.0,
          "Box room corner to corner, capped cover cost (thesis fig. 4.3)"),
    Scene("lwall_open", "lwall_cage", "open", 30.0,
          "L-wall, open goal: along the wall (fig. 6.3, 7.1)"),
    Scene("lwall_hidden", "lwall_cage_hidden", "hidden", 40.0,
          "L-wall, hidden goal: round the wall (fig. 7.2)"),
    Scene("lwall_behind", "lwall_cage", "behind", 40.0,
          "L-wall, behind goal: over the wall (fig. 7.3)"),
)

FLIGHTS = (("tactical", "wall"), ("baseline", "none"))


def scene_named(name: str) -> Scene:
    for s in SCENES:
        if s.name == name:
            return s
    raise SceneError(f"--scene {name!r}: expected all or one of "
                     f"{', '.join(s.name for s in SCENES)}")
