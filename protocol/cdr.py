"""Plain CDR (XCDR1, as ROS 2 and zenoh-bridge-ros2dds carry samples), sans-I/O.

A sample is a 4-byte encapsulation header (``00 01 00 00``: little endian; ``00 00 00 00``: big
endian) then the fields in declaration order. Every primitive aligns to its own size counted
from the byte after the header; a string is a uint32 length including its NUL, then the bytes;
a sequence is a uint32 count then its elements. ``CdrReader`` raises the caller's error class
with the message's type name and the field that failed; ``CdrWriter`` writes little endian.
"""

from __future__ import annotations

import struct

ENCAPSULATION_LE = b"\x00\x01\x00\x00"
ENCAPSULATION_BE = b"\x00\x00\x00\x00"
MAX_STRING = 4096  # bytes: a frame_id or field name longer than this is not a sample we read


class CdrReader:
    """Primitives of one sample (encapsulation header included), with alignment.

    ``error``: the ValueError subclass raised; ``type_name`` starts every message.
    """

    def __init__(self, data: bytes, error: type[ValueError], type_name: str):
        self.error, self.type_name = error, type_name
        if len(data) < 4:
            raise error(f"{type_name}: payload of {len(data)} bytes has no CDR header")
        if data[:2] not in (ENCAPSULATION_LE[:2], ENCAPSULATION_BE[:2]):
            raise error(
                f"{type_name}: encapsulation {data[:2].hex()} is not plain CDR (0001 little "
                "endian, 0000 big endian)"
            )
        self.data, self.pos, self.end = data, 4, "<>"[data[1] == 0]

    def _take(self, size: int, what: str) -> bytes:
        self.pos += (-(self.pos - 4)) % size if size > 1 else 0
        return self.take_bytes(size, what)

    def u8(self, what: str) -> int:
        return self._take(1, what)[0]

    def u32(self, what: str) -> int:
        return struct.unpack(self.end + "I", self._take(4, what))[0]

    def i32(self, what: str) -> int:
        return struct.unpack(self.end + "i", self._take(4, what))[0]

    def f64(self, what: str, count: int = 1) -> tuple[float, ...]:
        """``count`` float64 in a row (a struct of doubles: aligned once, then packed)."""
        first = self._take(8, what)
        rest = self.take_bytes(8 * (count - 1), what) if count > 1 else b""
        return struct.unpack(f"{self.end}{count}d", first + rest)

    def string(self, what: str) -> str:
        n = self.u32(what + " length")
        if n == 0 or n > MAX_STRING:
            raise self.error(
                f"{self.type_name}: {what} length {n} (expected 1..{MAX_STRING}, NUL included)"
            )
        raw = self.take_bytes(n, what)
        if raw[-1] != 0:
            raise self.error(f"{self.type_name}: {what} is not NUL-terminated")
        try:
            return raw[:-1].decode("utf-8")
        except UnicodeDecodeError:
            raise self.error(f"{self.type_name}: {what} is not UTF-8") from None

    def take_bytes(self, n: int, what: str) -> bytes:
        if self.pos + n > len(self.data):
            raise self.error(
                f"{self.type_name}: {what} of {n} bytes runs past the payload end "
                f"({len(self.data)} bytes, at byte {self.pos})"
            )
        out = self.data[self.pos : self.pos + n]
        self.pos += n
        return out

    def done(self) -> None:
        """A sample ends here: up to 3 padding bytes may follow, nothing else."""
        if len(self.data) - self.pos > 3:
            raise self.error(
                f"{self.type_name}: {len(self.data) - self.pos} bytes after the sample's end"
            )


class CdrWriter:
    """A little-endian sample; ``payload()`` returns it with its encapsulation header."""

    def __init__(self):
        self.buf = bytearray()

    def _align(self, size: int) -> None:
        self.buf += b"\x00" * ((-len(self.buf)) % size)

    def u8(self, v: int) -> None:
        self.buf.append(v)

    def u32(self, v: int) -> None:
        self._align(4)
        self.buf += struct.pack("<I", v)

    def i32(self, v: int) -> None:
        self._align(4)
        self.buf += struct.pack("<i", v)

    def f64(self, *values: float) -> None:
        self._align(8)
        self.buf += struct.pack(f"<{len(values)}d", *values)

    def string(self, s: str) -> None:
        raw = s.encode("utf-8") + b"\x00"
        self.u32(len(raw))
        self.buf += raw

    def raw(self, b: bytes) -> None:
        self.buf += b

    def payload(self) -> bytes:
        return ENCAPSULATION_LE + bytes(self.buf)


def stamp_parts(stamp: float, error: type[ValueError]) -> tuple[int, int]:
    """builtin_interfaces/Time (sec, nanosec) of a time >= 0 s."""
    if not stamp >= 0 or stamp == float("inf"):
        raise error(f"stamp: expected a finite time >= 0 s, got {stamp!r}")
    sec = int(stamp // 1)
    return sec, min(int(round((stamp - sec) * 1e9)), 999_999_999)
