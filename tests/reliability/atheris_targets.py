"""Coverage-guided fuzzing (atheris, libFuzzer) of the byte decoders, one target per process:

    python -m tests.reliability.atheris_targets TARGET -runs=N     (or -max_total_time=S)

TARGETS: mavlink, mavlink_signed, vicon, pointcloud2, xyz_f32, goal_command, world, config.
A target returns normally on a value or on its own named error; anything else propagates, and
libFuzzer stops with the input that raised it (exit code non-zero). The pytest wrapper
(test_atheris.py) runs each briefly when atheris is installed (the `fuzz` extra).
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import atheris

with atheris.instrument_imports():
    from common.world import WorldError, parse_world
    from protocol.goal_command import GoalCommandError, parse_goal_command
    from protocol.mavlink import MavlinkCodec
    from protocol.pointcloud import PointCloudError, decode_pointcloud2, decode_xyz_f32
    from protocol.vicon import ViconError, decode_frame
    from service.daemon.config import ConfigError, load_config

_CODECS: dict[str, MavlinkCodec] = {}
_TMP = Path(tempfile.mkdtemp(prefix="tacguide-atheris-")) / "fuzz.toml"


def _mavlink(data: bytes, signed: bool) -> None:
    key = "signed" if signed else "plain"
    if key not in _CODECS:  # one codec across inputs: its parser and signing state carry over
        _CODECS[key] = MavlinkCodec(255, 190)
        if signed:
            _CODECS[key].setup_signing(bytes(range(32)), 1.7e9)
    msgs = _CODECS[key].parse(data)
    if signed and msgs:
        raise AssertionError(f"a frame passed signing without the key: {msgs}")


def _world(data: bytes) -> None:
    try:
        doc = json.loads(data.decode("utf-8", "replace"))
    except ValueError:
        return
    parse_world(doc, "fuzz.json")


def _config(data: bytes) -> None:
    _TMP.write_bytes(data)
    load_config(_TMP)


TARGETS = {
    "mavlink": (lambda d: _mavlink(d, False), ()),
    "mavlink_signed": (lambda d: _mavlink(d, True), ()),
    "vicon": (decode_frame, (ViconError,)),
    "pointcloud2": (lambda d: decode_pointcloud2(d, max_points=100_000), (PointCloudError,)),
    "xyz_f32": (decode_xyz_f32, (PointCloudError,)),
    "goal_command": (parse_goal_command, (GoalCommandError,)),
    "world": (_world, (WorldError,)),
    "config": (_config, (ConfigError,)),
}


def main() -> None:
    name = sys.argv[1]
    fn, named = TARGETS[name]

    def one(data: bytes) -> None:
        try:
            fn(data)
        except named:
            pass

    atheris.Setup([sys.argv[0], *sys.argv[2:]], one)
    atheris.Fuzz()


if __name__ == "__main__":
    main()
