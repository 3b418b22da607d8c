"""A sans-I/O MAVLink 2 codec over pymavlink's generated ``MAVLink`` class.

pymavlink's parser and packer need no I/O (``parse_char``, ``msg.pack``), but only
``MAVLink.send`` advances the sequence number; ``MavlinkCodec.pack`` packs and advances it,
so a link's frames carry consecutive ``seq`` values as the spec requires.

Signing (MAVLink 2, shared/reference/px4-mavlink.md "MAVLink 2 signing"): pymavlink's own
``MAVLinkSigning`` state does the SHA-256 check and the per-(link_id, system, component)
timestamp rule; this module only classifies each rejected frame as unsigned, badly signed or
replayed (pymavlink counts the last two together; a replay is a frame signed with our key under
an old timestamp, an old timestamp under another key is a bad signature) and starts the
outgoing timestamp from a clock value the caller passes in (sans-I/O: no clock is read here).

Not public pymavlink API, used here: the parser's ``buf``/``buf_index``/``expected_length``
(reset after a bad frame) and ``signing.stream_timestamps``; pyproject.toml pins pymavlink to
the minor series this is tested with.
"""

from __future__ import annotations

import hashlib
import struct
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink2

from protocol.errors import ProtocolError

MAVLINK_IFLAG_SIGNED = 0x01
SIGNATURE_BLOCK_LEN = 13  # link_id (1) + timestamp (6) + signature (6)
# Signing timestamps count 10 us units since 2015-01-01 00:00:00 UTC.
SIGNING_EPOCH_UNIX = 1420070400.0
_V2_HEADER = struct.Struct("<BBBBBBBHB")


class MavlinkError(ProtocolError):
    """Bad MAVLink configuration (key file, URL) or a message that cannot be packed."""


class DropReason(Enum):
    UNSIGNED = "unsigned"
    BAD_SIGNATURE = "bad_signature"
    REPLAYED = "replayed"
    CORRUPT = "corrupt"  # bad CRC, bad length, bad prefix
    # An id our dialect does not know: pymavlink hands it over before checking the CRC (it has
    # no crc_extra) or the signature, so nothing in it can be believed (not even its sender).
    UNKNOWN_ID = "unknown_id"


@dataclass
class LinkStats:
    """What a codec has received: accepted messages and frames dropped, by reason."""

    received: int = 0
    sent: int = 0
    dropped: dict[DropReason, int] = field(default_factory=lambda: {r: 0 for r in DropReason})

    def drop(self, reason: DropReason) -> None:
        self.dropped[reason] += 1


def signing_timestamp(unix_time_s: float) -> int:
    """The MAVLink signing timestamp (10 us units since 2015-01-01 UTC) for a Unix time."""
    return max(0, int((unix_time_s - SIGNING_EPOCH_UNIX) * 100_000))


