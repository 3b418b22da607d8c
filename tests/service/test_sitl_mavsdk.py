"""A real MAVLink SDK flies the SITL as it would fly PX4: MAVSDK (the native binding, with its
own C++ core) over UDP on 127.0.0.1 finds a PX4 multicopter, sees it armable, arms, takes off to
the altitude it set through the parameter protocol, switches to OFFBOARD and flies to a point.

This is the check that standard tools cannot tell our vehicle from PX4 for what we use; the
pymavlink tests next to it cover the rest (failsafes, signing, every message)."""

from __future__ import annotations

import asyncio
import socket
import subprocess
import sys
from pathlib import Path

import pytest

mavsdk = pytest.importorskip("mavsdk")

from mavsdk import Autopilot, ComponentType, Vehicle  # noqa: E402
from mavsdk.asyncio import Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.offboard import OffboardAsync  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync  # noqa: E402
from mavsdk.plugins.offboard import PositionNedYaw  # noqa: E402
from mavsdk.plugins.telemetry import FlightMode  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
TARGET = (1.5, 1.5, -1.2)  # NED m, inside the box room


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_for_banner(proc: subprocess.Popen, timeout: float) -> None:
    """Block until the SITL says it is ready (kernels compiled; bounded by ``timeout`` s)."""
    import selectors
    import time

    deadline = time.monotonic() + timeout
    with selectors.DefaultSelector() as sel:
        sel.register(proc.stdout, selectors.EVENT_READ)
        while time.monotonic() < deadline:
            if sel.select(timeout=0.5):
                line = proc.stdout.readline()
                if line.startswith("tacguide sitl: ready"):
                    return
                if not line and proc.poll() is not None:
                    pytest.fail(f"the SITL exited with {proc.returncode} before starting")
    pytest.fail("the SITL did not say it was ready in time")


async def _until(read, accept, timeout: float, what: str):
    """Poll ``read()`` until ``accept(value)``; fail naming ``what`` after ``timeout`` s."""
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout
    while True:
        value = await read()
        if accept(value):
            return value
        if loop.time() > deadline:
            pytest.fail(f"MAVSDK: timed out waiting for {what}; last value {value!r}")
        await asyncio.sleep(0.1)


async def _fly(port: int) -> None:
    cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(cfg) as sdk:
        await sdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = await sdk.first_autopilot(timeout_s=15.0)
        assert system is not None, "MAVSDK found no autopilot"
        assert await system.autopilot_type() == Autopilot.PX4
        assert await system.vehicle_type() == Vehicle.MULTICOPTER
        tel, act, off = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)
        await _until(tel.health, lambda h: h.is_armable and h.is_local_position_ok, 15, "armable")
        await act.set_takeoff_altitude(1.0)  # PARAM_SET of MIS_TAKEOFF_ALT
        assert await act.get_takeoff_altitude() == pytest.approx(1.0)
        await act.arm()
        await _until(tel.armed, bool, 5, "armed")
        await act.takeoff()
        pos = lambda: tel.position_velocity_ned()  # noqa: E731
        await _until(pos, lambda pv: abs(pv.position.down_m + 1.0) < 0.15, 20, "takeoff to 1 m")
        await off.set_position_ned(PositionNedYaw(*TARGET, 0.0))  # stream before starting
        await off.start()  # MAVSDK now streams the setpoint and asks for OFFBOARD
        await _until(tel.flight_mode, lambda m: m == FlightMode.OFFBOARD, 5, "OFFBOARD")
        def at_target(pv) -> bool:
            p = (pv.position.north_m, pv.position.east_m, pv.position.down_m)
            return max(abs(a - b) for a, b in zip(p, TARGET, strict=True)) < 0.1

        pv = await _until(pos, at_target, 30, "the offboard target")
        assert abs(pv.velocity.north_m_s) < 0.5 and abs(pv.velocity.east_m_s) < 0.5
        await off.stop()  # MAVSDK switches to Hold
        await _until(tel.flight_mode, lambda m: m == FlightMode.HOLD, 5, "HOLD after offboard")


@pytest.mark.network
def test_mavsdk_flies_the_sitl_like_a_px4_vehicle():
    port = _free_udp_port()
    sitl = subprocess.Popen(
        [sys.executable, "-m", "service.cli", "sitl", "--world", "box_room", "--mavlink",
         f"udpout:127.0.0.1:{port}", "--speed", "2"],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        _wait_for_banner(sitl, timeout=120)  # on the link at once; armable once compiled
        asyncio.run(asyncio.wait_for(_fly(port), 90))
    finally:
        sitl.terminate()
        try:
            out, _ = sitl.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            sitl.kill()
            out, _ = sitl.communicate(timeout=10)
    assert sitl.returncode == 0, out
