"""What the zenoh process and security tests share (loopback only, every wait bounded):

    certificates(folder) -> Certs   a CA, a server certificate it signs (IP 127.0.0.1 and
                                    localhost, X.509 v3 as rustls wants) and a second, unrelated
                                    CA, made with the openssl CLI (the cryptography package is
                                    not installed here); pytest.skip with the reason if neither
    json5(path, obj) -> str         a zenoh configuration file (JSON is JSON5)
    Router(port, config=None)       ``tacguide zenoh-router`` as a process, ready on return;
                                    .kill() (SIGKILL), .stop() (SIGTERM, its exit code)
    Bus(endpoint, vehicle)          the test's zenoh client: state, plan, acks recorded
    client_toml(path, port, vehicle) a daemon configuration: a zenoh client of the router
    daemon_client(tmp, mav, zport, vehicle, goal)  ``tacguide run`` so configured, flying the
                                    SITL at udpin ``mav`` to ``goal``, its tlog in ``tmp``
    ros_cloud, box_surface          a PointCloud2 as rosbags serialises it; a box's surface
    tlog_positions(folder)          LOCAL_POSITION_NED (K, 3) of the daemon's tlog there
    shut(daemon, bus, *procs)       print the daemon's log (pytest shows it on failure), close
"""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import zenoh
from rosbags.typesys import Stores, get_typestore

from tests.service.test_daemon_process import Proc, stop_all

TS = get_typestore(Stores.ROS2_HUMBLE)
PC2 = "sensor_msgs/msg/PointCloud2"


@dataclass(frozen=True)
class Certs:
    ca: Path
    server_cert: Path
    server_key: Path
    other_ca: Path  # a CA that signed nothing of ours: a client trusting only it must refuse


def _openssl(*args: str, cwd: Path) -> None:
    subprocess.run(["openssl", *args], cwd=cwd, check=True, capture_output=True, timeout=30)


def _ca(folder: Path, name: str) -> None:
    _openssl("req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1",
             "-nodes", "-keyout", f"{name}.key", "-out", f"{name}.pem", "-days", "2",
             "-subj", f"/CN={name}", "-addext", "basicConstraints=critical,CA:TRUE",
             "-addext", "keyUsage=critical,keyCertSign,cRLSign", cwd=folder)


def certificates(folder: Path) -> Certs:
    if shutil.which("openssl") is None:
        pytest.skip("neither the cryptography package nor the openssl CLI is available")
    folder.mkdir(parents=True, exist_ok=True)
    _ca(folder, "ca")
    _ca(folder, "other_ca")
    _openssl("req", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes",
             "-keyout", "server.key", "-out", "server.csr", "-subj", "/CN=localhost", cwd=folder)
    (folder / "ext.cnf").write_text("subjectAltName=IP:127.0.0.1,DNS:localhost\n"
                                    "basicConstraints=CA:FALSE\n"
                                    "extendedKeyUsage=serverAuth,clientAuth\n")
    _openssl("x509", "-req", "-in", "server.csr", "-CA", "ca.pem", "-CAkey", "ca.key",
             "-CAcreateserial", "-out", "server.pem", "-days", "2", "-extfile", "ext.cnf",
             cwd=folder)
    return Certs(folder / "ca.pem", folder / "server.pem", folder / "server.key",
                 folder / "other_ca.pem")


def json5(path: Path, obj: dict) -> str:
    path.write_text(json.dumps(obj, indent=1))
    return str(path)


class Router:
    """``tacguide zenoh-router`` listening on ``endpoint`` (tcp/127.0.0.1:PORT by default)."""

    def __init__(self, port: int, config: str | None = None, endpoint: str | None = None,
                 timeout: float = 30.0):
        self.endpoint = endpoint or f"tcp/127.0.0.1:{port}"
        args = ["zenoh-router", "--listen", self.endpoint, "--status-every", "0.2"]
        self.proc = Proc(args + (["--config", config] if config else []))
        self.proc.wait_for(lambda s: "zenoh-router: ready" in s, timeout)

    def kill(self) -> None:
        self.proc.p.kill()
        self.proc.p.wait(timeout=5)

    def stop(self, timeout: float = 5.0) -> int:
        if self.proc.p.poll() is None:
            self.proc.p.send_signal(signal.SIGTERM)
        return self.proc.p.wait(timeout=timeout)


