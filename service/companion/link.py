"""The companion computer's MAVLink link to the autopilot, sans-I/O.

    c = Companion(pose_source, setpoint_kind)
    c.receive_mavlink(data, now)  -> [msg]   every datagram from the vehicle's port
    c.receive_mocap(data, now)               every motion-capture datagram
    c.pose(now) -> Pose | None               the newest pose, on our clock (pose_sources.py)
    c.send_setpoint(setpoint, now)           a setpoint of the configured kind (counts the stream)
    c.command(cmd, *params, now=now)         a COMMAND_LONG, resent until acked -> Command
    c.set_param(name, value, now)            a PARAM_SET, resent until echoed -> Command
    c.poll(now)                              what is due: heartbeat, OFFBOARD request, TIMESYNC,
                                             command resends
    c.datagrams_to_send() -> [bytes]         what to send, in order
    c.next_timer() -> float                  when ``poll`` next has something to do

The rules it keeps: only the configured vehicle (system, component) is believed: another
system's heartbeats, acks and poses are counted in ``foreign`` and change nothing (a udpin
port cannot be hijacked by junk). Commands are resent every ``retry_s`` until acked, ``tries``
times in all, as ground stations and SDKs do (shared/reference/px4-mavlink.md "Commands");
a PARAM_SET the same way until the vehicle's PARAM_VALUE echoes the value (QGroundControl's
rule: a lost PARAM_SET is otherwise a takeoff to the default height on a lossy link).
OFFBOARD is the OffboardSession's business (protocol/offboard.py); the vehicle's clock is
TIMESYNC's (protocol/timesync.py); the link's loss and delay LinkQuality's (link_quality.py).
No sockets, no clock: ``now`` is our monotonic time in s.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

from pymavlink.dialects.v20 import common as M

from protocol.mavlink import MavlinkCodec
from protocol.offboard import OffboardPhase, OffboardSession
from protocol.timesync import TimeSync
from service.companion.link_quality import LinkQuality
from service.companion.pose_sources import Pose, PoseSource
from service.companion.setpoint_kinds import SetpointKind

COMPANION_COMPONENT = M.MAV_COMP_ID_ONBOARD_COMPUTER  # 191


class CommandState(Enum):
    PENDING = "pending"
    ACCEPTED = "accepted"
    REFUSED = "refused"  # the vehicle answered with another result; ``result`` says which
    NO_ANSWER = "no_answer"  # ``tries`` sends, no COMMAND_ACK


PARAM_SET_COMMAND = -1  # Command.command of a PARAM_SET (params: the value; name: its id)


@dataclass
class Command:
    command: int
    params: tuple[float, ...]
    name: bytes = b""  # a PARAM_SET's parameter id
    sent: int = 0
    next_at: float = float("-inf")
    state: CommandState = CommandState.PENDING
    result: int | None = None
    answered_at: float | None = None

    @property
    def done(self) -> bool:
        return self.state is not CommandState.PENDING


class Companion:
    def __init__(self, pose_source: PoseSource, kind: SetpointKind, *, system: int = 1,
                 component: int = COMPANION_COMPONENT, target: tuple[int, int] = (1, 1),
                 retry_s: float = 0.5, tries: int = 4, request_offboard: bool = True) -> None:
        self.codec = MavlinkCodec(system, component)
        self.target = target
        self.pose_source, self.kind = pose_source, kind
        self.offboard = OffboardSession(self.codec.mav, target=target,
                                        request_offboard=request_offboard)
        self.clock = TimeSync(target=target)
        self.quality = LinkQuality()  # loss from the vehicle's seq, delay from TIMESYNC
        self.retry_s, self.tries = retry_s, tries
        self.commands: list[Command] = []
        self.landed_state: int | None = None  # EXTENDED_SYS_STATE's, once heard
        self.foreign = 0  # messages from systems other than the target
        self.texts: list[str] = []  # the vehicle's STATUSTEXTs, newest last (at most 20)
        self._out: list[bytes] = []
        self._boot: float | None = None  # our time at the first datagram: time_boot_ms zero

    # ------------------------------------------------------------------ vehicle -> us
    def receive_mavlink(self, data: bytes, now: float) -> list:
        if self._boot is None:
            self._boot = now
        msgs = self.codec.parse(data)
        for m in msgs:
            if (m.get_srcSystem(), m.get_srcComponent()) != self.target:
                self.foreign += 1
                continue
            self.quality.on_frame(m.get_seq(), now)
            self.offboard.receive(m, now)
            self.clock.receive(m, now)
            self.pose_source.on_mavlink(m, now, self.clock)
            kind = m.get_type()
            if kind == "COMMAND_ACK":
                self._ack(m, now)
            elif kind == "PARAM_VALUE":
                self._param_echo(m, now)
            elif kind == "EXTENDED_SYS_STATE":
                self.landed_state = int(m.landed_state)
            elif kind == "STATUSTEXT":
                self.texts = (self.texts + [str(m.text)])[-20:]
        return msgs

    def _ack(self, msg, now: float) -> None:
        if msg.result == M.MAV_RESULT_IN_PROGRESS:
            return
        for c in self.commands:
            if c.command == msg.command and not c.done:
                c.result, c.answered_at = int(msg.result), now
                c.state = (CommandState.ACCEPTED if msg.result == M.MAV_RESULT_ACCEPTED
                           else CommandState.REFUSED)  # fmt: skip

    def _param_echo(self, msg, now: float) -> None:
        name = msg.param_id.encode() if isinstance(msg.param_id, str) else bytes(msg.param_id)
        name = name.split(b"\x00", 1)[0]
        for c in self.commands:
            if c.command == PARAM_SET_COMMAND and c.name == name and not c.done:
                c.result, c.answered_at = 0, now
                # the vehicle echoes the value in force: another one means it refused ours
                c.state = (CommandState.ACCEPTED if abs(msg.param_value - c.params[0]) <=
                           1e-6 * max(1.0, abs(c.params[0])) else CommandState.REFUSED)

    def receive_mocap(self, data: bytes, now: float) -> None:
        self.pose_source.on_mocap(data, now)
        for m in self.pose_source.forward(self.codec.mav, now):
            self._send(m)

    def pose(self, now: float) -> Pose | None:
        return self.pose_source.latest(now)

    # ------------------------------------------------------------------ us -> vehicle
    def _send(self, msg) -> None:
        self._out.append(self.codec.pack(msg))

    def time_boot_ms(self, now: float) -> int:
        return int(max(now - (self._boot if self._boot is not None else now), 0.0) * 1000)

    def send_setpoint(self, setpoint, now: float) -> None:
        self._send(self.kind.message(self.codec.mav, setpoint, self.time_boot_ms(now),
                                     self.target))
        self.offboard.streamed(now)

    def send(self, msg) -> None:
        """Any other message to the vehicle (packed in order with the rest)."""
        self._send(msg)

    def command(self, command: int, *params: float, now: float) -> Command:
        """Send COMMAND_LONG ``command`` (params 1-7, missing ones 0) now and until acked.
        One command of an id at a time: an older pending one of the same id is superseded."""
        for c in self.commands:
            if c.command == command and not c.done:
                c.state = CommandState.NO_ANSWER
        p = tuple(float(v) for v in params) + (0.0,) * (7 - len(params))
        c = Command(command, p)
        self.commands = [k for k in self.commands if not k.done][-8:] + [c]
        self._resend(c, now)
        return c

    def set_param(self, name: bytes, value: float, now: float) -> Command:
        """Send PARAM_SET ``name`` = ``value`` (REAL32) now and until a PARAM_VALUE echoes it
        (``Command.state`` ACCEPTED; REFUSED if the echo holds another value)."""
        for c in self.commands:
            if c.command == PARAM_SET_COMMAND and c.name == name and not c.done:
                c.state = CommandState.NO_ANSWER
        c = Command(PARAM_SET_COMMAND, (float(value),), name=bytes(name))
        self.commands = [k for k in self.commands if not k.done][-8:] + [c]
        self._resend(c, now)
        return c

    def _resend(self, c: Command, now: float) -> None:
        if c.command == PARAM_SET_COMMAND:
            self._send(self.codec.mav.param_set_encode(*self.target, c.name, c.params[0],
                                                       M.MAV_PARAM_TYPE_REAL32))
        else:
            self._send(self.codec.mav.command_long_encode(*self.target, c.command, c.sent,
                                                          *c.params))
        c.sent += 1
        c.next_at = now + self.retry_s

    def poll(self, now: float) -> None:
        for m in self.offboard.poll(now):
            self._send(m)
        if self.offboard.phase is not OffboardPhase.NO_VEHICLE and self.clock.due(now):
            self._send(self.clock.request(self.codec.mav, now))
        for c in self.commands:
            if not c.done and now >= c.next_at:
                if c.sent >= self.tries:
                    c.state = CommandState.NO_ANSWER
                else:
                    self._resend(c, now)

    def next_timer(self) -> float:
        times = [c.next_at for c in self.commands if not c.done]
        times.append(self.offboard.next_timer())
        times.append(self.clock.next_request())
        return min(times)

    def datagrams_to_send(self) -> list[bytes]:
        out, self._out = self._out, []
        return out
