"""The companion computer's side of PX4 OFFBOARD, sans-I/O (shared/reference/px4-mavlink.md).

    session = OffboardSession(codec.mav)
    session.receive(msg, now)              every message from the vehicle (pymavlink objects)
    session.streamed(now)                  after each setpoint sent, of any kind (counts the stream)
    session.poll(now) -> [msg]             HEARTBEAT at 1 Hz, the OFFBOARD request and its resends
    session.next_timer() -> float          when poll next has something to do
    session.phase, session.events

The rules it keeps: stream setpoints before asking for OFFBOARD (``min_stream`` of them), ask
with DO_SET_MODE (base_mode 1, main mode 6), resend an unanswered request every ``retry_s``,
``tries`` times in all, and believe OFFBOARD only when the vehicle's heartbeat shows it in
custom_mode (an ack alone is not enough). Once active, a heartbeat in another mode means the
pilot or a failsafe took the vehicle: the session says so (LEFT) and does not ask again by
itself (``request_again`` re-arms it: taking control back is the operator's decision). A
vehicle silent for ``heartbeat_timeout`` s is LOST; when it is heard again it is ACTIVE if
still in OFFBOARD, else LEFT (once active, the session never asks again by itself). Every
change is an ``OffboardEvent`` with a reason; nothing here raises for what the vehicle does.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

from pymavlink.dialects.v20 import common as M

from protocol.px4_modes import FlightMode, MainMode, flight_mode_from_custom


class OffboardPhase(Enum):
    NO_VEHICLE = "no_vehicle"  # no heartbeat from the target yet
    STREAMING = "streaming"  # heartbeat seen; setpoints flowing, not yet asked
    REQUESTING = "requesting"  # DO_SET_MODE sent; waiting for the ack and the heartbeat
    ACTIVE = "active"  # the heartbeat shows OFFBOARD
    REFUSED = "refused"  # the vehicle refused, or never answered, the request
    LEFT = "left"  # was active; the heartbeat now shows another mode (pilot, failsafe)
    LOST = "lost"  # no heartbeat for heartbeat_timeout


@dataclass(frozen=True)
class OffboardEvent:
    time: float
    phase: OffboardPhase
    reason: str


@dataclass
class OffboardSession:
    mav: object  # pymavlink MAVLink (the companion's codec): encodes what poll/setpoint return
    target: tuple[int, int] = (1, 1)
    request_offboard: bool = True
    min_stream: int = 2
    retry_s: float = 0.5
    tries: int = 4
    heartbeat_timeout: float = 3.0
    confirm_s: float = 5.0  # after the ack, how long a heartbeat may take to show OFFBOARD
    heartbeat_type: int = M.MAV_TYPE_ONBOARD_CONTROLLER

    phase: OffboardPhase = OffboardPhase.NO_VEHICLE
    mode: FlightMode | None = None
    armed: bool = False
    events: list[OffboardEvent] = field(default_factory=list)
    texts: list[str] = field(default_factory=list)  # the vehicle's STATUSTEXTs, newest last
    _streamed: int = 0
    _last_heartbeat: float = float("-inf")
    _sent_heartbeat: float = float("-inf")
    _request_at: float = float("-inf")
    _requests: int = 0
    _acked_at: float | None = None
    _was_active: bool = False

    def _to(self, phase: OffboardPhase, now: float, reason: str) -> None:
        if phase is OffboardPhase.ACTIVE:
            self._was_active = True
        if phase is not self.phase:
            self.phase = phase
            self.events.append(OffboardEvent(now, phase, reason))

    # ---------------------------------------------------------------- vehicle -> us
    def receive(self, msg, now: float) -> None:
        if (msg.get_srcSystem(), msg.get_srcComponent()) != self.target:
            return
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            self._heartbeat(msg, now)
        elif kind == "COMMAND_ACK" and msg.command == M.MAV_CMD_DO_SET_MODE:
            if self.phase is OffboardPhase.REQUESTING:
                if msg.result == M.MAV_RESULT_ACCEPTED:
                    if self._acked_at is None:
                        self._acked_at = now
                elif msg.result != M.MAV_RESULT_IN_PROGRESS:
                    last = f": {self.texts[-1]}" if self.texts else ""
                    why = f"DO_SET_MODE OFFBOARD refused (result {msg.result}){last}"
                    self._to(OffboardPhase.REFUSED, now, why)
        elif kind == "STATUSTEXT":
            self.texts = (self.texts + [str(msg.text)])[-20:]

    def _heartbeat(self, msg, now: float) -> None:
        self._last_heartbeat = now
        self.mode = flight_mode_from_custom(msg.custom_mode)
        self.armed = bool(msg.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
        offboard = (msg.custom_mode >> 16) & 0xFF == MainMode.OFFBOARD
        if self.phase in (OffboardPhase.NO_VEHICLE, OffboardPhase.LOST):
            if offboard:
                self._to(OffboardPhase.ACTIVE, now, "the vehicle is in OFFBOARD")
            elif self._was_active:  # back after a lost link, but no longer ours to fly
                self._to(OffboardPhase.LEFT, now, f"link back with the vehicle in "
                         f"{self._mode_text()}, not OFFBOARD; not asking again by itself")
            else:
                self._to(OffboardPhase.STREAMING, now, f"vehicle found, in {self._mode_text()}")
        elif offboard and self.phase in (OffboardPhase.STREAMING, OffboardPhase.REQUESTING):
            self._to(OffboardPhase.ACTIVE, now, "the heartbeat shows OFFBOARD")
        elif not offboard and self.phase is OffboardPhase.ACTIVE:
            self._to(OffboardPhase.LEFT, now, f"the vehicle left OFFBOARD for "
                     f"{self._mode_text()}; not asking again by itself")  # fmt: skip

    def _mode_text(self) -> str:
        return self.mode.name if self.mode is not None else "an unknown mode"

    # ---------------------------------------------------------------- us -> vehicle
    def streamed(self, now: float) -> None:
        """A setpoint (SET_POSITION_TARGET_LOCAL_NED or SET_ATTITUDE_TARGET) was sent now."""
        self._streamed += 1

    def request_again(self, now: float) -> None:
        """After LEFT or REFUSED: ask for OFFBOARD again (the operator's decision)."""
        if self.phase in (OffboardPhase.LEFT, OffboardPhase.REFUSED):
            self._requests, self._acked_at, self._was_active = 0, None, False
            self._to(OffboardPhase.STREAMING, now, "asked to request OFFBOARD again")

    def next_timer(self) -> float:
        """When ``poll`` next has something to do (our heartbeat, a resend, a timeout)."""
        times = [self._sent_heartbeat + 1.0]
        if self.phase is OffboardPhase.REQUESTING:
            times.append(self._request_at + self.retry_s if self._acked_at is None
                         else self._acked_at + self.confirm_s)  # fmt: skip
        if self.phase not in (OffboardPhase.NO_VEHICLE, OffboardPhase.LOST):
            times.append(self._last_heartbeat + self.heartbeat_timeout)
        return min(times)

    def poll(self, now: float) -> list:
        """Messages due now: our HEARTBEAT (1 Hz), the OFFBOARD request and its resends."""
        out = []
        if now - self._sent_heartbeat >= 1.0:
            self._sent_heartbeat = now
            out.append(self.mav.heartbeat_encode(self.heartbeat_type, M.MAV_AUTOPILOT_INVALID,
                                                 0, 0, M.MAV_STATE_ACTIVE))  # fmt: skip
        if self.phase not in (OffboardPhase.NO_VEHICLE, OffboardPhase.LOST) and \
                now - self._last_heartbeat >= self.heartbeat_timeout:  # fmt: skip
            self._to(OffboardPhase.LOST, now,
                     f"no heartbeat for {now - self._last_heartbeat:.1f} s")  # fmt: skip
            return out
        if self.phase is OffboardPhase.STREAMING and self.request_offboard and \
                self._streamed >= self.min_stream:  # fmt: skip
            self._to(OffboardPhase.REQUESTING, now, f"{self._streamed} setpoints streamed")
            self._requests, self._acked_at, self._request_at = 0, None, float("-inf")
        if self.phase is OffboardPhase.REQUESTING:
            if self._acked_at is not None:
                if now - self._acked_at > self.confirm_s:
                    self._to(OffboardPhase.REFUSED, now, f"DO_SET_MODE acked, but no heartbeat "
                             f"showed OFFBOARD within {self.confirm_s:g} s")  # fmt: skip
            elif now - self._request_at >= self.retry_s:
                if self._requests >= self.tries:
                    self._to(OffboardPhase.REFUSED, now,
                             f"no COMMAND_ACK to {self._requests} OFFBOARD requests")  # fmt: skip
                    return out
                out.append(self.mav.command_long_encode(
                    *self.target, M.MAV_CMD_DO_SET_MODE, self._requests,
                    M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MainMode.OFFBOARD, 0, 0, 0, 0, 0))
                self._requests += 1
                self._request_at = now
        return out
