"""The asyncio UDP adapter around ``sitl.simulator.Simulator`` (all the SITL's I/O is here).

Links are spelled as pymavlink and MAVSDK spell them:
    udpout:HOST:PORT   we send to HOST:PORT from an ephemeral port and take replies there
                       (PX4 SITL's 14550-style link to a ground station listening with udpin)
    udpin:HOST:PORT    we listen on HOST:PORT and answer whoever sends to us
Several --mavlink links see one vehicle; the Vicon stream goes to one udpout destination.
Pacing: sim time = speed x wall time since start (real time at speed 1). The loop sleeps until
the earlier of the simulator's next timer (mapped to wall time by the speed) and the next
datagram; each turn advances the simulator to now, delivers what arrived, and sends what it
produced (it advances at most MAX_ADVANCE_S per turn, so I/O stays responsive when behind).
Start-up: the sockets open and the vehicle heartbeats at once in MAV_STATE_BOOT while a worker
thread compiles its numba kernels (``Simulator.warm_up``; the loop never calls a kernel until
then), and a progress line is printed each second; then STANDBY. A one-line status is printed
every wall second. ``stop`` (set by the command's SIGINT/SIGTERM handlers) ends it.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import functools
import ipaddress
import math
import re
import socket
import sys
import threading
from collections.abc import Callable
from dataclasses import dataclass

from sitl.simulator import BOOT_REASON, Simulator, VehicleParts

MAX_ADVANCE_S = 0.05  # sim seconds advanced per turn at most, so I/O stays responsive
STATUS_PERIOD_S = 1.0  # wall seconds between status lines


class UrlError(ValueError):
    """A --mavlink / --mocap URL that is not udpout:HOST:PORT or udpin:HOST:PORT."""


@dataclass(frozen=True)
class UdpUrl:
    mode: str  # "udpout" or "udpin"
    host: str
    port: int

    def __str__(self) -> str:
        return f"{self.mode}:{self.host}:{self.port}"


_URL = re.compile(r"^(?P<mode>[a-z]+):(?://)?(?P<host>[^:/]*):(?P<port>[^:]*)$")


def parse_udp_url(text: str, what: str = "--mavlink", allow=("udpout", "udpin")) -> UdpUrl:
    """``udpout:HOST:PORT`` / ``udpin:HOST:PORT`` (pymavlink), or with ``//`` (MAVSDK 2).

    An empty udpin host (MAVSDK's ``udpin://:14540``) listens on every interface.
    """
    spelled = " or ".join(f"{m}:HOST:PORT" for m in allow)
    m = _URL.match(text)
    if m is None or m["mode"] not in allow or (not m["host"] and m["mode"] != "udpin"):
        raise UrlError(f"{what} {text!r}: expected {spelled} (e.g. {allow[0]}:127.0.0.1:14550)")
    try:
        port = int(m["port"])
    except ValueError:
        raise UrlError(f"{what} {text!r}: port {m['port']!r} is not a number") from None
    if not 0 < port < 65536:
        raise UrlError(f"{what} {text!r}: port {port} outside 1..65535")
    return UdpUrl(m["mode"], m["host"] or "0.0.0.0", port)


def resolve(url: UdpUrl) -> tuple[str, int]:
    """The IPv4 address of the URL's host (raises UrlError if it does not resolve)."""
    try:
        return socket.gethostbyname(url.host), url.port
    except OSError:
        raise UrlError(f"{url}: host {url.host!r} does not resolve to an IPv4 address") from None


class _Datagrams(asyncio.DatagramProtocol):
    def __init__(self, on_datagram: Callable[[bytes, tuple], None]):
        self.on_datagram = on_datagram
        self.errors = 0

    def datagram_received(self, data: bytes, addr) -> None:
        self.on_datagram(data, addr[:2])

    def error_received(self, exc: Exception) -> None:
        self.errors += 1  # e.g. ICMP port unreachable while nobody listens on a udpout port


def _local_for(ip: str) -> tuple[str, int]:
    return ("127.0.0.1", 0) if ipaddress.ip_address(ip).is_loopback else ("0.0.0.0", 0)


@dataclass
class RunSummary:
    sim_time: float
    wall_time: float
    received: int
    sent: int
    mocap_sent: int
    ready_after: float | None = None  # wall s from the loop's start to STANDBY (None: never)


def _prepare_in_thread(sim: Simulator, wake: Callable[[], None]) -> concurrent.futures.Future:
    """The simulator's slow half (a deferred vehicle: ``prepare_vehicle``, else ``warm_up``)
    in a daemon thread (a SIGTERM mid-compile need not wait for it); resolves to the parts to
    attach (or None); ``wake`` is called when it ends. Numba's compiler holds the GIL but
    Python hands it over every switch interval (5 ms), so the loop thread keeps its 1 Hz
    heartbeat (measured: benchmarks/bench_sitl_live.py, max heartbeat gap while compiling)."""
    done: concurrent.futures.Future = concurrent.futures.Future()

    def work() -> None:
        try:
            done.set_result(sim.prepare_vehicle() if sim.physics is None else sim.warm_up())
        except BaseException as exc:  # re-raised in the loop
            done.set_exception(exc)
        wake()

    threading.Thread(target=work, name="sitl-warm-up", daemon=True).start()
    return done


async def run_sitl(sim: Simulator, mavlink: list[UdpUrl], mocap: UdpUrl | None = None,
                   speed: float = 1.0, duration: float | None = None,
                   stop: asyncio.Event | None = None,
                   status: Callable[[str], None] | None = None) -> RunSummary:
    """Run until ``stop`` is set or sim time reaches ``duration`` [s]; closes every socket.
    A simulator not yet warmed boots on the link (MAV_STATE_BOOT) while it compiles."""
    if not speed > 0:
        raise ValueError(f"speed: expected > 0, got {speed}")
    loop = asyncio.get_running_loop()
    stop = stop or asyncio.Event()
    say = status or (lambda line: print(line, file=sys.stderr, flush=True))
    inbox: list[tuple[bytes, tuple]] = []
    woke = asyncio.Event()
    transports: list[asyncio.DatagramTransport] = []
    mocap_t = None
    counts = {"rx": 0, "tx": 0, "mocap": 0}

    def on_datagram(index: int):
        def handle(data: bytes, addr: tuple) -> None:
            inbox.append((data, (index, addr)))
            woke.set()
        return handle

    def wake_threadsafe() -> None:
        try:
            loop.call_soon_threadsafe(woke.set)
        except RuntimeError:  # the loop has already closed (stopped mid-compile)
            pass

    async def open_socket(url: UdpUrl, factory, local_addr):
        try:
            t, _ = await loop.create_datagram_endpoint(factory, local_addr=local_addr,
                                                       family=socket.AF_INET)
        except OSError as exc:
            raise UrlError(f"{url}: cannot open a UDP socket ({exc.strerror or exc})") from None
        return t

    async def relay_stop() -> None:
        await stop.wait()
        woke.set()

    relay = loop.create_task(relay_stop())
    warming = None
    try:
        for i, url in enumerate(mavlink):
            addr = resolve(url)
            factory = functools.partial(_Datagrams, on_datagram(i))
            if url.mode == "udpout":
                transports.append(await open_socket(url, factory, _local_for(addr[0])))
                sim.add_mavlink_peer((i, addr))
            else:
                transports.append(await open_socket(url, factory, addr))
        mocap_t, mocap_addr = None, None
        if mocap is not None:
            mocap_addr = resolve(mocap)
            mocap_t = await open_socket(mocap, lambda: _Datagrams(lambda d, a: None),
                                        _local_for(mocap_addr[0]))
        wall0 = loop.time()
        ready_after = 0.0 if sim.warmed else None
        if not sim.warmed:
            if not sim.booting:
                sim.hold_boot(BOOT_REASON)
            warming = _prepare_in_thread(sim, wake_threadsafe)
            say("tacguide sitl: starting: on the link (MAV_STATE_BOOT), compiling the flight "
                "kernels (numba; ~20 s on a cold cache, ~1 s warm); arming refused until ready")
        last_status, last_status_sim, last_ev = wall0, sim.time, 0
        while not stop.is_set():
            target = (loop.time() - wall0) * speed
            if duration is not None:
                target = min(target, duration)
            sim.advance(min(target, sim.time + MAX_ADVANCE_S))
            batch, inbox[:] = list(inbox), []
            for data, peer in batch:  # stamped now: after the advance, not before it
                sim.receive_mavlink(data, peer)
            counts["rx"] += len(batch)
            if warming is not None and warming.done():
                parts: VehicleParts | None = warming.result()  # a failure ends the run with it
                warming, ready_after = None, loop.time() - wall0
                sim.end_boot(f"Ready: flight kernels compiled in {ready_after:.1f} s", parts)
                say(f"tacguide sitl: ready after {ready_after:.1f} s (kernels compiled)")
            for data, (index, addr) in sim.mavlink_datagrams():
                transports[index].sendto(data, addr)
                counts["tx"] += 1
            # taken every turn, sent or not: frames left in the simulator's delay line with no
            # --mocap destination grew it by ~21 kB/s for good (benchmarks/bench_soak.py)
            for data in sim.mocap_datagrams():
                if mocap_t is not None:
                    mocap_t.sendto(data, mocap_addr)
                    counts["mocap"] += 1
            now = loop.time()
            if now - last_status >= STATUS_PERIOD_S:
                ev = sim.endpoint.vision.valid
                say(status_line(sim, (sim.time - last_status_sim) / (now - last_status), counts,
                                booting_for=None if warming is None else now - wall0,
                                ev_hz=(ev - last_ev) / max(sim.time - last_status_sim, 1e-9)))
                last_status, last_status_sim, last_ev = now, sim.time, ev
            if duration is not None and sim.time >= duration - 0.5 * sim.dt:
                break
            if sim.time < target - sim.dt:  # behind (the advance was capped): let I/O in
                await asyncio.sleep(0)
                continue
            await _sleep_until(loop, woke, min(_wall_of(sim, wall0, speed, duration),
                                               last_status + STATUS_PERIOD_S))
        return RunSummary(sim.time, loop.time() - wall0, counts["rx"], counts["tx"],
                          counts["mocap"], ready_after)
    finally:
        relay.cancel()
        for t in transports:
            t.close()
        if mocap_t is not None:
            mocap_t.close()


def _wall_of(sim: Simulator, wall0: float, speed: float, duration: float | None) -> float:
    """The wall time at which the simulator next has something to do (its next timer, or the
    end of the run), one physics step later: what is due at t happens in the step from t."""
    due = sim.next_timer()
    if duration is not None:
        due = min(due, duration)
    return math.inf if math.isinf(due) else wall0 + (max(due, sim.time) + sim.dt) / speed


async def _sleep_until(loop, woke: asyncio.Event, when: float) -> None:
    """Until the loop's clock reaches ``when`` or ``woke`` is set (a datagram, stop, ready)."""
    if woke.is_set():
        woke.clear()
        return
    handle = loop.call_at(when, woke.set)
    try:
        await woke.wait()
    finally:
        handle.cancel()
        woke.clear()


def status_line(sim: Simulator, rate: float, counts: dict, booting_for: float | None = None,
                ev_hz: float = 0.0) -> str:
    """One line: time, pace, mode, state, position, link counts, external vision (``ev``:
    valid ODOMETRY so far, ``ev_hz`` per simulated second lately, refusals), collisions."""
    ap, p = sim.autopilot, sim.state.pos_ned
    if booting_for is not None:
        state = f"BOOT compiling kernels ({booting_for:.0f} s)"
    else:
        state = ("ARMED" if ap.armed else "disarmed") + (" FAILSAFE" if ap.failsafe else "")
    ev = sim.endpoint.vision
    vision = f"ev={ev.valid}" + (f" ev_hz={ev_hz:.0f}" if ev.valid else "") + \
        (f" ev_refused={ev.refused_total}" if ev.refused else "")
    drops = ",".join(f"{r.value}:{n}" for r, n in sim.endpoint.dropped.items() if n)
    return (f"sitl t={sim.time:8.2f}s x{rate:4.1f} {ap.mode.px4_name:<12} {state} "
            f"pos_ned=({p[0]:+6.2f},{p[1]:+6.2f},{p[2]:+6.2f}) links={len(sim.endpoint.links)}"
            f" rx={counts['rx']} tx={counts['tx']} mocap={counts['mocap']} {vision}"
            f" collisions={sim.collision_count}" + (f" dropped={drops}" if drops else ""))
