"""What the live view takes from the daemon's core on the loop: a few small copies, no encoding.

    snap = take_snapshot(core, now)     on the asyncio loop, after a tick (tens of microseconds)

Arrays the stack may reuse (the pose, the MPC's prediction) are copied; results the stack
replaces rather than mutates (``PlanResult``, ``RegionResult``, the obstacle map object) are
kept by reference and turned into messages by the worker (service/live/view.py). The worker
tells a new plan or corridor from the last one by identity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Snapshot:
    """now s (the daemon's clock); state, reason: the mission state; pose_t s, pos_ned m,
    q_wxyz (body FRD -> NED), vel_ned m/s (None before a pose); pred_ned (T, 3) the MPC's
    predicted positions x_1..x_T; setpoint_ned m, setpoint_yaw rad; plan, region: the stack's
    (None without); compute_s, late_s: this tick's compute time and start lateness; status: the
    stack's (None before the first guided tick); omap: the obstacle map, map_version its count."""

    now: float
    state: str
    reason: str
    pose_t: float | None
    pos_ned: np.ndarray | None
    q_wxyz: np.ndarray | None
    vel_ned: np.ndarray | None
    pred_ned: np.ndarray | None
    setpoint_ned: np.ndarray | None
    setpoint_yaw: float | None
    plan: object | None
    region: object | None
    compute_s: float | None
    late_s: float | None
    status: str | None
    goal_ned: np.ndarray | None
    omap: object
    map_version: int


def _last(fig) -> float | None:
    return fig.values[-1] if fig.values else None


def take_snapshot(core, now: float) -> Snapshot:
    pose = core.link.pose(now)
    out = core.output
    goal = core.mission.goal
    omap = core.stack.omap
    return Snapshot(
        now=float(now), state=core.state.value, reason=core.reason,
        pose_t=None if pose is None else float(pose.time),
        pos_ned=None if pose is None else np.array(pose.pos_ned, float),
        q_wxyz=None if pose is None else np.array(pose.q_wxyz, float),
        vel_ned=None if pose is None else np.array(pose.vel_ned, float),
        pred_ned=None if out is None else np.array(out.x_pred[:, 0:3], float),
        setpoint_ned=None if out is None else np.array(out.setpoint.pos_ned, float),
        setpoint_yaw=None if out is None else float(out.setpoint.yaw),
        plan=None if out is None else out.plan,
        region=None if out is None else out.region,
        compute_s=_last(core.figures["compute"]), late_s=_last(core.figures["late"]),
        status=None if out is None else out.status.value,
        goal_ned=None if goal is None else np.array(goal, float),
        omap=omap, map_version=int(omap.version),
    )  # fmt: skip
