"""The daemon's one zenoh session: maps and goals in, state out, under ``tacguide/<vehicle>/``.

    bridge = ZenohBridge(settings, vehicle, subscriptions, on_map=updater.submit,
                         on_goal=lambda cmd: loop.call_soon_threadsafe(queue.put_nowait, cmd),
                         goal_bounds=(lo, hi))
    bridge.start()          returns at once; a background thread opens the session, retrying
                            (a client's open fails at once while its router is down), then
                            declares everything; zenoh itself reconnects after that
    bridge.publish_state(dict) / publish_pose(...) / publish_plan(...) / publish_corridor(...)
                            from any thread; False (and counted) while there is no session
    bridge.ack(command, accepted, reason)   the daemon's verdict on a goal, on ``goal/ack``
    bridge.close()          bounded: joins the opener, closes the session in a helper thread
                            and gives up after ``timeout`` s (never hangs the caller)

Keys (``<v>`` the vehicle name): ``goal`` (JSON commands in, protocol/goal_command.py),
``goal/ack`` (JSON acks out), ``observers`` (who to hide from, replaced as a whole:
protocol/observers_message.py; handed to ``on_goal`` as a command of kind ``observers``) and
``observers/ack``, ``state`` (JSON), ``plan`` and ``corridor`` (JSON, when they change),
``pose`` (JSON), ``ros/plan`` (nav_msgs/msg/Path CDR) and ``ros/pose``
(geometry_msgs/msg/PoseStamped CDR): zenoh-bridge-ros2dds maps them to the ROS topics
``/tacguide/<v>/ros/plan`` and ``/tacguide/<v>/ros/pose``; ``alive`` (a liveliness token).
Map subscriptions use the keys they are configured with (ROS topics through the bridge,
rmw_zenoh's key form, or ``tacguide/<v>/map/replace`` and ``map/add`` by default).

Threads: ``on_map(MapMessage)`` and ``on_goal(command)`` run on zenoh's threads and must only
hand over (a queue, ``loop.call_soon_threadsafe``). Each map sample is decoded there (about 1 ms
per 100k points) so a refused payload is counted with its reason at once; a malformed goal is
answered on ``goal/ack`` there too (a malformed observers message on ``observers/ack``). An
exception in a callback is counted, never raised into zenoh.
"""

from __future__ import annotations

import atexit
import json
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from guidance.map_layers import LayerConfig, LayerMode
from protocol.goal_command import (
    Command,
    GoalCommandError,
    encode_ack,
    parse_goal_command,
    refused_id,
)
from protocol.map_payload import MapPayloadError, PayloadKind, decode_map_payload, payload_kind
from protocol.observers_message import ObserversMessageError, parse_observers_message
from protocol.pointcloud import PointCloud
from protocol.ros2_nav import Pose, encode_path, encode_pose_stamped, path_from_positions
from service.zenoh_session import ZenohConfigError, ZenohSettings, settings_config

RETRY_FIRST_S, RETRY_MAX_S = 0.2, 5.0
CLOSE_TIMEOUT_S = 3.0


@dataclass(frozen=True)
class MapSubscription:
    """A map source: zenoh ``key``, the ``format`` when the sample's encoding does not say, the
    ``frame`` of raw payloads (PointCloud2 carries its own), the largest cloud taken, and the
    layer its clouds go to (replace or add, budget, voxel)."""

    key: str
    layer: LayerConfig
    format: PayloadKind = PayloadKind.POINTCLOUD2
    frame: str = "tacguide_ned"
    max_points: int = 2_000_000

    def __post_init__(self) -> None:
        if not self.key or any(c in self.key for c in "?#$") or self.key.endswith("/"):
            raise ZenohConfigError(f"map subscription {self.layer.name}: key {self.key!r} is "
                                   "not a zenoh key expression")
        object.__setattr__(self, "format", PayloadKind(self.format))
        if not isinstance(self.max_points, int) or self.max_points < 1:
            raise ZenohConfigError(f"map subscription {self.layer.name}: max_points "
                                   f"{self.max_points!r}; expected an integer >= 1")


