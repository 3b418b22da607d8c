"""One demo flight as a user deploys it: ``tacguide sitl`` and ``tacguide run`` as separate
processes over loopback UDP on a free port, judged afterwards from their recordings.

    daemon_map(world_file, scene_dir) -> (flags, feeders)
                       how the daemon gets its map (the one switch: today the full world file)
    fly(scene, kind, cover, scene_dir, timeout_s) -> Flown
                       writes scene_dir/{kind}.tlog, sitl-{kind}.log, daemon-{kind}.log

The SITL and the daemon start together: the daemon waits for the link and its own warm-up, the
SITL refuses to arm until its kernels are compiled. The flight ends at the daemon's "mission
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
import time
from dataclasses import dataclass
from pathlib import Path

from service.demo.scenes import Scene

REPO = Path(__file__).resolve().parents[2]
DEBUG_CONFIG = '[log]\nlevel = "debug"  # the per-second tick figures the metrics read\n'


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


def daemon_map(world_file: Path, scene_dir: Path) -> tuple[list[str], list[list[str]]]:
    """The daemon's map flags and the commands of the processes that feed it its map."""
    return ["--world", str(world_file)], []


def _cli(args: list[str], **kw) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(REPO)] + ([os.environ["PYTHONPATH"]] if os.environ.get("PYTHONPATH") else []))}
    return subprocess.Popen([sys.executable, "-m", "service.cli", *args], cwd=REPO, env=env,
                            stdin=subprocess.DEVNULL, **kw)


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
    flags, feeders = daemon_map(world_file, scene_dir)
    procs: list[subprocess.Popen] = []
    outcome = "timeout"
    with open(sitl_log, "w") as s_out, open(daemon_log, "w") as d_err:
        try:
            procs.append(_cli(["sitl", "--world", str(world_file), "--mavlink",
                               f"udpin:127.0.0.1:{port}"], stdout=s_out,
                              stderr=subprocess.STDOUT))
            for cmd in feeders:
                procs.append(_cli(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
            daemon = _cli(["run", *flags, "--goal", goal, "--cover", cover, "--mavlink",
                           f"udpout:127.0.0.1:{port}", "--log-dir", str(tlog_dir),
                           "--config", str(config)], stdout=subprocess.DEVNULL, stderr=d_err)
            procs.append(daemon)
            while time.monotonic() - t0 < timeout_s:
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
