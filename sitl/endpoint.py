"""The vehicle's MAVLink endpoint (sans-I/O, aioquic style).

    receive_datagram(data, peer, now, state)   parse and act on one UDP datagram from ``peer``
    has_output(now)                            whether datagrams_to_send has anything now
    datagrams_to_send(now, state)              -> [(bytes, peer)]: replies, texts, telemetry
    next_timer()                               when telemetry is next due [s]

``state`` is the vehicle's state at ``now`` (BODY_NED setpoints rotate by its yaw; telemetry
describes it); the endpoint keeps none of its own.

``peer`` is any hashable the I/O adapter chooses (it gets it back on every datagram to send).
Fixed peers (``add_peer``: a udpout destination) get telemetry from boot; peers first heard
on a udpin socket are learned and forgotten after PEER_TIMEOUT_S of silence.
Spec rules (shared/reference/px4-mavlink.md): system 1 component 1; every COMMAND_LONG /
COMMAND_INT acked to its sender (UNSUPPORTED for unknown ones; repeats are idempotent because
every handler is); target 0 = broadcast; params list/read/set; MISSION_REQUEST_LIST -> count 0;
TIMESYNC (tc1 == 0: reply tc1 = our boot clock [ns], ts1 = theirs; the same clock stamps
ODOMETRY's time_usec, so a companion can estimate the offset); PING; REQUEST_MESSAGE;
external-vision ODOMETRY checked and counted (sitl.external_vision); with signing, unsigned /
badly signed / replayed frames are dropped before they reach any handler, and counted; the
links share one signing-stream table (a replay from another address is ``replayed``) and each
signs with its own link_id (0, 1, ... in the order the links were made).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink2

from protocol.mavlink import DropReason, MavlinkCodec
from protocol.px4_modes import MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, flight_mode_of, mode_name
from protocol.setpoints import SetpointRejected, decode_attitude_target, decode_position_target
from sitl import external_vision
from sitl.autopilot import FORCE_MAGIC, Autopilot, MavResult, Outcome, Severity, yaw_of
from sitl.params_store import ParamStore, ParamType
from sitl.telemetry import STREAMABLE, TelemetrySchedule, VehicleView, build
from sitl.types import VehicleState

M = mavlink2
SYSTEM_ID = 1
COMPONENT_ID = 1  # MAV_COMP_ID_AUTOPILOT1: SDKs find "the autopilot" by it
PEER_TIMEOUT_S = 10.0
STATUSTEXT_LEN = 50
REJECT_TEXT_PERIOD_S = 1.0  # the same setpoint rejection is said at most once a second


@dataclass(frozen=True)
class SigningSetup:
    key: bytes  # 32 bytes
    unix_time_at_boot: float  # seeds the outgoing signing timestamp (the adapter reads the clock)


@dataclass
class _Link:
    """One peer: its codec (sequence numbers, signing) and its own telemetry schedule, as PX4
    keeps one stream configuration per MAVLink instance: a ground station that slows ODOMETRY
    down does not slow it for the companion computer."""

    peer: object
    codec: MavlinkCodec
    fixed: bool
    telemetry: TelemetrySchedule
    last_heard: float = -math.inf
    outbox: list = field(default_factory=list)


class Endpoint:
    def __init__(self, autopilot: Autopilot, params: ParamStore,
                 signing: SigningSetup | None = None):
        self.autopilot = autopilot
        self.params = params
        self.signing = signing
        self.links: dict[object, _Link] = {}
        # One signing-stream table for every link, as the MAVLink C library shares one
        # mavlink_signing_streams_t across channels: a frame replayed from another address is
        # then an old timestamp of a known stream (replayed), not a new stream.
        self._signing_streams: dict[tuple[int, int, int], int] = {}
        self._next_link_id = 0
        self.armed_time = 0.0
        self.vision = external_vision.VisionCounts()
        self.dropped: dict[DropReason, int] = {r: 0 for r in DropReason}
        self._broadcast: list = []
        self._text_id = 0
        self._last_reject: dict[str, float] = {}
        self._pending = False
        self._home_sent = None
        self.on_param_set: Callable[[str, float], None] | None = None  # after a PARAM_SET took

    # -- links -----------------------------------------------------------------------------
    def add_peer(self, peer, now: float = 0.0) -> None:
        """A destination that gets telemetry whether or not it has spoken (udpout)."""
        if peer not in self.links:
            self.links[peer] = self._new_link(peer, now, fixed=True)

    def _new_link(self, peer, now: float, fixed: bool) -> _Link:
        telemetry = TelemetrySchedule(self.params.get("SIM_TEL_RATE"), start=now)
        return _Link(peer, self._codec(now), fixed, telemetry)

    def _codec(self, now: float) -> MavlinkCodec:
        codec = MavlinkCodec(SYSTEM_ID, COMPONENT_ID)
        if self.signing is not None:
            # each link signs with its own link_id (the spec's "normally the channel"), so two
            # links' outgoing streams are never one stream to a receiver that hears both
            link_id, self._next_link_id = self._next_link_id, (self._next_link_id + 1) % 256
            codec.setup_signing(self.signing.key, self.signing.unix_time_at_boot + now,
                                link_id=link_id, streams=self._signing_streams)
        return codec

    def _link(self, peer, now: float) -> _Link:
        link = self.links.get(peer)
        if link is None:
            link = self.links[peer] = self._new_link(peer, now, fixed=False)
        return link

    # -- receive ---------------------------------------------------------------------------
    def receive_datagram(self, data: bytes, peer, now: float, state: VehicleState) -> None:
        link = self._link(peer, now)
        before = dict(link.codec.stats.dropped)
        messages = link.codec.parse(data)
        for reason, n in link.codec.stats.dropped.items():
            self.dropped[reason] += n - before[reason]
        if messages:
            link.last_heard = now
            self._pending = True  # replies may be queued: send on the next call
        for msg in messages:
            self._handle(msg, link, now, state)

    def _for_us(self, msg, comp_field: str | None = "target_component") -> bool:
        sys_ok = msg.target_system in (0, SYSTEM_ID)
        comp_ok = comp_field is None or getattr(msg, comp_field) in (0, COMPONENT_ID)
        return sys_ok and comp_ok

    def _handle(self, msg, link: _Link, now: float, state: VehicleState) -> None:
        kind = msg.get_type()
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            if self._for_us(msg):
                self._command(msg, link, now, state)
        elif kind == "SET_POSITION_TARGET_LOCAL_NED":
            if self._for_us(msg):
                self._setpoint(decode_position_target(msg, yaw_of(state.q_wxyz)), now)
        elif kind == "SET_ATTITUDE_TARGET":
            if self._for_us(msg):
                self._setpoint(decode_attitude_target(msg), now)
        elif kind == "PARAM_REQUEST_LIST":
            if self._for_us(msg):
                link.outbox += [self._param_value(i) for i in range(len(self.params))]
        elif kind == "PARAM_REQUEST_READ":
            if self._for_us(msg):
                self._param_read(msg, link)
        elif kind == "PARAM_SET":
            if self._for_us(msg):
                self._param_set(msg, link, now)
        elif kind == "MISSION_REQUEST_LIST":
            if self._for_us(msg):
                link.outbox.append(link.codec.mav.mission_count_encode(
                    msg.get_srcSystem(), msg.get_srcComponent(), 0, msg.mission_type))
        elif kind == "TIMESYNC":
            if msg.tc1 == 0:  # a request: answer with our time in tc1 and theirs in ts1
                link.outbox.append(link.codec.mav.timesync_encode(int(now * 1e9), msg.ts1))
        elif kind == "ODOMETRY":
            self._external_vision(msg, now)
        elif kind == "PING":
            if msg.target_system == 0:  # a request (a reply names its target)
                link.outbox.append(link.codec.mav.ping_encode(
                    msg.time_usec, msg.seq, msg.get_srcSystem(), msg.get_srcComponent()))

    # -- setpoints and external vision -----------------------------------------------------
    def _setpoint(self, decoded, now: float) -> None:
        if isinstance(decoded, SetpointRejected):
            self._say_rejected(decoded.reason, f"Rejected {decoded.reason}", now)
            return
        self.autopilot.offboard_setpoint_received(decoded, now)

    def _say_rejected(self, key: str, text: str, now: float) -> None:
        """A rejection is told at most once a second per kind (a stream repeats it at 50 Hz)."""
        if now - self._last_reject.get(key, -math.inf) >= REJECT_TEXT_PERIOD_S:
            self._last_reject[key] = now
            self.say(Severity.WARNING, text)

    def _external_vision(self, msg, now: float) -> None:
        counts = self.vision
        refused = external_vision.check(msg)
        if refused is not None:
            key, text = refused
            counts.refused[key] = counts.refused.get(key, 0) + 1
            self._say_rejected(f"ODOMETRY {key}", f"External vision ODOMETRY refused: {text}", now)
            return
        if counts.valid == 0:
            self.say(Severity.INFO, "External vision: receiving ODOMETRY")
        counts.valid += 1
        counts.last_valid = now

    # -- commands --------------------------------------------------------------------------
    def _command(self, msg, link: _Link, now: float, state: VehicleState) -> None:
        mark = len(link.outbox)  # the ack goes before what the command queues (ACK, then send)
        outcome = self._run_command(msg, link, now, state)
        link.outbox.insert(mark, link.codec.mav.command_ack_encode(
            msg.command, int(outcome.result), 0, 0, msg.get_srcSystem(), msg.get_srcComponent()))

    def _run_command(self, msg, link: _Link, now: float, state: VehicleState) -> Outcome:
        cmd, ap = msg.command, self.autopilot
        p = [msg.param1, msg.param2, msg.param3, msg.param4]
        try:
            if cmd == M.MAV_CMD_COMPONENT_ARM_DISARM:
                if p[0] not in (0.0, 1.0):
                    return self._refuse(MavResult.DENIED,
                                        f"ARM_DISARM: param1 {p[0]} is not 0 or 1")
                return ap.command_arm(p[0] == 1.0, round(_optional(p[1])) == FORCE_MAGIC, now)
            if cmd == M.MAV_CMD_DO_SET_MODE:
                if not int(p[0]) & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                    return self._refuse(MavResult.DENIED, "DO_SET_MODE: set base_mode bit 1 (custom"
                                                          " mode) and use PX4 main/sub modes")
                sub = int(_optional(p[2]))
                mode = flight_mode_of(int(p[1]), sub)
                if mode is None:
                    return self._refuse(MavResult.DENIED, f"Mode {mode_name(int(p[1]), sub)}"
                                                          " not available in this vehicle")
                return ap.command_mode(mode, now)
            if cmd == M.MAV_CMD_NAV_TAKEOFF:
                return ap.command_takeoff(now)
            if cmd == M.MAV_CMD_NAV_LAND:
                return ap.command_land(now)
            if cmd == M.MAV_CMD_SET_MESSAGE_INTERVAL:
                reason = link.telemetry.set_message_interval(int(p[0]), p[1], now)
                return self._refuse(MavResult.DENIED, f"SET_MESSAGE_INTERVAL: {reason}") \
                    if reason else Outcome(MavResult.ACCEPTED)
            if cmd == M.MAV_CMD_GET_MESSAGE_INTERVAL:
                link.outbox.append(link.codec.mav.message_interval_encode(
                    int(p[0]), link.telemetry.interval_us(int(p[0]))))
                return Outcome(MavResult.ACCEPTED)
            if cmd == M.MAV_CMD_REQUEST_MESSAGE:
                return self._request_message(int(p[0]), link, now, state)
            if cmd == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
                return self._request_message(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, link, now, state)
            if cmd == M.MAV_CMD_GET_HOME_POSITION:
                return self._request_message(M.MAVLINK_MSG_ID_HOME_POSITION, link, now, state)
            return Outcome(MavResult.UNSUPPORTED)
        except (ValueError, OverflowError):  # NaN parameters: int() or round() fail
            return self._refuse(MavResult.DENIED, f"command {cmd}: a parameter is not a number")

    def _request_message(self, msg_id: int, link: _Link, now: float,
                         state: VehicleState) -> Outcome:
        if msg_id not in STREAMABLE:
            return self._refuse(MavResult.DENIED, f"REQUEST_MESSAGE: message id {msg_id} "
                                                  "not available")
        link.outbox.append(build(link.codec.mav, msg_id, self.view(now, state)))
        return Outcome(MavResult.ACCEPTED)

    def _refuse(self, result: MavResult, text: str) -> Outcome:
        self.say(Severity.WARNING, text)
        return Outcome(result, text)

    # -- parameters ------------------------------------------------------------------------
    def _param_value(self, index: int):
        name = self.params.name_at(index)
        spec = self.params.spec(name)
        return mavlink2.MAVLink_param_value_message(
            name.encode(), self.params.get(name), int(spec.type), len(self.params), index)

    def _param_read(self, msg, link: _Link) -> None:
        name = _param_id(msg.param_id)
        index = msg.param_index if msg.param_index >= 0 else self.params.index_of(name)
        if index is None or self.params.name_at(index) is None:
            self.say(Severity.WARNING, f"PARAM_REQUEST_READ: no parameter "
                                       f"{name if msg.param_index < 0 else msg.param_index}")
            return
        link.outbox.append(self._param_value(index))

    def _param_set(self, msg, link: _Link, now: float) -> None:
        name = _param_id(msg.param_id)
        index = self.params.index_of(name)
        if index is None:
            self.say(Severity.WARNING, f"PARAM_SET: no parameter {name!r}")
            return
        spec = self.params.spec(name)
        if msg.param_type not in (int(ParamType.INT32), int(ParamType.REAL32)) or \
                (msg.param_type != spec.type and spec.type == ParamType.INT32 and
                 msg.param_value != round(msg.param_value)):
            reason = f"{name}: param_type {msg.param_type} does not match {spec.type.name}"
        else:
            reason = self.params.set(name, msg.param_value)
        if reason:
            self.say(Severity.WARNING, f"PARAM_SET refused: {reason}")
        else:
            if name == "SIM_TEL_RATE":
                for each in self.links.values():
                    each.telemetry.set_fast_rate(self.params.get(name))
            if self.on_param_set is not None:
                self.on_param_set(name, self.params.get(name))
        link.outbox.append(self._param_value(index))  # echo the value now in force

    # -- send ------------------------------------------------------------------------------
    def say(self, severity: Severity, text: str) -> None:
        """Queue a STATUSTEXT for every link (chunked past 50 characters, MAVLink 2 style)."""
        self._broadcast.append((severity, text))
        self._pending = True

    def _statustexts(self, mav, severity: int, text: str) -> list:
        raw = text.encode("ascii", errors="replace")
        if len(raw) <= STATUSTEXT_LEN:
            return [mav.statustext_encode(int(severity), raw, 0, 0)]
        self._text_id = self._text_id % 65535 + 1
        chunks = [raw[i:i + STATUSTEXT_LEN] for i in range(0, len(raw), STATUSTEXT_LEN)]
        if len(chunks[-1]) == STATUSTEXT_LEN:
            chunks.append(b"")  # the last chunk must be short (or empty) to end the text
        return [mav.statustext_encode(int(severity), c, self._text_id, i)
                for i, c in enumerate(chunks)]

    def view(self, now: float, state: VehicleState) -> VehicleView:
        ap = self.autopilot
        return VehicleView(now, state, ap.armed, ap.mode, ap.system_status, ap.landed,
                           ap.ready_reason(now) is None, ap.home_ned, self.armed_time)

    def has_output(self, now: float) -> bool:
        """Whether ``datagrams_to_send(now, ...)`` has anything (so a caller can skip
        building the state when it has not)."""
        return now >= self.next_timer() or self.autopilot.has_texts

    def datagrams_to_send(self, now: float, state: VehicleState) -> list[tuple[bytes, object]]:
        if not self.has_output(now):
            return []
        self._pending = False
        for severity, text in self.autopilot.pop_texts():
            self.say(severity, text)
        texts, self._broadcast = self._broadcast, []
        announce = []
        home = self.autopilot.home_ned
        if home is not None and (self._home_sent is None or not (home == self._home_sent).all()):
            announce.append(M.MAVLINK_MSG_ID_HOME_POSITION)  # a new home is told, as PX4 does
            self._home_sent = home.copy()
        view = None
        out = []
        for peer, link in list(self.links.items()):
            if not link.fixed and now - link.last_heard > PEER_TIMEOUT_S:
                del self.links[peer]
                continue
            due = link.telemetry.due(now) + announce
            if due and view is None:
                view = self.view(now, state)  # gathered once per send, whichever links are due
            mav = link.codec.mav
            msgs = link.outbox
            link.outbox = []
            for severity, text in texts:
                msgs += self._statustexts(mav, severity, text)
            msgs += [m for m in (build(mav, mid, view) for mid in due) if m is not None]
            out += [(link.codec.pack(m), peer) for m in msgs]
        return out

    def next_timer(self) -> float:
        """When ``datagrams_to_send`` next has something: -inf when replies are queued."""
        if self._pending:
            return -math.inf
        return min((link.telemetry.next_time() for link in self.links.values()), default=math.inf)


def _param_id(raw) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", errors="replace")
    return str(raw).split("\x00", 1)[0]


def _optional(value: float) -> float:
    """An optional command parameter: NaN means "unused / default" (MAVLink's COMMAND_LONG
    convention; MAVSDK sends NaN for ARM_DISARM's force and DO_SET_MODE's sub mode), read as 0.
    Required parameters are not passed through this, so a NaN there is still refused."""
    return 0.0 if math.isnan(value) else value