def default_map_subscriptions(vehicle: str) -> list[MapSubscription]:
    """``tacguide/<v>/map/replace`` (full maps) and ``tacguide/<v>/map/add`` (scans)."""
    return [MapSubscription(f"tacguide/{vehicle}/map/{m.value}", LayerConfig(m.value, m))
            for m in LayerMode]


@dataclass(frozen=True)
class MapMessage:
    """One map sample as received: a decoded ``cloud`` or the ``error`` that refused it."""

    layer: str
    key: str
    received_at: float  # time.monotonic() s
    cloud: PointCloud | None = None
    error: str | None = None
    nbytes: int = 0


@dataclass
class BridgeStats:
    open_attempts: int = 0
    open_error: str = ""
    opened_at: float | None = None
    maps_received: int = 0
    maps_refused: int = 0
    goals_received: int = 0
    goals_refused: int = 0
    observers_received: int = 0
    observers_refused: int = 0
    published: int = 0
    dropped: int = 0  # publications with no session yet
    callback_errors: int = 0
    last_error: str = ""
    peers: int = 0
    routers: int = 0


def _check_vehicle(vehicle: str) -> str:
    if not vehicle or any(c in vehicle for c in "/*?#$ "):
        raise ZenohConfigError(f"vehicle: {vehicle!r} must be one key chunk (no / * ? # $ space)")
    return vehicle


@dataclass
class _Session:
    session: object
    publishers: dict = field(default_factory=dict)
    declared: list = field(default_factory=list)


