"""The asyncio adapter around ``DaemonCore``: sockets, the wall clock, threads, systemd.

Everything the core decides is sans-I/O; this loop only moves bytes and time:
    - MAVLink over UDP (service/sitl_runner.py's URL forms): ``udpout:HOST:PORT`` sends to the
      autopilot there from an ephemeral loopback port; ``udpin:HOST:PORT`` listens and answers
      the address the configured vehicle's frames last came from (junk or another system's
      traffic on the port never redirects the link).
    - The Vicon stream on a ``udpin`` socket, when the pose comes from motion capture.
    - ``loop.time()`` (monotonic) is the core's clock; the loop sleeps until the core's next
      timer or the next datagram, whichever is first.
    - Global planning runs in a worker thread (the tick takes the latest finished plan), so a
      plan never delays a setpoint; the numba kernels release the GIL. The workers keep the
      loop's OS priority: put 5 nice behind it, a tick waited 1.3 s as a slowed plan finished
      (the interpreter held by a thread the OS ran last; docs/decisions.md, opengoal).
    - Once ready (warmed up), the objects that exist are frozen out of the garbage collector:
      a full collection scanned them for 0.1 s, on whichever thread it fell.
    - The interpreter changes hands every ``SWITCH_INTERVAL_S`` (CPython's default 5 ms): the
      tick then waits at most that long each time a worker's Python holds it.
    - systemd: READY once the link and the pose are live, WATCHDOG only while ticks complete,
      STATUS once a second with the state and the tick figures, STOPPING on the way out.
    - A tlog of every frame sent and received, and one JSON event a line on stderr.
``stop`` (SIGINT/SIGTERM) makes the core hold for a moment; the loop then closes everything.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import functools
import gc
import socket
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass

from service.daemon.core import DaemonCore
from service.daemon.tlog import Tlog
from service.sdnotify import Notifier, Watchdog, watchdog_period
from service.sitl_runner import UdpUrl, UrlError, _Datagrams, _local_for, resolve

MAX_SLEEP_S = 0.05
SWITCH_INTERVAL_S = 0.001  # tick compute p99 39 -> 29 ms beside a planner (docs/decisions.md)


@dataclass
class RunSummary:
    state: str
    reason: str
    wall_time: float
    received: int
    sent: int
    mocap: int


async def run_daemon(core: DaemonCore, mavlink: UdpUrl, mocap: UdpUrl | None = None, *,
                     stop: asyncio.Event | None = None, log: Callable[[dict], None] = print,
                     tlog: Tlog | None = None, notifier: Notifier | None = None,
                     plugins: tuple = ()) -> RunSummary:
    """Fly until ``stop`` is set (then hold briefly) or the core finishes; closes every socket.
    ``plugins``: objects with ``poll(core, now, ticked)``, called on the loop every pass (the
    zenoh link, the live view); they must only hand work over, never wait."""
    loop = asyncio.get_running_loop()
    stop = stop or asyncio.Event()
    notifier = notifier or Notifier()
    period = watchdog_period()
    dog = Watchdog(period, max_tick_age=3.0 / core.cfg.guidance.rate_hz) if period else None
    inbox: list[tuple[str, bytes, tuple]] = []
    woke = asyncio.Event()
    counts = {"rx": 0, "tx": 0, "mocap": 0}
    transports: list[asyncio.DatagramTransport] = []
    executor = concurrent.futures.ThreadPoolExecutor(max_workers=1, thread_name_prefix="plan")
    jobs: set = set()

    def handler(kind: str):
        def handle(data: bytes, addr: tuple) -> None:
            inbox.append((kind, data, addr))
            woke.set()
        return handle

    async def open_socket(url: UdpUrl, kind: str, local):
        try:
            t, _ = await loop.create_datagram_endpoint(
                functools.partial(_Datagrams, handler(kind)), local_addr=local,
                family=socket.AF_INET)
        except OSError as exc:
            raise UrlError(f"{url}: cannot open a UDP socket ({exc.strerror or exc})") from None
        transports.append(t)
        return t

    def finished(job, fut) -> None:
        jobs.discard(fut)
        try:
            result = fut.result()
        except Exception as exc:  # a planner bug must not stop the flight: hold, say why
            log({"t": round(loop.time(), 4), "event": "error", "where": "planner",
                 "error": f"{type(exc).__name__}: {exc}"})
            return
        core.finish_plan(job, result)

    t0 = loop.time()
    ready_said = False
    next_status = t0
    switch_interval = sys.getswitchinterval()
    sys.setswitchinterval(SWITCH_INTERVAL_S)
    try:
        addr = resolve(mavlink)
        if mavlink.mode == "udpout":
            link = await open_socket(mavlink, "mavlink", _local_for(addr[0]))
            remote = addr
        else:
            link = await open_socket(mavlink, "mavlink", addr)
            remote = None  # until the vehicle speaks
        remote_heard = -float("inf")
        if mocap is not None:
            await open_socket(mocap, "mocap", resolve(mocap))
        log({"t": round(t0, 4), "event": "listening", "mavlink": str(mavlink),
             "mocap": str(mocap) if mocap else None})
        while not core.finished:
            now = loop.time()
            if stop.is_set():
                core.stop(now)
            batch, inbox[:] = list(inbox), []
            for kind, data, src in batch:
                if kind == "mocap":
                    core.receive_mocap(data, now)
                    counts["mocap"] += 1
                    continue
                msgs, theirs = core.receive_mavlink(data, now)
                counts["rx"] += 1
                if theirs and mavlink.mode == "udpin":
                    remote, remote_heard = _reply_address(remote, remote_heard, src, msgs,
                                                          core.link.target, now)
                if tlog is not None:
                    tlog.write_messages(msgs, time.time())
            ticked = core.counts["ticks"]
            if core.next_timer() <= now:
                core.on_timer(now)
            job = core.take_plan_job()
            if job is not None:
                fut = loop.run_in_executor(executor, job.run)
                jobs.add(fut)
                fut.add_done_callback(functools.partial(finished, job))
            out = core.datagrams_to_send()
            if remote is not None:
                for data in out:
                    link.sendto(data, remote)
                    counts["tx"] += 1
                    if tlog is not None:
                        tlog.write(data, time.time())
            for event in core.drain_events():
                log(event)
            did_tick = core.counts["ticks"] != ticked
            if did_tick and dog is not None:
                dog.ticked(now)
            for plugin in plugins:
                plugin.poll(core, now, did_tick)
            if not ready_said and core.ready:
                notifier.ready(status_text(core))
                log({"t": round(now, 4), "event": "ready", "state": core.state.value})
                ready_said = True
                gc.freeze()  # warmed up: what exists now lives as long as the daemon
            if dog is not None and dog.due(now):
                notifier.watchdog()
            if now >= next_status:
                notifier.status(status_text(core))
                next_status = now + 1.0
                if tlog is not None:
                    tlog.flush()
            wait = min(core.next_timer() - loop.time(), MAX_SLEEP_S)
            if wait > 0 and not inbox:
                woke.clear()
                try:
                    await asyncio.wait_for(woke.wait(), wait)
                except TimeoutError:
                    pass
            else:
                await asyncio.sleep(0)
        notifier.stopping()
        log({"t": round(loop.time(), 4), "event": "summary", "state": core.state.value,
             "misses": core.tick.missed, "ticks": core.tick.fired,
             **{k: f.summary() for k, f in core.figures.items()}, **core.counts})
        return RunSummary(core.state.value, core.reason, loop.time() - t0, counts["rx"],
                          counts["tx"], counts["mocap"])
    finally:
        sys.setswitchinterval(switch_interval)
        for t in transports:
            t.close()
        executor.shutdown(wait=False, cancel_futures=True)
        if tlog is not None:
            tlog.close()


LINK_SILENT_S = 3.0  # a vehicle silent this long may be heard again from another address


def _reply_address(remote, heard: float, src, msgs, target, now: float):
    """Where a udpin link answers: the address the vehicle first spoke from. Another address
    takes over only with a HEARTBEAT from the vehicle's (system, component) after the current
    one has been silent for LINK_SILENT_S (a restarted autopilot or router on a new port); a
    spoofed frame from elsewhere, while the vehicle speaks, never moves the link."""
    if remote is None or src == remote:
        return src, now
    beat = any(m.get_type() == "HEARTBEAT" and
               (m.get_srcSystem(), m.get_srcComponent()) == target for m in msgs)
    if beat and now - heard >= LINK_SILENT_S:
        return src, now
    return remote, heard


def status_text(core: DaemonCore) -> str:
    goal = core.mission.goal
    c = core.figures["compute"].summary(10)
    g = "none" if goal is None else ",".join(f"{v:.2f}" for v in goal)
    return (f"{core.state.value}: {core.reason}; goal {g}; tick {c.get('median_ms', 0)} ms "
            f"median, {core.tick.missed} missed")
