"""The live view: the daemon's flight on the Foxglove WebSocket protocol and in an MCAP file.

    view = LiveView(world, host="127.0.0.1", port=8765, mcap_path=None | PATH, scene="...")
    view(core, now)          the runner's ``on_tick``: a snapshot into a bounded queue (full:
                             the oldest is dropped, newest wins), nothing else on the loop
    view.close()             stop the worker, finish the MCAP file, stop the server
    view.port, view.counts   the bound port; offered / published / dropped / errors
    view.busy                the worker's time per snapshot (Figures, s)

Everything the foxglove-sdk does (the protocol, per-client queues that drop the oldest message
of a slow client, the MCAP writer) runs off the loop: a worker thread turns each snapshot into
messages (service/live/scene.py), encodes each once and logs the bytes to two SDK contexts, the
server's and the recorder's. Latched topics (obstacles, map points, plan, corridor) go out when
they change, and again to the server alone when a client subscribes to them, so a recording
holds each once per change and a late viewer still sees them.

Topics (schema):
    /tf                   foxglove.FrameTransforms   world -> ned -> base_link
    /vehicle/pose         foxglove.PoseInFrame       the pose the tick used (stamped pose.time)
    /world/obstacles      foxglove.SceneUpdate       the world's boxes as cubes (latched)
    /map/points           foxglove.PointCloud        the obstacle map's points (latched)
    /guidance/plan        foxglove.SceneUpdate       the global plan, a line (latched)
    /guidance/prediction  foxglove.SceneUpdate       the MPC's x_1..x_T, a line
    /guidance/corridor    foxglove.SceneUpdate       the corridor polytope, edges + mesh (latched)
    /guidance/setpoint    foxglove.PoseInFrame       the setpoint's position and yaw
    /guidance/figures     JSON                       plots: compute, lateness, distance to cover,
                                                     the mission state
Times: every message's log time is the tick's ``now`` put on the wall clock by one offset,
taken at the first snapshot (``clock_offset_s``, written to the MCAP metadata ``tacguide``).
"""

from __future__ import annotations

import json
import threading
import time
from collections import deque
from pathlib import Path

import foxglove
import numpy as np
from foxglove.messages import FrameTransforms, PointCloud, PoseInFrame, SceneUpdate
from foxglove.websocket import ServerListener

from service.daemon.core import State
from service.daemon.schedule import Figures
from service.live import scene
from service.live.snapshot import Snapshot, take_snapshot

POLL_S = 0.02  # s between the worker's looks at the queue (a viewer sees a tick this late)
QUEUE = 16  # snapshots: 1.6 s of ticks the worker may fall behind by before any is dropped
STATES = [s.value for s in State]
FIGURES_SCHEMA = {
    "type": "object", "title": "tacguide.Figures",
    "properties": {
        "t": {"type": "number", "description": "s, the daemon's clock"},
        "compute_ms": {"type": "number"}, "late_ms": {"type": "number"},
        "distance_to_cover_m": {"type": "number", "description": "obstacle map distance field "
                                                                 "at the vehicle"},
        "state": {"type": "string"}, "state_index": {"type": "integer"},
        "reason": {"type": "string"}, "status": {"type": "string"},
        "dropped": {"type": "integer", "description": "snapshots the worker never saw"},
    },
}  # fmt: skip
TOPICS = {
    "/tf": FrameTransforms, "/vehicle/pose": PoseInFrame, "/world/obstacles": SceneUpdate,
    "/map/points": PointCloud, "/guidance/plan": SceneUpdate, "/guidance/prediction": SceneUpdate,
    "/guidance/corridor": SceneUpdate, "/guidance/setpoint": PoseInFrame,
    "/guidance/figures": None,
}  # fmt: skip
LATCHED = ("/world/obstacles", "/map/points", "/guidance/plan", "/guidance/corridor")


class LiveError(RuntimeError):
    """The live view could not start (a port in use, an MCAP path that exists); one line."""


def _channels(ctx: foxglove.Context) -> dict[str, foxglove.Channel]:
    out = {}
    for topic, cls in TOPICS.items():
        if cls is None:
            out[topic] = foxglove.Channel(topic, schema=FIGURES_SCHEMA, context=ctx)
        else:
            out[topic] = foxglove.Channel(topic, schema=cls.get_schema(),
                                          message_encoding="protobuf", context=ctx)
    return out


