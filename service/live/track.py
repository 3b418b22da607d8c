"""Recordings: where an MCAP file goes, and the pose track read back from one.

    recording_path(directory, scene, when) -> DIR/SCENE_YYYYmmddTHHMMSS.mcap
    read_track(mcap_path) -> (t, pos_ned)   t (K,) s on the daemon's clock (the MCAP metadata
                                            ``tacguide.clock_offset_s`` taken off the message
                                            stamps), pos_ned (K, 3) m, from /vehicle/pose

Read with the ``mcap`` package and the protobuf schema stored in the file (mcap-protobuf-support
builds the message classes from it), so nothing here depends on the SDK that wrote it.
"""

from __future__ import annotations

import re
from datetime import datetime
from pathlib import Path

import numpy as np
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

POSE_TOPIC = "/vehicle/pose"


class TrackError(ValueError):
    """An MCAP file without a readable pose track; the message names the file and why."""


def recording_path(directory: str | Path, scene: str, when: datetime | None = None) -> Path:
    when = when or datetime.now()
    safe = re.sub(r"[^A-Za-z0-9_.-]+", "_", scene).strip("_") or "flight"
    return Path(directory) / f"{safe}_{when:%Y%m%dT%H%M%S}.mcap"


def clock_offset(reader) -> float:
    for meta in reader.iter_metadata():
        if meta.name == "tacguide" and "clock_offset_s" in meta.metadata:
            return float(meta.metadata["clock_offset_s"])
    return 0.0


def read_track(mcap_path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    path = Path(mcap_path)
    try:
        with path.open("rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            offset = clock_offset(reader)
            t, pos = [], []
            for _, _, _, msg in reader.iter_decoded_messages(topics=[POSE_TOPIC]):
                t.append(msg.timestamp.seconds + msg.timestamp.nanos * 1e-9 - offset)
                p = msg.pose.position
                pos.append((p.x, p.y, p.z))
    except OSError as exc:
        raise TrackError(f"{path}: cannot read ({exc.strerror or exc})") from None
    except McapError as exc:
        raise TrackError(f"{path}: not a readable MCAP file ({exc})") from None
    if not t:
        raise TrackError(f"{path}: no {POSE_TOPIC} messages")
    return np.asarray(t, float), np.asarray(pos, float).reshape(-1, 3)
