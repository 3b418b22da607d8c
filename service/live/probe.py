"""A minimal Foxglove WebSocket viewer, for the live view's tests and benchmark: the
``websockets`` package's sans-I/O ClientProtocol over a plain socket (an implementation
independent of the server's), so the caller decides when it reads, or never does, and when the
socket dies. ``websockets`` is a dev dependency: import this module only from tests/benchmarks.

    c = Client(port); c.subscribe(topics=None); c.pump(timeout); c.decoded(topic); c.reset()
    v = Viewer(port, topics)   the same in a spawned process (its reading takes no GIL of ours)
"""

from __future__ import annotations

import base64
import json
import multiprocessing
import socket
import struct
import time

from mcap.records import Schema
from mcap_protobuf.decoder import DecoderFactory
from websockets.client import ClientProtocol
from websockets.frames import Opcode
from websockets.http11 import Response
from websockets.uri import parse_uri

SUBPROTOCOL = "foxglove.sdk.v1"  # the SDK's name for foxglove.websocket.v1 (same protocol)
WAIT_S = 5.0  # s: any single wait on a socket
MESSAGE_DATA = 0x01  # server binary opcode: subscription id u32, log time u64 ns, payload


class ProbeError(RuntimeError):
    """The viewer could not connect or subscribe; the message says which step."""


class Client:
    """A Foxglove WebSocket client on websockets' sans-I/O ClientProtocol over a plain socket,
    so a test decides when it reads (or never does) and when the socket dies."""

    def __init__(self, port: int, rcvbuf: int | None = None):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        if rcvbuf:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
        self.sock.settimeout(WAIT_S)
        self.sock.connect(("127.0.0.1", port))
        self.ws = ClientProtocol(parse_uri(f"ws://127.0.0.1:{port}/"), subprotocols=[SUBPROTOCOL],
                                 max_size=None)
        self.ws.send_request(self.ws.connect())
        self.channels: dict[int, dict] = {}
        self.messages: list[tuple[str, int, bytes]] = []  # (topic, log time ns, payload)
        self._subs: dict[int, str] = {}
        self._flush()
        deadline = time.monotonic() + WAIT_S
        while not self.channels and time.monotonic() < deadline:
            self.pump(0.2)
        if not self.channels:
            raise ProbeError(f"127.0.0.1:{port}: no channel advertised within {WAIT_S} s")

    def _flush(self) -> None:
        for data in self.ws.data_to_send():
            if data:
                self.sock.sendall(data)

    def pump(self, timeout: float) -> bool:
        """Read what arrived within ``timeout``; False once the connection is over."""
        self.sock.settimeout(timeout)
        try:
            data = self.sock.recv(1 << 20)
        except TimeoutError:
            return True
        except OSError:
            return False
        if not data:
            return False
        self.ws.receive_data(data)
        for ev in self.ws.events_received():
            if isinstance(ev, Response):
                if ev.status_code != 101:
                    raise ProbeError(f"handshake refused: HTTP {ev.status_code}")
            elif ev.opcode is Opcode.TEXT:
                msg = json.loads(ev.data)
                if msg["op"] == "advertise":
                    self.channels.update({c["id"]: c for c in msg["channels"]})
            elif ev.opcode is Opcode.BINARY and ev.data[0] == MESSAGE_DATA:
                sub, t_ns = struct.unpack_from("<IQ", ev.data, 1)
                self.messages.append((self._subs[sub], t_ns, bytes(ev.data[13:])))
        self._flush()
        return True

    def subscribe(self, topics=None) -> None:
        subs = []
        for cid, c in self.channels.items():
            if topics is None or c["topic"] in topics:
                self._subs[cid] = c["topic"]
                subs.append({"id": cid, "channelId": cid})
        self.ws.send_text(json.dumps({"op": "subscribe", "subscriptions": subs}).encode())
        self._flush()

    def decoded(self, topic: str) -> list[tuple[int, object]]:
        c = next(c for c in self.channels.values() if c["topic"] == topic)
        if c["encoding"] == "json":
            return [(t, json.loads(p)) for tp, t, p in self.messages if tp == topic]
        schema = Schema(id=c["id"], name=c["schemaName"], encoding=c["schemaEncoding"],
                        data=base64.b64decode(c["schema"]))
        decode = DecoderFactory().decoder_for(c["encoding"], schema)
        return [(t, decode(p)) for tp, t, p in self.messages if tp == topic]

    def reset(self) -> None:
        """Die with a TCP reset (no close frame), whatever is half-way through."""
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
        self.sock.close()


def watch(port: int, topics, ready, stop, out) -> None:
    """A viewer in its own process (as Foxglove is: its reading must not take our GIL):
    subscribe, read until ``stop``, hand back what was advertised and received."""
    client = Client(port)
    client.subscribe(topics)
    ready.set()
    while not stop.is_set() and client.pump(0.05):
        pass
    out.put((client.channels, client._subs, client.messages))


class Viewer:
    """``watch`` in a spawned process; ``result()`` a Client-like record of what it saw."""

    def __init__(self, port: int, topics=None):
        mp = multiprocessing.get_context("spawn")
        self.ready, self.stop, self.out = mp.Event(), mp.Event(), mp.Queue()
        self.proc = mp.Process(target=watch, args=(port, topics, self.ready, self.stop,
                                                   self.out), daemon=True)
        self.proc.start()

    def wait_ready(self) -> None:
        if not self.ready.wait(60.0):
            raise ProbeError("the viewer process did not subscribe within 60 s")

    def result(self) -> Client:
        self.stop.set()
        channels, subs, messages = self.out.get(timeout=30.0)
        self.proc.join(5.0)
        seen = Client.__new__(Client)
        seen.channels, seen._subs, seen.messages = channels, subs, messages
        return seen
