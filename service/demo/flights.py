"""One demo flight as a user deploys it: ``tacguide sitl`` and ``tacguide run`` as separate
processes over loopback UDP on a free port, judged afterwards from their recordings.

    daemon_map(world_file, scene_dir) -> (daemon flags, publisher command)
                       the daemon's map comes only over zenoh, from ``tacguide publish-map``
    fly(scene, kind, cover, scene_dir, world_file, timeout_s) -> Flown
                       writes scene_dir/{kind}.tlog, sitl-{kind}.log, daemon-{kind}.log,
                       publish-{kind}.log

Order: the daemon (listening on a zenoh port), then the publisher once the daemon's session is
open, then the SITL once the daemon has logged its first map: the vehicle never meets a daemon
without obstacles. The daemon warms up while the SITL compiles; the SITL refuses to arm until
its kernels are ready. The flight ends at the daemon's "mission
done" (it holds at the goal), a failsafe, or the timeout; the daemon then gets SIGTERM (it holds
0.3 s and exits 0), then the SITL (its status lines carry the collision count).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from service.demo.scenes import Scene

REPO = Path(__file__).resolve().parents[2]
VEHICLE = "demo"
DEBUG_CONFIG = ('[log]\nlevel = "debug"  # the per-second tick figures the metrics read\n'
                '[live]\nrecord = false  # the MCAP went with the tlog folder; its worker cost '
                'ticks\n')


@dataclass(frozen=True)
class Flown:
    kind: str
    tlog: Path
    sitl_log: Path
    daemon_log: Path
    outcome: str  # "done", "failsafe", "landing", "timeout", "exited"
    wall_s: float


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def daemon_map(world_file: Path, scene_dir: Path) -> tuple[list[str], list[str]]:
    """How the daemon gets its obstacles: over zenoh only, as a mapping node would send them.

    Returns the daemon's flags and the publisher's. The daemon's world file
    (``daemon-world.json``) keeps the bounds, start, goals and mocap frame and drops every
    obstacle (a walled room's walls too); ``map.npy`` holds the full world's surfaces as the
    guidance would sample them (every box, and the walled room's faces, every 0.05 m), and
    ``tacguide publish-map`` sends it once a second on the daemon's default map key."""
    from guidance.obstacle_map import ObstacleMap

    data = json.loads(world_file.read_text())
    bare = {**data, "name": f"{data['name']}_no_obstacles", "obstacles": [], "walls": False,
            "description": f"{data['name']} without its obstacles: they come over zenoh"}
    daemon_world = scene_dir / "daemon-world.json"
    _atomic(daemon_world, lambda f: f.write(json.dumps(bare, indent=1).encode() + b"\n"))
    from common.world import load_world

    points = ObstacleMap.from_world(load_world(world_file), surface_spacing=0.05).points
    cloud = scene_dir / "map.npy"
    _atomic(cloud, lambda f: np.save(f, points.astype(np.float32)))
    zport = free_port_tcp()
    daemon = ["--world", str(daemon_world), "--zenoh-listen", f"tcp/127.0.0.1:{zport}",
              "--vehicle", VEHICLE]
    publisher = ["publish-map", "--file", str(cloud), "--vehicle", VEHICLE, "--connect",
                 f"tcp/127.0.0.1:{zport}", "--rate", "1", "--count", "0"]
    return daemon, publisher


def _atomic(path: Path, write) -> None:
    """Write through a private file and rename: the two flights of a scene share these."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{threading.get_ident()}")
    with open(tmp, "wb") as f:
        write(f)
    tmp.replace(path)


def free_port_tcp() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _cli(args: list[str], **kw) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(REPO)] + ([os.environ["PYTHONPATH"]] if os.environ.get("PYTHONPATH") else []))}
    return subprocess.Popen([sys.executable, "-m", "service.cli", *args], cwd=REPO, env=env,
                            stdin=subprocess.DEVNULL, **kw)


def _wait_event(log: Path, daemon: subprocess.Popen, text: str, deadline: float) -> bool:
    while time.monotonic() < deadline and daemon.poll() is None:
        if text in log.read_text():
            return True
        time.sleep(0.1)
    return False


def _outcome(text: str) -> str | None:
    for line in text.splitlines():
        try:
            e = json.loads(line[line.find("{"):])
        except ValueError:
            continue
        if e.get("event") != "state":
            continue
        if "mission done" in e.get("reason", ""):
            return "done"
        if e.get("to") in ("failsafe", "landing", "done"):
            return e["to"]  # given up: the vehicle left OFFBOARD, or a stale pose landed it
    return None


def _stop(p: subprocess.Popen, sig=signal.SIGTERM, wait_s: float = 5.0) -> None:
    if p.poll() is None:
        p.send_signal(sig)
        try:
            p.wait(timeout=wait_s)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(timeout=5)


def fly(scene: Scene, kind: str, cover: str, scene_dir: Path, world_file: Path,
        timeout_s: float) -> Flown:
    t0 = time.monotonic()
    port = free_port()
    sitl_log, daemon_log = scene_dir / f"sitl-{kind}.log", scene_dir / f"daemon-{kind}.log"
    tlog_dir = scene_dir / f".tlog-{kind}"
    shutil.rmtree(tlog_dir, ignore_errors=True)
    config = scene_dir / "daemon.toml"
    config.write_text(DEBUG_CONFIG)
    goal = ",".join(f"{v:g}" for v in _goal(world_file, scene.goal_name))
    flags, publisher = daemon_map(world_file, scene_dir)
    procs: list[subprocess.Popen] = []
    outcome = "timeout"
    with open(sitl_log, "w") as s_out, open(daemon_log, "w") as d_err, \
            open(scene_dir / f"publish-{kind}.log", "w") as p_out:
        try:
            daemon = _cli(["run", *flags, "--goal", goal, "--cover", cover, "--mavlink",
                           f"udpout:127.0.0.1:{port}", "--log-dir", str(tlog_dir),
                           "--config", str(config)], stdout=subprocess.DEVNULL, stderr=d_err)
            procs.append(daemon)
            # the vehicle comes on the link only once the daemon has its map from zenoh
            opened = '"event":"zenoh_session","open":true'
            if _wait_event(daemon_log, daemon, opened, t0 + timeout_s):
                procs.append(_cli(publisher, stdout=p_out, stderr=subprocess.STDOUT))
            if _wait_event(daemon_log, daemon, '"event":"map"', t0 + timeout_s):
                procs.append(_cli(["sitl", "--world", str(world_file), "--mavlink",
                                   f"udpin:127.0.0.1:{port}"], stdout=s_out,
                                  stderr=subprocess.STDOUT))
            else:
                outcome = "no map"
            while outcome == "timeout" and time.monotonic() - t0 < timeout_s:
                time.sleep(0.2)
                found = _outcome(daemon_log.read_text())
                if found is not None:
                    outcome = found
                    break
                if daemon.poll() is not None:
                    outcome = "exited"
                    break
            if outcome == "done":
                time.sleep(1.0)  # a moment of hold at the goal, in the record
            _stop(daemon)
        finally:
            for p in reversed(procs):
                _stop(p)
    tlogs = sorted(tlog_dir.glob("*.tlog"))
    tlog = scene_dir / f"{kind}.tlog"
    if tlogs:
        tlogs[-1].replace(tlog)
    shutil.rmtree(tlog_dir, ignore_errors=True)
    return Flown(kind, tlog, sitl_log, daemon_log, outcome, time.monotonic() - t0)


def _goal(world_file: Path, goal_name: str):
    from common.world import load_world

    return load_world(world_file).goal(goal_name)
