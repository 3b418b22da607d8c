"""A MAVLink telemetry log (.tlog), as QGroundControl and MAVProxy write it: each MAVLink frame
preceded by its time as a big-endian u64 of microseconds since the Unix epoch. pymavlink reads
it back (``mavutil.mavlink_connection(path)``). One frame per record: a datagram holding several
frames is written frame by frame, so the reader never takes a frame's bytes for a time."""

from __future__ import annotations

import struct
from pathlib import Path

_STAMP = struct.Struct(">Q")


class Tlog:
    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f = open(self.path, "wb")  # noqa: SIM115 (closed by close())
        self.records = 0

    def write(self, frame: bytes, unix_time: float) -> None:
        self._f.write(_STAMP.pack(int(unix_time * 1e6)) + bytes(frame))
        self.records += 1

    def write_messages(self, msgs, unix_time: float) -> None:
        for m in msgs:
            self.write(m.get_msgbuf(), unix_time)

    def flush(self) -> None:
        self._f.flush()

    def close(self) -> None:
        self._f.close()
