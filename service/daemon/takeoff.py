"""Arming and the climb: the daemon's ARMING and TAKING_OFF states (DaemonCore delegates).

    t = Takeoff()
    t.arming(core, now)                        COMPONENT_ARM_DISARM until armed, then the climb
    t.taking_off(core, pose, fresh, now)       MIS_TAKEOFF_ALT until echoed, NAV_TAKEOFF, climb

``mission.takeoff = command``: MIS_TAKEOFF_ALT is set first and NAV_TAKEOFF sent only once the
vehicle echoed it (a lost PARAM_SET would be a climb to the default height). A command or a
PARAM_SET that goes unanswered is a lossy link, not a refusal: it is asked again, ROUNDS times
(each round is the link's own tries), then the daemon goes to FAILSAFE with the reason, as it
does at once for a refusal or a climb that misses its deadline. ``offboard``: armed, the climb
is flown under guidance (STREAMING).
"""

from __future__ import annotations

import math

import numpy as np
from pymavlink.dialects.v20 import common as M

from service.companion.link import Command, CommandState
from service.daemon.states import State

ROUNDS = 3  # rounds of MIS_TAKEOFF_ALT and NAV_TAKEOFF (both idempotent) that may go unanswered
TOLERANCE = 0.15  # m, and m/s: the climb is over


class Takeoff:
    def __init__(self) -> None:
        self.cmd: Command | None = None  # the arm command, then NAV_TAKEOFF
        self.param: Command | None = None  # MIS_TAKEOFF_ALT in flight, before NAV_TAKEOFF
        self.z: float | None = None  # NED m: the climb's height
        self.deadline = math.inf
        self.rounds = 0
        self.retry_at = -math.inf  # the next arm request after a refusal

    def arming(self, core, now: float) -> None:
        c = self.cmd
        if c is None or (c.done and c.state is not CommandState.ACCEPTED and now >= self.retry_at):
            self.cmd = core.link.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, now=now)
            return
        if c.state is CommandState.ACCEPTED or core.link.offboard.armed:
            self.cmd = None
            goal = core.mission.goal
            pose = core.link.pose(now)
            self.z = float(goal[2]) if goal is not None else float(pose.pos_ned[2]) - 1.0
            if core.cfg.mission.takeoff == "command":
                alt = max(float(pose.pos_ned[2]) - self.z, 0.5)
                self.param = core.link.set_param(b"MIS_TAKEOFF_ALT", alt, now)
                self.deadline = now + core.cfg.mission.takeoff_timeout_s
                core._to(State.TAKING_OFF, now, f"armed; MIS_TAKEOFF_ALT {alt:.2f} m")
            else:
                core._to(State.STREAMING, now, "armed; climbing under guidance")
        elif c.done and now >= self.retry_at:
            why = f"arming {c.state.value} (result {c.result})"
            if core.link.texts:
                why += f": {core.link.texts[-1]}"
            core._event(now, "refused", reason=why)
            self.retry_at = now + 1.0

    def taking_off(self, core, pose, fresh: bool, now: float) -> None:
        p = self.param
        if p is not None:
            if p.state is CommandState.PENDING:
                return
            self.param = self._ask_again(core, p, "MIS_TAKEOFF_ALT", lambda: core.link.set_param(
                b"MIS_TAKEOFF_ALT", p.params[0], now), now)
            if self.param is not None:
                return
            if p.state is not CommandState.ACCEPTED:
                core._to(State.FAILSAFE, now, f"MIS_TAKEOFF_ALT {p.state.value}")
                return
            self.cmd = self._nav_takeoff(core, now)
            core._to(State.TAKING_OFF, now, f"MIS_TAKEOFF_ALT {p.params[0]:.2f} m echoed; "
                     "NAV_TAKEOFF")
        c = self.cmd
        if c is not None and c.state in (CommandState.REFUSED, CommandState.NO_ANSWER):
            again = self._ask_again(core, c, "NAV_TAKEOFF", lambda: self._nav_takeoff(core, now),
                                    now)
            if again is not None:
                self.cmd = again
                return
            core._to(State.FAILSAFE, now, f"NAV_TAKEOFF {c.state.value} (result {c.result})")
            return
        if fresh and abs(pose.pos_ned[2] - self.z) < TOLERANCE and \
                np.linalg.norm(pose.vel_ned) < TOLERANCE:  # fmt: skip
            core._to(State.STREAMING, now, "takeoff height reached")
        elif now > self.deadline:
            core._to(State.FAILSAFE, now, f"takeoff did not reach {self.z:.2f} m NED within "
                     f"{core.cfg.mission.takeoff_timeout_s:g} s")

    @staticmethod
    def _nav_takeoff(core, now: float) -> Command:
        # p7 NaN: PX4 climbs MIS_TAKEOFF_ALT above home (p7 would be AMSL)
        return core.link.command(M.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 7), now=now)

    def _ask_again(self, core, c: Command, what: str, resend, now: float) -> Command | None:
        """``resend()`` for a command the link gave up on unanswered, within ROUNDS; None
        for an answer (accepted or refused) or when the rounds are spent."""
        if c.state is not CommandState.NO_ANSWER or self.rounds >= ROUNDS:
            return None
        self.rounds += 1
        core._event(now, "retry", what=what, round=f"{self.rounds}/{ROUNDS}")
        return resend()