class ZenohBridge:
    """See the module docstring. Not restartable: one ``start``, one ``close``."""

    OUT_KEYS = ("goal/ack", "observers/ack", "state", "plan", "corridor", "pose", "ros/plan",
                "ros/pose")

    def __init__(self, settings: ZenohSettings, vehicle: str,
                 subscriptions: list[MapSubscription] | None = None, *,
                 on_map: Callable[[MapMessage], None] | None = None,
                 on_goal: Callable[[Command], None] | None = None,
                 goal_bounds=None) -> None:  # fmt: skip
        self.settings, self.vehicle = settings, _check_vehicle(vehicle)
        self.prefix = f"tacguide/{vehicle}"
        self.subscriptions = list(subscriptions or [])
        names = [s.layer.name for s in self.subscriptions]
        if len(set(names)) != len(names):
            raise ZenohConfigError(f"map subscriptions: layer names must differ, got {names}")
        self._config = settings_config(settings)  # a bad config fails here, not in the thread
        self._on_map, self._on_goal, self._bounds = on_map, on_goal, goal_bounds
        self.stats = BridgeStats()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self.ready = threading.Event()  # set once the session is open and everything declared
        self._s: _Session | None = None
        self._thread = threading.Thread(target=self._run, name="zenoh-bridge", daemon=True)

    # ---------------------------------------------------------------- life cycle
    def start(self) -> None:
        atexit.register(self.close)  # an open session with subscribers hangs interpreter exit
        self._thread.start()

    def __enter__(self) -> ZenohBridge:
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _run(self) -> None:
        import zenoh

        delay = RETRY_FIRST_S
        while not self._stop.is_set():
            self.stats.open_attempts += 1
            try:
                session = zenoh.open(self._config)
            except Exception as exc:  # zenoh's error: nothing answers at the connect endpoints
                self.stats.open_error = str(exc).split(" at ")[0]
                self._stop.wait(delay)
                delay = min(2 * delay, RETRY_MAX_S)
                continue
            try:
                s = self._declare(session)
            except Exception as exc:
                self.stats.open_error = f"declaring: {exc}"
                session.close()
                self._stop.wait(delay)
                continue
            with self._lock:
                stopped = self._stop.is_set()
                if not stopped:
                    self._s = s
            if stopped:  # closed while opening: undo it here (outside the lock: callbacks take it)
                self._close_session(s)
                return
            self.stats.opened_at, self.stats.open_error = time.monotonic(), ""
            self.ready.set()
            break
        while not self._stop.wait(0.5):
            self._count_links()

    def _declare(self, session) -> _Session:
        import zenoh

        s = _Session(session)
        for sub in self.subscriptions:
            s.declared.append(session.declare_subscriber(sub.key, self._map_callback(sub)))
        s.declared.append(session.declare_subscriber(f"{self.prefix}/goal", self._goal_sample))
        s.declared.append(session.declare_subscriber(f"{self.prefix}/observers",
                                                     self._observers_sample))
        for key in self.OUT_KEYS:
            s.publishers[key] = session.declare_publisher(
                f"{self.prefix}/{key}", congestion_control=zenoh.CongestionControl.DROP)
        s.declared.append(session.liveliness().declare_token(f"{self.prefix}/alive"))
        return s

    def _count(self, name: str, error: str | None = None) -> None:
        with self._lock:
            setattr(self.stats, name, getattr(self.stats, name) + 1)
            if error is not None:
                self.stats.last_error = error

    def _count_links(self) -> None:
        s = self._s
        if s is not None:
            try:
                self.stats.peers = len(s.session.info.peers_zid())
                self.stats.routers = len(s.session.info.routers_zid())
            except Exception:  # closed under us
                self.stats.peers = self.stats.routers = 0

    @property
    def connected(self) -> bool:
        """The session is open and reaches at least one peer or router now."""
        self._count_links()
        return self._s is not None and (self.stats.peers + self.stats.routers) > 0

    def close(self, timeout: float = CLOSE_TIMEOUT_S) -> bool:
        """Stop retrying, undeclare, close the session; True when it closed within ``timeout``."""
        self._stop.set()
        atexit.unregister(self.close)
        if self._thread.is_alive():
            self._thread.join(timeout)
        with self._lock:
            s, self._s = self._s, None
        if s is None:
            return not self._thread.is_alive()
        closer = threading.Thread(target=self._close_session, args=(s,), daemon=True)
        closer.start()
        closer.join(timeout)
        return not closer.is_alive()

    @staticmethod
    def _close_session(s: _Session) -> None:
        for entity in [*s.declared, *s.publishers.values()]:
            try:
                entity.undeclare()
            except Exception:  # already gone with the session
                pass
        s.session.close()

    # ---------------------------------------------------------------- maps and goals in
    def _map_callback(self, sub: MapSubscription):
        def receive(sample) -> None:
            try:
                self._on_map_sample(sub, sample)
            except Exception as exc:  # never into zenoh's thread
                self._count("callback_errors", f"map {sub.layer.name}: {exc}")
        return receive

    def _on_map_sample(self, sub: MapSubscription, sample) -> None:
        raw = sample.payload.to_bytes()
        now = time.monotonic()
        self._count("maps_received")
        try:
            kind = payload_kind(str(sample.encoding), sub.format)
            cloud = decode_map_payload(raw, kind, sub.max_points, sub.frame)
            msg = MapMessage(sub.layer.name, str(sample.key_expr), now, cloud, nbytes=len(raw))
        except MapPayloadError as exc:
            self._count("maps_refused", f"map {sub.layer.name}: {exc}")
            msg = MapMessage(sub.layer.name, str(sample.key_expr), now, error=str(exc),
                             nbytes=len(raw))
        if self._on_map is not None:
            self._on_map(msg)

    def _goal_sample(self, sample) -> None:
        self._command_sample(sample, "goal", "goals",
                             lambda raw: parse_goal_command(raw, self._bounds), GoalCommandError)

    def _observers_sample(self, sample) -> None:
        self._command_sample(sample, "observers", "observers", parse_observers_message,
                             ObserversMessageError)

    def _command_sample(self, sample, key: str, counter: str, parse, error) -> None:
        try:
            raw = sample.payload.to_bytes()
            self._count(f"{counter}_received")
            try:
                command = parse(raw)
            except error as exc:
                self._count(f"{counter}_refused", f"{key}: {exc}")
                self._put(f"{key}/ack", encode_ack(False, str(exc), cid=refused_id(raw)))
                return
            if self._on_goal is None:
                self.ack(command, False, "this daemon takes no commands")
            else:
                self._on_goal(command)
        except Exception as exc:
            self._count("callback_errors", f"{key}: {exc}")

    def ack(self, command, accepted: bool, reason: str = "") -> bool:
        """The daemon's answer to a command: on ``observers/ack`` for observers, else on
        ``goal/ack``."""
        key = "observers/ack" if command.kind == "observers" else "goal/ack"
        return self._put(key, encode_ack(accepted, reason, command))

    # ---------------------------------------------------------------- out
    def _put(self, key: str, payload: bytes, encoding=None) -> bool:
        s = self._s
        if s is None:
            self._count("dropped")
            return False
        try:
            s.publishers[key].put(payload, encoding=encoding)
        except Exception as exc:  # a session closing under us
            self._count("dropped", f"put {key}: {exc}")
            return False
        self._count("published")
        return True

    @staticmethod
    def _json(obj) -> bytes:
        return json.dumps(_jsonable(obj), allow_nan=False).encode("utf-8")

    def publish_state(self, state: dict) -> bool:
        """The daemon's state (mission state, goal, pose, tick figures, map age) as JSON."""
        import zenoh

        return self._put("state", self._json(state), zenoh.Encoding.APPLICATION_JSON)

    def publish_pose(self, stamp: float, position_ned, velocity_ned, quaternion_wxyz) -> bool:
        """``pose`` (JSON) and ``ros/pose`` (PoseStamped in tacguide_ned)."""
        import zenoh

        pose = Pose(np.asarray(position_ned, float), np.asarray(quaternion_wxyz, float),
                    stamp=stamp)
        ok = self._put("pose", self._json({
            "stamp": stamp, "position_ned": pose.position, "velocity_ned": velocity_ned,
            "quaternion_wxyz": pose.quaternion_wxyz}), zenoh.Encoding.APPLICATION_JSON)
        return self._put("ros/pose", encode_pose_stamped(pose), zenoh.Encoding.APPLICATION_CDR
                         .with_schema("geometry_msgs/msg/PoseStamped")) and ok  # fmt: skip

    def publish_plan(self, stamp: float, times, positions_ned) -> bool:
        """``plan`` (JSON samples) and ``ros/plan`` (nav_msgs Path in tacguide_ned)."""
        import zenoh

        t = np.asarray(times, float)
        p = np.asarray(positions_ned, float)
        poses = path_from_positions(p, stamp + t - (t[0] if len(t) else 0.0))
        ok = self._put("plan", self._json({"stamp": stamp, "t": t, "p_ned": p}),
                       zenoh.Encoding.APPLICATION_JSON)
        return self._put("ros/plan", encode_path(poses, stamp=stamp), zenoh.Encoding
                         .APPLICATION_CDR.with_schema("nav_msgs/msg/Path")) and ok  # fmt: skip

    def publish_corridor(self, stamp: float, A, b, vertices=None) -> bool:
        """The current polytope {p: A p <= b} (NED m) and its vertices, as JSON."""
        import zenoh

        return self._put("corridor", self._json({
            "stamp": stamp, "A": A, "b": b, "vertices": vertices}), zenoh.Encoding.APPLICATION_JSON)


def _jsonable(obj):
    """``obj`` with numpy arrays and numbers as lists and floats, NaN and infinities as null
    (JSON has none), dataclasses and enums left to the caller."""
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj
