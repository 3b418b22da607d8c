"""``tacguide warm``: compile (or load from numba's cache) every kernel a flight uses, before it.

    tacguide warm [--config FILE] [--world FILE|NAME] [--only guidance|sitl]

A daemon or a SITL on a cold cache compiles its kernels when it starts (it heartbeats and
refuses to fly meanwhile: ~85 s for the guidance and ~13 s for the SITL here, alone; two
flights side by side compiling the same kernels take longer). This does it once, ahead: run it
after installing (deploy/README.md); ``tacguide demo`` runs it before its flights. The guidance
warms in this process (service/daemon/warmup.py: every cover mode on a scene with walls and an
observer, the box room, then the configuration's own map) while a child process warms the
SITL's kernels. Output: a line at once, one per throwaway flight, one a second while numba
compiles, one at the end. Exit status 0, 1 when a part failed (its error named), 2 for a bad
configuration.
"""

from __future__ import annotations

import subprocess
import sys
import time

from service.errors import fail

PARTS = ("guidance", "sitl")


def register(sub) -> None:
    p = sub.add_parser(
        "warm", help="compile every kernel a flight uses, ahead of the first flight",
        description="Compile (or load from numba's disk cache) every numba kernel the daemon "
        "(`tacguide run`) and the SITL (`tacguide sitl`) fly with, so that a first flight starts "
        "at once. Run once after installing or updating.")
    p.add_argument("--config", metavar="FILE", help="the daemon's TOML configuration (default: "
                   "built-in): its map, vehicle and cover mode are warmed too")
    p.add_argument("--world", metavar="FILE|NAME", help="world file or shipped world name "
                   "(overrides the configuration's guidance.world)")
    p.add_argument("--only", choices=PARTS, help="warm this part alone (default: both, side by "
                   "side)")
    p.set_defaults(func=_run)


def _run(args) -> int:
    from service.compile_notice import compile_notice

    t0 = time.monotonic()
    print(f"tacguide warm: loading or compiling every kernel of "
          f"{'the daemon and the SITL' if args.only is None else 'the ' + args.only}", flush=True)
    setup = None
    if args.only in (None, "guidance"):  # a bad configuration is named before any work
        from common.world import WorldError, load_world
        from service.commands.run import check_cover
        from service.daemon.config import ConfigError, load_config, with_overrides

        try:
            cfg = with_overrides(load_config(args.config), guidance__world=args.world)
            world = load_world(cfg.guidance.world)
            check_cover(cfg, world)
        except (ConfigError, WorldError, ValueError) as exc:
            return fail(str(exc))
        setup = cfg, world
    child = None
    if args.only is None:
        child = subprocess.Popen([sys.executable, "-m", "service.cli", "warm", "--only", "sitl"],
                                 stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    code = 0
    with compile_notice("warm"):
        if setup is not None:
            code = _guidance(*setup)
        elif args.only == "sitl":
            code = _sitl()
    if child is not None:  # its progress lines are this one's; its failure is shown
        out, rc = child.communicate()[0], child.returncode
        if rc != 0:
            print(out.strip().splitlines()[-1] if out.strip() else f"tacguide warm: the SITL's "
                  f"warm-up ended with exit status {rc}", file=sys.stderr, flush=True)
        code = max(code, rc)
    if code == 0 and args.only is None:
        print(f"tacguide warm: the guidance and SITL kernels are ready "
              f"({time.monotonic() - t0:.1f} s)", flush=True)
    return code


def _guidance(cfg, world) -> int:
    from service.commands.run import build_core
    from service.daemon.warmup import fly_throwaway_stacks

    t0 = time.monotonic()

    def done(what: str) -> None:
        print(f"tacguide warm: {what} ({time.monotonic() - t0:.1f} s)", flush=True)

    done(f"mapping the configuration's world ({world.name})")
    try:
        core = build_core(cfg, world, None, 0.0)
        fly_throwaway_stacks(core.stack.settings, core.params, core.stack.omap, done=done)
    except Exception as exc:  # a guidance fault found here would be met in flight: name it
        return _failed("the guidance", exc)
    return 0


def _sitl() -> int:
    from common.world import load_world
    from sitl.simulator import Simulator

    try:
        Simulator(load_world("lwall_cage"), mocap=None).warm_up()
        print("tacguide warm: the SITL's kernels are ready", flush=True)
    except Exception as exc:
        return _failed("the SITL", exc)
    return 0


def _failed(part: str, exc: Exception) -> int:
    print(f"tacguide warm: {part} failed: {type(exc).__name__}: {exc}", file=sys.stderr,
          flush=True)
    return 1
