"""The daemon on the data bus: maps and goals in, state, pose, plan and corridor out (zenoh).

    z = DaemonZenoh(cfg, base_map, world_bounds)
    z.start()                       returns at once; the session opens (and reopens) by itself
    z.poll(core, now, ticked)       on the loop, each pass: a finished map swapped in, goal
                                    commands applied and answered, the outputs handed over
    z.close()                       bounded

Threads: zenoh's callbacks only hand over (the map updater's queue, a goal queue); the map is
composed on the updater's thread (service/map_updater.py) and swapped in here, on the loop, as
one new object; publishing runs on a thread of its own that takes the newest snapshot, so the
loop never waits for zenoh. The flight never waits for zenoh either: with no router, nothing
arrives and nothing is sent, and the last map stays.

Events noted in the daemon's log: ``zenoh_session`` (open or not), ``zenoh_links`` (peers and
routers linked now: a router that goes away and comes back shows here), ``zenoh_refused`` (why
no session or no link: explain_refusal's probe of the connect endpoints, found on the
publisher's thread, which has nothing to publish while there is no session; never the password).
"""

from __future__ import annotations

import queue
import threading
import time

import numpy as np

from guidance.map_frames import Frames
from guidance.map_layers import LayerConfig, LayerMode, MapLayers
from guidance.planner.follow import voxel_box_ned
from protocol.map_payload import PayloadKind
from service.daemon.config import DaemonConfig
from service.map_updater import MapUpdater
from service.zenoh_bridge import MapSubscription, ZenohBridge
from service.zenoh_session import ZenohSettings, explain_refusal, settings_config

PLAN_REPEAT_S = 2.0  # the plan goes out when it changes, and again this often for late joiners
EXPLAIN_EVERY_S = 3.0  # a refused session is probed at most this often
UNLINKED_S = 3.0  # a peer with connect endpoints and no link this long is explained too


def subscriptions(cfg: DaemonConfig) -> list[MapSubscription]:
    z = cfg.zenoh
    out = []
    for i, m in enumerate(z.maps):
        name = f"{m.mode}{i}" if sum(k.mode == m.mode for k in z.maps) > 1 else m.mode
        key = m.key or f"tacguide/{z.vehicle}/map/{m.mode}"
        out.append(MapSubscription(key, LayerConfig(name, LayerMode(m.mode), m.budget_points),
                                   PayloadKind(m.format), m.frame, m.max_points))
    return out


def frames(cfg: DaemonConfig) -> Frames:
    return Frames.parse({f.id: {"rotation": f.rotation, "translation": list(f.translation_m)}
                         for f in cfg.zenoh.frames})


def zenoh_settings(cfg: DaemonConfig) -> ZenohSettings:
    z = cfg.zenoh
    return ZenohSettings(mode=z.mode, connect=z.connect,
                         listen=z.listen if z.mode == "peer" else (),
                         multicast_scouting=z.multicast_scouting,
                         config_file=z.config_file or None)


def check_zenoh(cfg: DaemonConfig) -> None:
    """Everything of the [zenoh] table checked (ZenohConfigError, InvalidInputError named as
    ValueError) without opening a session: the endpoints, the keys, the frames, the JSON5 file."""
    settings_config(zenoh_settings(cfg))
    subscriptions(cfg)
    frames(cfg)


