"""The daemon's named states (service/daemon/core.py documents each and its transitions)."""

from __future__ import annotations

from enum import Enum


class State(Enum):
    WAITING_FOR_LINK = "waiting_for_link"
    WAITING_FOR_POSE = "waiting_for_pose"
    ARMING = "arming"
    TAKING_OFF = "taking_off"
    STREAMING = "streaming"
    OFFBOARD = "offboard"
    FLYING = "flying"
    HOLDING = "holding"
    LANDING = "landing"
    DONE = "done"
    FAILSAFE = "failsafe"


STREAMS = (State.STREAMING, State.OFFBOARD, State.FLYING, State.HOLDING)