def ros_cloud(points: np.ndarray, frame_id: str = "tacguide_ned") -> bytes:
    """A PointCloud2 (x, y, z float32) as rosbags serialises it, encapsulation header included."""
    rec = np.asarray(points).astype("<f4")
    PF, HEADER, TIME = (TS.types[k] for k in ("sensor_msgs/msg/PointField",
                                              "std_msgs/msg/Header", "builtin_interfaces/msg/Time"))
    msg = TS.types[PC2](
        header=HEADER(stamp=TIME(sec=1, nanosec=0), frame_id=frame_id), height=1,
        width=len(rec), fields=[PF(name=n, offset=4 * i, datatype=7, count=1)
                                for i, n in enumerate("xyz")],
        is_bigendian=False, point_step=12, row_step=12 * len(rec),
        data=np.frombuffer(rec.tobytes(), np.uint8), is_dense=True)
    return bytes(TS.serialize_cdr(msg, PC2))


def box_surface(lo, hi, spacing=0.05) -> np.ndarray:
    from guidance.obstacle_map import sample_box_surface

    return sample_box_surface(np.asarray(lo, float), np.asarray(hi, float), spacing)


def client_toml(path: Path, port: int, vehicle: str, extra: str = "") -> str:
    """A daemon configuration whose zenoh session is a client of the router at ``port``."""
    path.write_text(f'[zenoh]\nenabled = true\nmode = "client"\nvehicle = "{vehicle}"\n'
                    f'connect = ["tcp/127.0.0.1:{port}"]\n{extra}')
    return str(path)


def daemon_client(tmp: Path, mav_port: int, zport: int, vehicle: str, goal) -> Proc:
    return Proc(["run", "--world", "lwall_cage", "--goal", ",".join(map(str, goal)),
                 "--mavlink", f"udpout:127.0.0.1:{mav_port}", "--log-dir", str(tmp),
                 "--config", client_toml(Path(tmp) / "z.toml", zport, vehicle)],
                stderr_to_stdout=False)


class Bus:
    """The test's zenoh session, a client of ``endpoint``: the daemon's state, plans and goal
    acks as they arrive (zenoh's threads append; the test reads)."""

    def __init__(self, endpoint: str, vehicle: str):
        from service.zenoh_session import session_config

        self.s = zenoh.open(session_config(connect=[endpoint]))
        self.v = vehicle
        self.state: list[dict] = []
        self.acks: list[dict] = []
        self.plans: list[dict] = []
        self._subs = [self.s.declare_subscriber(f"tacguide/{vehicle}/{key}", self._into(out))
                      for key, out in (("plan", self.plans), ("state", self.state),
                                       ("goal/ack", self.acks))]

    @staticmethod
    def _into(out: list):
        return lambda smp: out.append(json.loads(smp.payload.to_bytes()))

    def put(self, key: str, payload: bytes) -> None:
        self.s.put(f"tacguide/{self.v}/{key}", payload)

    def wait(self, cond, timeout: float, what: str):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            v = cond()
            if v:
                return v
            time.sleep(0.02)
        raise AssertionError(f"timed out waiting for {what}")

    def latest(self, pred=lambda s: True):
        """The newest state that matches ``pred`` (None: none yet)."""
        return next((s for s in reversed(self.state) if pred(s)), None)

    def close(self):
        for s in self._subs:
            s.undeclare()
        self.s.close()


def tlog_positions(folder: Path) -> np.ndarray:
    """The vehicle's LOCAL_POSITION_NED stream (K, 3) from the one tlog in ``folder``."""
    from pymavlink import mavutil

    (tlog,) = Path(folder).glob("*.tlog")
    log = mavutil.mavlink_connection(str(tlog))
    pos = []
    while (m := log.recv_match(type="LOCAL_POSITION_NED")) is not None:
        pos.append([m.x, m.y, m.z])
    return np.array(pos).reshape(-1, 3)


def shut(daemon, bus, *procs) -> None:
    """End of a flight test: the daemon's log printed (shown when the test fails), the bus
    closed, every process (Proc or Router) stopped."""
    if daemon is not None:
        daemon.drain()
        print("\n".join(x for x in daemon.all if "figures" not in x and "stall" not in x))
    if bus is not None:
        bus.close()
    stop_all(daemon, *procs)
