"""The SITL's cost per 1 ms physics step, side by side, and its real-time factor.

    python -m benchmarks.run sitl        (or: python -m benchmarks.bench_sitl [--seconds S])

One scenario, 20 simulated seconds on the L-wall cage: boot and estimator warm-up, arm,
AUTO.TAKEOFF to 2.5 m, Hold, then OFFBOARD with SET_POSITION_TARGET_LOCAL_NED at 20 Hz
through a list of waypoints. Configurations, each in this process:
  physics+controller   QuadrotorPhysics.step + CascadedController.update only (setpoints fed
                       directly, no autopilot)
  +autopilot           the Simulator with no MAVLink peer and no mocap
  +telemetry+mocap     the full Simulator: one MAVLink peer (every telemetry message built and
                       packed, not sent) and the 100 Hz Vicon stream encoded
  +signing             as above with MAVLink 2 signing on the link
Each 1 ms step is timed (perf_counter, and thread_time for the CPU it used) including
whatever datagrams fall due in it. Reports median / p90 / max wall time per step, and the
real-time factor = simulated s / CPU s spent (must be >= 20x for the full configuration; exit 1
otherwise). The wall-time factor is reported too: on a machine shared with other work it
includes time this process waited for a core, which is not the SITL's cost.
Writes benchmarks/results/sitl.json and
sitl.png (histograms of time per step).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from common.world import load_world
from protocol.mavlink import SIGNING_EPOCH_UNIX, MavlinkCodec
from protocol.px4_modes import FlightMode
from protocol.setpoints import TrajectorySetpoint, encode_position_target
from sitl.controller import CascadedController
from sitl.endpoint import SigningSetup
from sitl.mocap import MocapConfig
from sitl.params import load_vehicle
from sitl.physics import QuadrotorPhysics
from sitl.simulator import Simulator
from sitl.types import VehicleState

RESULTS = Path(__file__).resolve().parent / "results"
DT = 0.001
WAYPOINTS = np.array([[4.0, 2.0, -2.0], [5.0, 1.0, -1.5], [3.0, 4.0, -2.0], [2.0, 3.0, -2.5]])
OFFBOARD_AT = 9.0  # s: after takeoff and a short hold
REQUIRED_RTF = 20.0
PEER = ("bench", ("127.0.0.1", 14550))


def waypoint(t: float) -> np.ndarray:
    k = int((t - OFFBOARD_AT) // 3.0) % len(WAYPOINTS)
    return WAYPOINTS[k]


def run_bare(seconds: float) -> dict:
    """Physics + controller only: hover setpoint, then the same waypoints."""
    world = load_world("lwall_cage")
    params = load_vehicle("f450")
    physics = QuadrotorPhysics(params, world=world, state=VehicleState(
        pos_ned=np.array([1.5, 3.0, 0.0])))
    ctrl = CascadedController(params)
    hover = TrajectorySetpoint(pos_ned=np.array([1.5, 3.0, -2.5]), yaw=0.0)
    times = np.empty(int(round(seconds / DT)))
    cpu = np.empty_like(times)
    t = 0.0
    sp = hover
    for k in range(len(times)):
        c0, t0 = time.thread_time(), time.perf_counter()
        if k % 50 == 0 and t >= OFFBOARD_AT:
            sp = TrajectorySetpoint(pos_ned=waypoint(t).copy(), yaw=0.0)
        cmd = ctrl.update(physics.state, sp, DT)
        physics.step(cmd, DT)
        t += DT
        times[k], cpu[k] = time.perf_counter() - t0, time.thread_time() - c0
    return {"times": times, "cpu": cpu, "datagrams": 0, "bytes": 0,
            "final_pos": physics.state.pos_ned}


def run_sim(seconds: float, telemetry: bool, signing: bool) -> dict:
    key = bytes(range(32))
    unix0 = SIGNING_EPOCH_UNIX + 3.6e8
    sim = Simulator(load_world("lwall_cage"), mocap=MocapConfig() if telemetry else None,
                    signing=SigningSetup(key, unix0) if signing else None, seed=1)
    ap = sim.autopilot
    gcs = MavlinkCodec(255, 190)
    if signing:
        gcs.setup_signing(key, unix0)
    if telemetry:
        sim.add_mavlink_peer(PEER)

    def command(cmd, *p):
        """Over MAVLink with telemetry on; straight into the autopilot without (no link)."""
        if telemetry:
            p = list(p) + [0.0] * (7 - len(p))
            sim.receive_mavlink(gcs.pack(gcs.mav.command_long_encode(1, 1, cmd, 0, *p)), PEER)
        elif cmd == 400:
            ap.command_arm(True, False, sim.time)
        elif cmd == 22:
            ap.command_takeoff(sim.time)
        elif cmd == 176:
            ap.command_mode(FlightMode.OFFBOARD, sim.time)

    times = np.empty(int(round(seconds / DT)))
    cpu = np.empty_like(times)
    n_dgrams = n_bytes = 0
    for k in range(len(times)):
        t = k * DT
        c0, t0 = time.thread_time(), time.perf_counter()
        if k == 1500:
            command(400, 1)
            command(22)
        if t >= OFFBOARD_AT - 0.2 and k % 50 == 0:  # 20 Hz, starting before the switch
            sp = TrajectorySetpoint(pos_ned=waypoint(max(t, OFFBOARD_AT)).copy(), yaw=0.0)
            if telemetry:
                sim.receive_mavlink(gcs.pack(encode_position_target(gcs.mav, sp, int(t * 1e3))),
                                    PEER)
            else:
                ap.offboard_setpoint_received(sp, sim.time)
        if k == int(OFFBOARD_AT / DT):
            command(176, 129, 6)
        sim.advance(t + DT)
        for data, _ in sim.mavlink_datagrams():
            n_dgrams += 1
            n_bytes += len(data)
        for data in sim.mocap_datagrams():
            n_dgrams += 1
            n_bytes += len(data)
        times[k], cpu[k] = time.perf_counter() - t0, time.thread_time() - c0
    return {"times": times, "cpu": cpu, "datagrams": n_dgrams, "bytes": n_bytes,
            "final_pos": sim.state.pos_ned, "mode": ap.mode.px4_name, "armed": ap.armed,
            "collisions": sim.collisions.count}


def summarise(name: str, r: dict, seconds: float) -> dict:
    t = r["times"] * 1e6
    wall, cpu = float(r["times"].sum()), float(r["cpu"].sum())
    row = {"name": name, "median_us": float(np.median(t)), "p90_us": float(np.percentile(t, 90)),
           "max_us": float(t.max()), "real_time_factor": seconds / cpu,
           "real_time_factor_wall": seconds / wall, "cpu_s": cpu, "wall_s": wall,
           "datagrams": r["datagrams"], "bytes": r["bytes"],
           "final_pos_ned": [round(float(v), 3) for v in r["final_pos"]]}
    for k in ("mode", "armed", "collisions"):
        if k in r:
            row[k] = r[k]
    print(f"  {name:<20} median {row['median_us']:6.1f} us  p90 {row['p90_us']:6.1f} us  "
          f"max {row['max_us']:8.1f} us  x{row['real_time_factor']:5.1f} real time on CPU time "
          f"(x{row['real_time_factor_wall']:4.1f} on wall time)  "
          f"{row['datagrams']} datagrams, {row['bytes']} bytes", flush=True)
    return row


def draw(rows: list[dict], samples: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.5))
    bins = np.logspace(np.log10(5), np.log10(5000), 80)
    for row in rows:
        ax.hist(samples[row["name"]] * 1e6, bins=bins, histtype="step", linewidth=1.4,
                label=f"{row['name']} (median {row['median_us']:.0f} us, "
                      f"x{row['real_time_factor']:.0f})")
    ax.axvline(1e6 * DT / REQUIRED_RTF, color="k", linestyle="--", linewidth=1,
               label=f"{REQUIRED_RTF:.0f}x real-time budget ({1e6 * DT / REQUIRED_RTF:.0f} us)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("wall time per 1 ms physics step [us] (legend: real-time factor on CPU time)")
    ax.set_ylabel("steps")
    ax.set_title("SITL at 1 kHz: cost per step (20 s hover + offboard flight)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="bench_sitl", description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="simulated seconds per run")
    args = ap.parse_args(argv)
    seconds = args.seconds
    print(f"bench sitl: {seconds:g} simulated s per configuration at {1 / DT:.0f} Hz", flush=True)
    run_bare(0.2)  # compile numba kernels / warm caches outside the measurement
    run_sim(0.2, True, True)
    runs = {
        "physics+controller": lambda: run_bare(seconds),
        "+autopilot": lambda: run_sim(seconds, telemetry=False, signing=False),
        "+telemetry+mocap": lambda: run_sim(seconds, telemetry=True, signing=False),
        "+signing": lambda: run_sim(seconds, telemetry=True, signing=True),
    }
    rows, samples = [], {}
    for name, fn in runs.items():
        r = fn()
        samples[name] = r["times"]
        rows.append(summarise(name, r, seconds))
    base = rows[0]["median_us"]
    for row in rows:
        row["median_ratio_to_bare"] = row["median_us"] / base
    full = rows[2]
    print(f"  full SITL: x{full['real_time_factor']:.1f} real time (required >= "
          f"{REQUIRED_RTF:.0f}x); median cost x{full['median_ratio_to_bare']:.2f} of "
          "physics+controller alone", flush=True)
    RESULTS.mkdir(parents=True, exist_ok=True)
    out = {"benchmark": "sitl", "dt_s": DT, "simulated_s": seconds,
           "required_real_time_factor": REQUIRED_RTF, "rows": rows}
    (RESULTS / "sitl.json").write_text(json.dumps(out, indent=2))
    draw(rows, samples, RESULTS / "sitl.png")
    print(f"  wrote {RESULTS / 'sitl.json'} and sitl.png", flush=True)
    ok = full["real_time_factor"] >= REQUIRED_RTF
    if not ok:
        print("  FAIL: the full SITL is slower than the required real-time factor", flush=True)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
