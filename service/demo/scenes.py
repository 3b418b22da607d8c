"""The demo's four scenes (issue 12; thesis figures 4.3, 6.3/7.1, 7.2, 7.3).

    Scene(name, world, goal_name, time_limit_s, title, tactical_cover="wall")
    SCENES                      box_room, lwall_open, lwall_hidden, lwall_behind, in that order
                                (``--scene all``)
    EXTRA_SCENES                lwall_watched, lwall_open_side, suspected (issue 14: out of an
                                observer's sight), by name
    scene_named(name) -> Scene  SceneError names the choices
    flights(scene)              (("tactical", scene.tactical_cover), ("baseline", "none")):
                                each flight's name and --cover

Each scene is flown twice by the same stack: tactical (the cover terms on) and the baseline
(``--cover none``: both cover terms off). The vehicle is the SITL's F450 with its 0.35 m radius
in the guidance too; the box room is ``box_room_f450`` for that, and the hidden goal is flown in
``lwall_cage_hidden`` (the long leg to the net's ceiling: over the 1.5 m leg is the cheaper plan at
that radius); their descriptions say why. ``lwall_watched`` is flown with ``--cover sight``
against the world's sentry (the daemon takes the observers from the world file, the obstacles
over zenoh), and its figures add the exposure (service/demo/metrics.py).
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
    tactical_cover: str = "wall"  # the tactical flight's --cover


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

EXTRA_SCENES = (
    Scene("lwall_watched", "lwall_watched", "north_east", 40.0,
          "L-wall watched by a sentry: out of its sight (issue 14)", tactical_cover="sight"),
    Scene("lwall_open_side", "lwall_open_side", "beyond", 40.0,
          "L-wall, its open side watched: behind the wall, out of sight (issue 14)",
          tactical_cover="sight"),
    Scene("suspected", "suspected", "beyond", 40.0,
          "L-wall, a sentry suspected at three posts: the route that hedges (issue 14)",
          tactical_cover="sight"),
)

KINDS = ("tactical", "baseline")


def flights(scene: Scene) -> tuple[tuple[str, str], ...]:
    return (("tactical", scene.tactical_cover), ("baseline", "none"))


def scene_named(name: str) -> Scene:
    for s in SCENES + EXTRA_SCENES:
        if s.name == name:
            return s
    raise SceneError(f"--scene {name!r}: expected all or one of "
                     f"{', '.join(s.name for s in SCENES + EXTRA_SCENES)}")