class DaemonZenoh:
    def __init__(self, cfg: DaemonConfig, base_map, bounds: tuple[np.ndarray, np.ndarray]):
        z = cfg.zenoh
        self.cfg = cfg
        settings = zenoh_settings(cfg)
        subs = subscriptions(cfg)
        self.layers = MapLayers(base_map, [s.layer for s in subs], frames(cfg))
        self.updater = MapUpdater(self.layers, min_interval=z.map_min_interval_s)
        self.goals: queue.SimpleQueue = queue.SimpleQueue()
        self.bridge = ZenohBridge(settings, z.vehicle, subs, on_map=self.updater.submit,
                                  on_goal=self.goals.put, goal_bounds=bounds)
        self.period = 1.0 / z.publish_hz
        self._next_publish = -np.inf
        self._outbox: queue.Queue = queue.Queue(maxsize=1)
        self._stop = threading.Event()
        self._publisher = threading.Thread(target=self._publish_loop, name="zenoh-publish",
                                           daemon=True)
        self._last_plan = None
        self.map_applied_at: float | None = None  # time.monotonic() of the newest map in force
        self.maps_applied = 0
        self._said_ready = False
        self._plan_again = -np.inf
        self._zconfig = settings_config(settings)
        self.refusal = ""  # why there is no session or link now ("" when there is)
        self._said_refusal = ""
        self._explained_at = -np.inf
        self._unlinked_since: float | None = None
        self._said_links: tuple[int, int] | None = None

    def start(self) -> None:
        self.updater.start()
        self.bridge.start()
        self._publisher.start()

    # ------------------------------------------------------------------ on the loop
    def poll(self, core, now: float, ticked: bool) -> None:
        if self.bridge.ready.is_set() != self._said_ready:
            self._said_ready = self.bridge.ready.is_set()
            core.note(now, "zenoh_session", open=self._said_ready,
                        subscriptions=[s.key for s in self.bridge.subscriptions])
        if self.refusal != self._said_refusal:
            self._said_refusal = self.refusal
            if self.refusal:
                core.note(now, "zenoh_refused", reason=self.refusal,
                          attempts=self.bridge.stats.open_attempts)
        links = (self.bridge.stats.peers, self.bridge.stats.routers)
        if self._said_ready and links != self._said_links:
            self._said_links = links
            core.note(now, "zenoh_links", peers=links[0], routers=links[1])
        cm = self.updater.take()
        if cm is not None:
            omap = cm.map
            box = voxel_box_ned(omap, cm.changed)
            core.replace_map(omap, [box] if box is not None else [], now,
                             points=len(omap.points), build_ms=round(cm.build_s * 1e3, 1),
                             age_ms=None if cm.newest_received_at is None else
                             round((time.monotonic() - cm.newest_received_at) * 1e3, 1))
            self.map_applied_at = cm.newest_received_at
            self.maps_applied += 1
        while True:
            try:
                cmd = self.goals.get_nowait()
            except queue.Empty:
                break
            accepted, reason = core.command(cmd, now)
            self.bridge.ack(cmd, accepted, reason)
        if ticked and now >= self._next_publish:
            self._next_publish = now + self.period
            self._hand_over(self._snapshot(core, now))

    def _snapshot(self, core, now: float) -> dict:
        pose = core.link.pose(now)
        out = core.output
        goal = core.mission.goal if core.mission.goal is not None else core.stack.goal_ned
        c = core.figures["compute"].summary(10)
        snap = {"state": {
            "state": core.state.value, "reason": core.reason, "t": round(now, 3),
            "goal_ned": None if goal is None else [float(v) for v in goal],
            "pose_ned": None if pose is None else [float(v) for v in pose.pos_ned],
            "tick_ms": c, "missed": core.tick.missed,
            "map_age_s": None if self.map_applied_at is None else
            round(time.monotonic() - self.map_applied_at, 3),
            "maps_applied": self.maps_applied, "map_points": int(len(core.stack.omap.points)),
            "plans": core.counts.get("plans", 0)}}
        if pose is not None:
            snap["pose"] = (pose.time, pose.pos_ned, pose.vel_ned, pose.q_wxyz)
        plan = out.plan if out is not None else None
        if plan is not None and (plan is not self._last_plan or now >= self._plan_again):
            self._last_plan, self._plan_again = plan, now + PLAN_REPEAT_S
            tr = plan.trajectory
            ts = tr.times(0.1)
            snap["plan"] = (now, ts, tr.sample(ts)[0])
        if out is not None and out.region is not None and out.region_fresh:
            snap["corridor"] = (now, out.region.A, out.region.b, None)
        return snap

    def _hand_over(self, snap: dict) -> None:
        try:
            self._outbox.get_nowait()  # the newest wins
        except queue.Empty:
            pass
        self._outbox.put_nowait(snap)

    # ------------------------------------------------------------------ the publisher
    def _publish_loop(self) -> None:
        b = self.bridge
        while not self._stop.is_set():
            self._watch()
            try:
                snap = self._outbox.get(timeout=0.2)
            except queue.Empty:
                continue
            b.publish_state(snap["state"])
            if "pose" in snap:
                b.publish_pose(*snap["pose"])
            if "plan" in snap:
                b.publish_plan(*snap["plan"])
            if "corridor" in snap:
                b.publish_corridor(*snap["corridor"])

    def _watch(self) -> None:
        """Explain a refused session (a client) or a session with no link (a peer whose connect
        endpoints never answer); clear the explanation once linked."""
        b, t = self.bridge, time.monotonic()
        linked = b.ready.is_set() and b.stats.peers + b.stats.routers > 0
        if linked or (b.ready.is_set() and not self.cfg.zenoh.connect):
            self._unlinked_since, self.refusal = None, ""
            return
        if b.ready.is_set():
            self._unlinked_since = self._unlinked_since or t
            if t - self._unlinked_since < UNLINKED_S:
                return
        elif not b.stats.open_error:
            return
        if t - self._explained_at >= EXPLAIN_EVERY_S:
            self._explained_at = t
            self.refusal = explain_refusal(self._zconfig)

    def close(self) -> None:
        self._stop.set()
        self._publisher.join(timeout=1.0)
        self.bridge.close()
        self.updater.close()
