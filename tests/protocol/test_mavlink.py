"""The sans-I/O MAVLink codec: sequence numbers, signing and its drop counters, key files."""

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from protocol.mavlink import (
    SIGNING_EPOCH_UNIX,
    DropReason,
    MavlinkCodec,
    MavlinkError,
    load_signing_key,
    signing_timestamp,
)

KEY = bytes(range(32))
T0 = SIGNING_EPOCH_UNIX + 3.0e8  # some Unix time after 2015


def heartbeat(codec: MavlinkCodec) -> bytes:
    return codec.pack(codec.mav.heartbeat_encode(6, 8, 0, 0, 0))


def test_pack_advances_the_sequence_and_parse_round_trips():
    gcs, vehicle = MavlinkCodec(255, 190), MavlinkCodec(1, 1)
    frames = [heartbeat(gcs) for _ in range(300)]
    msgs = vehicle.parse(b"".join(frames[:3]))  # several frames in one datagram
    msgs += [m for f in frames[3:] for m in vehicle.parse(f)]
    assert [m.get_seq() for m in msgs] == [i % 256 for i in range(300)]
    assert all(m.get_srcSystem() == 255 and m.get_srcComponent() == 190 for m in msgs)
    assert frames[0][0] == 0xFD  # MAVLink 2 marker
    assert vehicle.stats.received == 300 and sum(vehicle.stats.dropped.values()) == 0


def test_corrupt_frames_are_counted_not_raised():
    gcs, vehicle = MavlinkCodec(255, 190), MavlinkCodec(1, 1)
    frame = bytearray(heartbeat(gcs))
    frame[12] ^= 0xFF  # payload byte: CRC mismatch
    assert vehicle.parse(bytes(frame)) == []
    assert vehicle.parse(b"\x00garbage") == []
    assert vehicle.stats.dropped[DropReason.CORRUPT] >= 2
    assert len(vehicle.parse(heartbeat(gcs))) == 1  # the parser recovered


def test_signed_link_accepts_signed_and_drops_unsigned_bad_and_replayed():
    gcs, vehicle = MavlinkCodec(255, 190), MavlinkCodec(1, 1)
    gcs.setup_signing(KEY, T0)
    vehicle.setup_signing(KEY, T0)
    good = heartbeat(gcs)
    assert good[2] & 0x01 and len(vehicle.parse(good)) == 1
    assert vehicle.parse(good) == []  # the same frame again: a replay
    assert vehicle.stats.dropped[DropReason.REPLAYED] == 1

    plain = MavlinkCodec(255, 190)
    assert vehicle.parse(heartbeat(plain)) == []
    assert vehicle.stats.dropped[DropReason.UNSIGNED] == 1

    forger = MavlinkCodec(255, 190)
    forger.setup_signing(bytes(32), T0 + 10)  # wrong key, fresh timestamp
    assert vehicle.parse(heartbeat(forger)) == []
    assert vehicle.stats.dropped[DropReason.BAD_SIGNATURE] == 1
    # A forged frame must not move the stream's timestamp: the next genuine one still passes.
    assert len(vehicle.parse(heartbeat(gcs))) == 1
    assert vehicle.stats.received == 2


def test_vehicle_signs_what_it_sends():
    gcs, vehicle = MavlinkCodec(255, 190), MavlinkCodec(1, 1)
    vehicle.setup_signing(KEY, T0)
    gcs.setup_signing(KEY, T0)
    msgs = gcs.parse(heartbeat(vehicle))
    assert len(msgs) == 1 and msgs[0]._signed
    assert gcs.mav.signing.goodsig_count == 1


def test_signing_timestamp_units():
    assert signing_timestamp(SIGNING_EPOCH_UNIX + 1.0) == 100_000  # 10 us units
    assert signing_timestamp(0.0) == 0


def test_key_file_loader(tmp_path):
    f = tmp_path / "key"
    f.write_text(KEY.hex().upper()[:32] + "\n" + KEY.hex()[32:] + "\n")
    assert load_signing_key(f) == KEY
    f.write_text("ab" * 31)
    with pytest.raises(MavlinkError, match="64 hexadecimal"):
        load_signing_key(f)
    f.write_text("zz" * 32)
    with pytest.raises(MavlinkError, match="hexadecimal digits"):
        load_signing_key(f)
    with pytest.raises(MavlinkError, match="cannot read"):
        load_signing_key(tmp_path / "missing")


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=300), st.integers(0, 40))
def test_garbage_never_raises_and_the_next_frame_still_parses(junk, cut):
    gcs, vehicle = MavlinkCodec(255, 190), MavlinkCodec(1, 1)
    frame = heartbeat(gcs)
    vehicle.parse(junk)
    vehicle.parse(frame[:cut])  # a truncated datagram
    assert [m.get_type() for m in vehicle.parse(heartbeat(gcs))] == ["HEARTBEAT"]