def load_signing_key(path: str | Path) -> bytes:
    """Read a 32-byte signing key stored as 64 hexadecimal characters (whitespace ignored)."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise MavlinkError(f"signing key file {str(p)!r}: cannot read it "
                           f"({exc.strerror})") from None
    hex_text = "".join(text.split())
    if len(hex_text) != 64:
        raise MavlinkError(f"signing key file {str(p)!r}: expected 64 hexadecimal characters "
                           f"(a 32-byte key), found {len(hex_text)} characters")
    try:
        return bytes.fromhex(hex_text)
    except ValueError:
        raise MavlinkError(f"signing key file {str(p)!r}: expected only hexadecimal digits "
                           "0-9, a-f") from None


def _frame_signature_info(buf: bytes) -> tuple[int, int, int, int] | None:
    """(link_id, system, component, timestamp) of a signed v2 frame, None if not one."""
    if len(buf) < 10 + 2 + SIGNATURE_BLOCK_LEN or buf[0] != mavlink2.PROTOCOL_MARKER_V2:
        return None
    _, _, iflags, _, _, sysid, compid, _, _ = _V2_HEADER.unpack_from(buf, 0)
    if not iflags & MAVLINK_IFLAG_SIGNED:
        return None
    link_id = buf[-13]
    timestamp = int.from_bytes(buf[-12:-6], "little")
    return link_id, sysid, compid, timestamp


class MavlinkCodec:
    """One MAVLink 2 link: parse datagrams into messages, pack messages into frames.

    ``system``/``component`` are our own identity, stamped on every frame we pack.
    """

    def __init__(self, system: int, component: int):
        self.mav = mavlink2.MAVLink(None, srcSystem=system, srcComponent=component)
        self.mav.robust_parsing = True  # bad frames come out as BAD_DATA, never raise
        self.stats = LinkStats()

    # -- signing ---------------------------------------------------------------------------
    def setup_signing(self, key: bytes, now_unix: float, link_id: int = 0,
                      sign_outgoing: bool = True,
                      allow_unsigned: Callable[[int], bool] | None = None,
                      streams: dict[tuple[int, int, int], int] | None = None) -> None:
        """Sign outgoing frames and accept only correctly signed, fresh incoming ones.

        ``now_unix`` seeds the outgoing timestamp (the receiver rejects a new stream more than
        a minute behind its own clock). ``allow_unsigned(msg_id)`` may let chosen unsigned
        messages through (e.g. RADIO_STATUS); by default none are. ``streams``: a
        (link_id, system, component) -> last timestamp table to share with other codecs (one
        endpoint's links), so a frame accepted on one is a replay on every other; by default
        the codec keeps its own.
        """
        if len(key) != 32:
            raise MavlinkError(f"signing key: expected 32 bytes, got {len(key)}")
        if not 0 <= link_id <= 255:
            raise MavlinkError(f"signing link_id: expected 0..255, got {link_id}")
        s = self.mav.signing
        s.secret_key = bytes(key)
        s.link_id = link_id
        s.sign_outgoing = sign_outgoing
        s.timestamp = max(s.timestamp, signing_timestamp(now_unix))
        if streams is not None:
            s.stream_timestamps = streams
        s.allow_unsigned_callback = (
            (lambda _mav, msg_id: bool(allow_unsigned(msg_id))) if allow_unsigned
            else (lambda _mav, _msg_id: False))

    @property
    def signed(self) -> bool:
        return self.mav.signing.secret_key is not None

    # -- parse -----------------------------------------------------------------------------
    def parse(self, data: bytes) -> list:
        """Every accepted message in ``data``; rejected frames are counted in ``stats``."""
        out = []
        chunk: bytes = bytes(data)
        while True:
            before = dict(self.mav.signing.stream_timestamps) if self.signed else None
            try:
                msg = self.mav.parse_char(chunk)
            except mavlink2.MAVError:
                self.stats.drop(DropReason.CORRUPT)
                msg = None
            chunk = b""
            if msg is None:
                if self.mav.buf_len() == 0:
                    break
                # The parser stops after one frame or when it needs more bytes: a datagram
                # is complete, so leftover bytes that do not make a frame are garbage.
                if self.mav.buf_len() < self.mav.expected_length:
                    self.mav.buf = bytearray()
                    self.mav.buf_index = 0
                    self.mav.expected_length = mavlink2.HEADER_LEN_V1 + 2
                    self.stats.drop(DropReason.CORRUPT)
                    break
                continue
            if msg.get_type() == "BAD_DATA":
                self.stats.drop(self._classify(msg, before))
                continue
            if isinstance(msg, mavlink2.MAVLink_unknown):
                self.stats.drop(DropReason.UNKNOWN_ID)
                continue
            self.stats.received += 1
            out.append(msg)
        return out

    def _classify(self, bad, before: dict | None) -> DropReason:
        reason = str(getattr(bad, "reason", ""))
        if "signature" not in reason.lower() or before is None:
            return DropReason.CORRUPT
        info = _frame_signature_info(bytes(bad.data))
        if info is None:
            return DropReason.UNSIGNED
        link_id, sysid, compid, ts = info
        last = before.get((link_id, sysid, compid))
        if last is not None and ts <= last:
            # pymavlink stored this stream's timestamp before checking the hash: put it back so
            # a replayed frame cannot move the stream forward.
            self.mav.signing.stream_timestamps[(link_id, sysid, compid)] = last
            # pymavlink refuses an old timestamp before it checks the hash: only a frame that
            # was really signed with our key is a replay; an old timestamp under another key
            # is a bad signature (a spoofer's clock behind the stream's)
            return DropReason.REPLAYED if self._signature_ok(bytes(bad.data)) else \
                DropReason.BAD_SIGNATURE
        if last is None:
            self.mav.signing.stream_timestamps.pop((link_id, sysid, compid), None)
        else:
            self.mav.signing.stream_timestamps[(link_id, sysid, compid)] = last
        return DropReason.BAD_SIGNATURE

    def _signature_ok(self, frame: bytes) -> bool:
        """The frame's 6-byte signature is SHA-256(key | frame up to it), as the spec says."""
        digest = hashlib.sha256(self.mav.signing.secret_key + frame[:-6]).digest()
        return digest[:6] == frame[-6:]

    # -- pack ------------------------------------------------------------------------------
    def pack(self, msg) -> bytes:
        """One MAVLink 2 frame (signed when signing is set up); advances the sequence number."""
        try:
            buf = msg.pack(self.mav)
        except (struct.error, TypeError, ValueError) as exc:
            raise MavlinkError(f"cannot pack {msg.get_type()}: {exc}") from None
        self.mav.seq = (self.mav.seq + 1) % 256
        self.stats.sent += 1
        return buf
