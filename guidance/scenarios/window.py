"""The demo's flight window, on any sampled track (a flight's recording or a plan's samples).

    flight_window(t, pos_ned, start, goal, limit_s) -> (i0, i1)   sample indices
    plan_window_s(traj, start, goal) -> float | None              the window of a plan, s

    departure  i0: the first sample farther than DEPART_M horizontally from ``start`` (None:
               never left)
    arrival    i1: the first sample from i0 on within ARRIVE_M (3-D) of ``goal``, at most
               ``limit_s`` after departure (None: not reached)

One definition for the demo's figures (service/demo/metrics.py) and the cover study's gate
(cover_runs.cage_checks): the issue's "time to goal" (issue 12) is this window, not a plan's
duration; a plan ends anywhere in its goal region and comes to rest slowly, so the two differ
by up to 0.85 s on the cage's open goal (docs/decisions.md, opengoal2).
"""

from __future__ import annotations

import numpy as np

DEPART_M = 0.1  # m, horizontal distance from the start that counts as departed
ARRIVE_M = 0.25  # m, 3-D distance to the goal that counts as arrived
PLAN_STEP_S = 0.05  # s, the spacing a plan is sampled at for its window


def flight_window(t, pos_ned, start, goal, limit_s: float = float("inf")):
    """(i0, i1) into the samples (t (K,), pos_ned (K, 3)); see the module docstring."""
    t, pos = np.asarray(t, float), np.asarray(pos_ned, float)
    horiz = np.linalg.norm(pos[:, :2] - np.asarray(start, float)[:2], axis=1)
    moved = np.flatnonzero(horiz > DEPART_M)
    if not len(moved):
        return None, None
    i0 = int(moved[0])
    near = np.flatnonzero(np.linalg.norm(pos[i0:] - np.asarray(goal, float), axis=1)
                          <= ARRIVE_M)
    i1 = i0 + int(near[0]) if len(near) else None
    if i1 is not None and t[i1] - t[i0] > limit_s:
        i1 = None
    return i0, i1


def plan_window_s(traj, start, goal) -> float | None:
    """The window (s) of a planned trajectory sampled every PLAN_STEP_S (None: it never
    departs or never comes within ARRIVE_M of ``goal``)."""
    t = traj.times(PLAN_STEP_S)
    i0, i1 = flight_window(t, traj.sample(t)[0], start, goal)
    return None if i0 is None or i1 is None else float(t[i1] - t[i0])