class _Subscriptions(ServerListener):
    """foxglove's ServerListener: a subscription to a latched topic asks for a re-send."""

    def __init__(self, view: LiveView):
        self.view = view

    def on_subscribe(self, client, channel) -> None:
        if channel.topic in LATCHED:
            self.view._ask_resend(channel.topic)


class LiveView:
    def __init__(self, world, *, host: str = "127.0.0.1", port: int = 8765, serve: bool = True,
                 mcap_path: str | Path | None = None, scene_name: str = "flight",
                 clock_offset_s: float | None = None) -> None:
        self.world, self.scene_name = world, scene_name
        self.clock_offset_s = clock_offset_s
        self.counts = {"offered": 0, "published": 0, "dropped": 0, "errors": 0}
        self.last_error: str | None = None
        self.busy = Figures()  # s the worker spent per snapshot
        self.mcap_path = None if mcap_path is None else Path(mcap_path)
        # the loop only appends to a bounded deque (atomic, drops the oldest); the worker polls
        # it. Measured: a lock shared with the worker, or waking it (a Condition, a queue), put
        # 2-10 ms tails on on_tick (docs/live_view.md, "The hand-over, measured")
        self._queue: deque[Snapshot] = deque(maxlen=QUEUE)
        self._resend: set[str] = set()
        self._stopping = False
        self._latched: dict[str, bytes] = {}
        self._last_t_ns = 0
        self._seen = {"plan": None, "region": None, "map": None, "world": False}
        self.server = self.recorder = None
        self.live = self.rec = {}
        self._contexts = []  # the SDK closes a context's channels when it is collected
        if serve:
            ctx = foxglove.Context()
            self._contexts.append(ctx)
            self.live = _channels(ctx)
            try:
                self.server = foxglove.start_server(name=f"tacguide {scene_name}", host=host,
                                                    port=port, context=ctx,
                                                    server_listener=_Subscriptions(self))
            except Exception as exc:  # the SDK raises its own error types for bind failures
                raise LiveError(f"live view: cannot serve on {host}:{port} ({exc})") from None
        if self.mcap_path is not None:
            ctx = foxglove.Context()
            self._contexts.append(ctx)
            self.rec = _channels(ctx)
            try:
                self.mcap_path.parent.mkdir(parents=True, exist_ok=True)
                self.recorder = foxglove.open_mcap(self.mcap_path, context=ctx)
            except Exception as exc:
                self.close()
                raise LiveError(f"live view: cannot record to {self.mcap_path} ({exc})") from None
        self._thread = threading.Thread(target=self._work, name="live-view", daemon=True)
        self._thread.start()

    @property
    def port(self) -> int | None:
        return None if self.server is None else self.server.port

    # ------------------------------------------------------------------ on the loop
    def __call__(self, core, now: float) -> None:
        """``on_tick(core, now)``: take the snapshot and hand it over; never blocks on I/O."""
        self.offer(take_snapshot(core, now))

    def offer(self, snap: Snapshot) -> None:
        if len(self._queue) == QUEUE:
            self.counts["dropped"] += 1
        self._queue.append(snap)
        self.counts["offered"] += 1

    def _ask_resend(self, topic: str) -> None:
        self._resend.add(topic)

    # ------------------------------------------------------------------ the worker
    def _work(self) -> None:
        while True:
            time.sleep(POLL_S)
            stopping = self._stopping
            snaps = []
            while self._queue:
                snaps.append(self._queue.popleft())
            resend = set()
            while self._resend:
                resend.add(self._resend.pop())
            try:
                for i, snap in enumerate(snaps):  # behind: the pose of each, the rest of the last
                    t0 = time.perf_counter()
                    self._publish(snap, full=i == len(snaps) - 1)
                    self.busy.add(time.perf_counter() - t0)
                    self.counts["published"] += 1
                for topic in resend:
                    if topic in self._latched and topic in self.live:
                        self.live[topic].log(self._latched[topic], log_time=self._last_t_ns)
            except Exception as exc:  # a drawing bug must never reach the flight: count it
                self.counts["errors"] += 1
                self.last_error = f"{type(exc).__name__}: {exc}"
            if stopping and not snaps:
                return

    def _emit(self, topic: str, msg, t_ns: int, latched: bool = False) -> None:
        data = json.dumps(msg).encode() if isinstance(msg, dict) else msg.encode()
        if latched:
            self._latched[topic] = data
        for chans in (self.live, self.rec):
            if chans:
                chans[topic].log(data, log_time=t_ns)
        time.sleep(0)  # hand the GIL to the loop now if it waits, not after the 5 ms interval

    def _publish(self, s: Snapshot, full: bool = True) -> None:
        if self.clock_offset_s is None:
            self.clock_offset_s = time.time() - s.now
            if self.recorder is not None:
                self.recorder.write_metadata("tacguide", {
                    "scene": self.scene_name, "clock_offset_s": repr(self.clock_offset_s)})
        t_ns = self._ns(s.now)
        self._last_t_ns = t_ns
        if s.pos_ned is not None:
            pose_ns = self._ns(s.pose_t)
            self._emit("/tf", scene.transforms(s.pos_ned, s.q_wxyz, t_ns), t_ns)
            self._emit("/vehicle/pose", scene.pose_in_frame(s.pos_ned, s.q_wxyz, pose_ns), t_ns)
        if s.setpoint_ned is not None:
            q = scene.yaw_quaternion(s.setpoint_yaw)
            self._emit("/guidance/setpoint", scene.pose_in_frame(s.setpoint_ned, q, t_ns), t_ns)
        self._emit("/guidance/figures", self._figures(s), t_ns)
        if full:
            self._publish_scene(s, t_ns)

    def _publish_scene(self, s: Snapshot, t_ns: int) -> None:
        seen = self._seen
        if not seen["world"]:
            self._emit("/world/obstacles", scene.obstacles(self.world, t_ns), t_ns, latched=True)
            seen["world"] = True
        if seen["map"] != s.map_version:
            seen["map"] = s.map_version
            self._emit("/map/points", scene.point_cloud(s.omap.points, t_ns), t_ns, latched=True)
        if s.plan is not None and s.plan is not seen["plan"] and s.plan.trajectory is not None:
            seen["plan"] = s.plan
            tr = s.plan.trajectory
            pts = tr.sample(tr.times(0.05))[0]
            self._emit("/guidance/plan", scene.line("plan", pts, scene.BLUE, t_ns), t_ns, True)
        if s.pred_ned is not None:
            pts = np.vstack([s.pos_ned, s.pred_ned]) if s.pos_ned is not None else s.pred_ned
            self._emit("/guidance/prediction", scene.line("mpc", pts, scene.ORANGE, t_ns, 0.03),
                       t_ns)
        r = s.region
        if r is not None and r is not seen["region"] and r.ok:
            seen["region"] = r
            self._emit("/guidance/corridor", scene.corridor(r.A, r.b, r.position, t_ns), t_ns,
                       latched=True)

    def _figures(self, s: Snapshot) -> dict:
        fig = {"t": s.now, "state": s.state, "state_index": STATES.index(s.state),
               "reason": s.reason, "status": s.status or "", "dropped": self.counts["dropped"]}
        if s.compute_s is not None:
            fig["compute_ms"] = s.compute_s * 1e3
        if s.late_s is not None:
            fig["late_ms"] = s.late_s * 1e3
        if s.pos_ned is not None:
            d = float(s.omap.distance_at(s.pos_ned)[0])
            if np.isfinite(d):
                fig["distance_to_cover_m"] = d
        return fig

    def _ns(self, t: float) -> int:
        return int(round((t + self.clock_offset_s) * 1e9))

    # ------------------------------------------------------------------ the end
    def close(self, timeout: float = 2.0) -> None:
        """Publish what is in the box, then stop; idempotent."""
        self._stopping = True
        thread = getattr(self, "_thread", None)
        if thread is not None and thread.is_alive():
            thread.join(timeout)
        if self.recorder is not None:
            self.recorder.close()
            self.recorder = None
        if self.server is not None:
            self.server.stop()
            self.server = None
