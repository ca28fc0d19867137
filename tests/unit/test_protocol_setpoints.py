"""Round-trip and bad-input tests of the set-point chunk layout and stream control messages."""

from __future__ import annotations

import json
import struct

import numpy as np
import pytest

from meshdmp.errors import ProtocolError
from meshdmp.protocol import setpoints


def _records(n=10, first_seq=0, rng=None, last=False):
    rng = rng or np.random.default_rng(2235)
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    nrm = rng.normal(size=(n, 3))
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    t_ns = (first_seq + np.arange(n)) * 1_000_000
    return setpoints.setpoint_records(first_seq, t_ns, rng.normal(size=(n, 3)), q, nrm,
                               rng.normal(size=(n, 3)), hit_boundary=np.arange(n) % 3 == 0,
                               last=last)


def test_layout_sizes_match_the_documented_structs():
    assert setpoints.HEADER_SIZE == struct.calcsize("<4sHHQIIQ") == 32
    assert setpoints.RECORD_SIZE == struct.calcsize("<QqI4x3d4d3d3d") == 128
    assert setpoints.SETPOINT_DTYPE.itemsize == 128


def test_round_trip_preserves_every_field():
    rec = _records(10, first_seq=40, last=True)
    payload = setpoints.encode_chunk(rec, send_time_ns=123456789)
    assert len(payload) == 32 + 10 * 128
    chunk = setpoints.decode_chunk(payload)
    assert chunk.first_seq == 40 and chunk.count == 10 and chunk.end
    assert chunk.send_time_ns == 123456789
    np.testing.assert_array_equal(chunk.seq, np.arange(40, 50))
    np.testing.assert_array_equal(chunk.t_ns, rec["t_ns"])
    np.testing.assert_array_equal(chunk.positions, rec["position"])
    np.testing.assert_array_equal(chunk.orientations, rec["orientation"])
    np.testing.assert_array_equal(chunk.normals, rec["normal"])
    np.testing.assert_array_equal(chunk.velocities, rec["velocity"])
    np.testing.assert_array_equal(chunk.hit_boundary, np.arange(10) % 3 == 0)
    assert chunk.records["flags"][-1] & setpoints.LAST_SETPOINT


def test_bytes_follow_the_struct_layout_exactly():
    """A decoder written from the docstring (struct only) reads what encode_chunk writes."""
    rec = _records(2, first_seq=7)
    payload = setpoints.encode_chunk(rec, send_time_ns=99)
    magic, version, flags, first_seq, count, size, send = struct.unpack_from("<4sHHQIIQ",
                                                                            payload)
    assert (magic, version, flags, first_seq, count, size, send) == (b"MDSP", 1, 0, 7, 2,
                                                                     128, 99)
    fields = struct.unpack_from("<QqI4x3d4d3d3d", payload, 32 + 128)
    assert fields[0] == 8 and fields[1] == 8_000_000 and fields[2] == 0  # seq 8: no flags
    np.testing.assert_array_equal(fields[3:6], rec["position"][1])
    np.testing.assert_array_equal(fields[6:10], rec["orientation"][1])
    np.testing.assert_array_equal(fields[10:13], rec["normal"][1])
    np.testing.assert_array_equal(fields[13:16], rec["velocity"][1])


def test_slices_of_a_long_stream_encode_as_consecutive_chunks():
    rec = _records(25, last=True)
    chunks = [setpoints.decode_chunk(setpoints.encode_chunk(rec[i:i + 10])) for i in range(0, 25, 10)]
    assert [c.first_seq for c in chunks] == [0, 10, 20]
    assert [c.count for c in chunks] == [10, 10, 5]
    assert [c.end for c in chunks] == [False, False, True]


def _mutate(payload: bytes, offset: int, fmt: str, value) -> bytes:
    buf = bytearray(payload)
    struct.pack_into(fmt, buf, offset, value)
    return bytes(buf)


GOOD = setpoints.encode_chunk(_records(3), send_time_ns=1)


@pytest.mark.parametrize("payload, field", [
    (b"", "shorter"),
    (GOOD[:31], "shorter"),
    (b"XXXX" + GOOD[4:], "magic"),
    (_mutate(GOOD, 4, "<H", 2), "version"),
    (_mutate(GOOD, 6, "<H", 0x4), "flags"),
    (_mutate(GOOD, 20, "<I", 96), "record_size"),
    (_mutate(GOOD, 16, "<I", 0), "count"),
    (_mutate(GOOD, 16, "<I", 4), "count"),
    (GOOD[:-1], "count"),
    (GOOD + b"\0" * 128, "count"),
    (_mutate(GOOD, 32 + 128, "<Q", 5), "seq"),
    (_mutate(GOOD, 32 + 16, "<I", 0x8), "flags"),
    (_mutate(GOOD, 32 + 24, "<d", float("nan")), "position"),
    (_mutate(GOOD, 32 + 104, "<d", float("inf")), "velocity"),
    (_mutate(GOOD, 32 + 48, "<d", 3.0), "orientation"),
    (_mutate(GOOD, 32 + 80, "<d", 0.0), "normal"),
    (_mutate(GOOD, 32 + 16, "<I", setpoints.LAST_SETPOINT), "last"),
    (_mutate(GOOD, 6, "<H", setpoints.CHUNK_END), "END"),
])
def test_bad_chunks_are_refused_naming_the_field(payload, field):
    with pytest.raises(ProtocolError, match=field):
        setpoints.decode_chunk(payload)


def test_oversized_count_is_refused():
    payload = _mutate(GOOD, 16, "<I", setpoints.MAX_CHUNK_RECORDS + 1)
    with pytest.raises(ProtocolError, match="count"):
        setpoints.decode_chunk(payload)


def test_encoder_refuses_bad_input():
    rec = _records(3)
    with pytest.raises(ProtocolError, match="shape"):
        setpoints.setpoint_records(0, [0, 1], np.zeros((3, 3)), np.zeros((2, 4)), np.zeros((2, 3)),
                            np.zeros((2, 3)))
    with pytest.raises(ProtocolError, match="t_ns"):
        setpoints.setpoint_records(0, [0.0, 1.0], *(np.zeros((2, k)) for k in (3, 4, 3, 3)))
    with pytest.raises(ProtocolError, match="orientation"):  # zero quaternion
        setpoints.setpoint_records(0, [0], np.zeros((1, 3)), np.zeros((1, 4)),
                            [[0, 0, 1.0]], np.zeros((1, 3)))
    with pytest.raises(ProtocolError, match="1 to"):
        setpoints.encode_chunk(rec[:0])
    with pytest.raises(ProtocolError, match="consecutive"):
        setpoints.encode_chunk(rec[::2])
    with pytest.raises(ProtocolError, match="SETPOINT_DTYPE"):
        setpoints.encode_chunk(np.zeros(3))


def test_header_round_trip_and_json_shape():
    header = setpoints.StreamHeader(stream_id="s-1", rate_hz=1000.0, chunk_size=10,
                             n_setpoints=15000, start_time_ns=1_700_000_000_000_000_000,
                             mesh="paper_surface", skill="sk_1", lead_ns=50_000_000)
    payload = header.encode()
    obj = json.loads(payload)
    assert obj["version"] == 1 and obj["type"] == "header" and obj["frame_id"] == "world"
    assert setpoints.decode_control(payload) == header


def test_end_round_trip():
    end = setpoints.StreamEnd(last_seq=14999, reason="stopped", message="stop request")
    assert setpoints.decode_control(end.encode()) == end
    assert json.loads(end.encode())["type"] == "end"


def test_control_messages_ignore_extra_fields():
    obj = json.loads(setpoints.StreamEnd(last_seq=3).encode())
    obj["future_field"] = 1
    assert setpoints.decode_control(json.dumps(obj)) == setpoints.StreamEnd(last_seq=3)


@pytest.mark.parametrize("payload, field", [
    (b"\xff\xfe", "UTF-8"),
    (b"{not json", "JSON"),
    (b"[1, 2]", "object"),
    (b'{"type": "end", "last_seq": 1, "reason": "completed"}', "version"),
    (b'{"version": 2, "type": "end", "last_seq": 1, "reason": "completed"}', "version 2"),
    (b'{"version": "1", "type": "end", "last_seq": 1, "reason": "completed"}', "version"),
    (b'{"version": 1, "type": "bogus"}', "type"),
    (b'{"version": 1, "type": "end", "reason": "completed"}', "last_seq"),
    (b'{"version": 1, "type": "end", "last_seq": 1.5, "reason": "completed"}', "last_seq"),
    (b'{"version": 1, "type": "end", "last_seq": 1, "reason": "bored"}', "reason"),
    (b'{"version": 1, "type": "header", "stream_id": "a/b", "rate_hz": 1000, "chunk_size": 10,'
     b' "n_setpoints": 1, "start_time_ns": 0, "mesh": "m", "skill": "s"}', r"an id\) - at `\$.stream_id`"),
    (b'{"version": 1, "type": "header", "stream_id": "a", "rate_hz": NaN, "chunk_size": 10,'
     b' "n_setpoints": 1, "start_time_ns": 0, "mesh": "m", "skill": "s"}', "NaN"),
    (b'{"version": 1, "type": "header", "stream_id": "a", "rate_hz": 1000, "chunk_size": 0,'
     b' "n_setpoints": 1, "start_time_ns": 0, "mesh": "m", "skill": "s"}', "chunk_size"),
    (b'{"version": 1, "type": "header", "stream_id": "a", "rate_hz": 1000, "chunk_size": 10,'
     b' "n_setpoints": 1, "start_time_ns": 0, "mesh": "m"}', "skill"),
    (b" " * (setpoints.MAX_CONTROL_BYTES + 1), "limit"),
])
def test_bad_control_messages_are_refused_naming_the_problem(payload, field):
    with pytest.raises(ProtocolError, match=field):
        setpoints.decode_control(payload)


def test_a_first_seq_that_overflows_u64_is_refused_not_a_crash():
    # found by tests/unit/test_fuzz_handlers.py: first_seq 2**64 - 1 with 4 records raised OverflowError
    rec = setpoints.setpoint_records(0, np.arange(4) * 1_000_000, np.zeros((4, 3)), np.tile([0, 0, 0, 1.0], (4, 1)),
                               np.tile([0, 0, 1.0], (4, 1)), np.zeros((4, 3)))
    payload = setpoints.CHUNK_HEADER.pack(setpoints.MAGIC, setpoints.CHUNK_VERSION, 0, 2**64 - 1, 4, setpoints.RECORD_SIZE, 123) + rec.tobytes()
    with pytest.raises(ProtocolError, match="overflows"):
        setpoints.decode_chunk(payload)
    with pytest.raises(ProtocolError, match="overflows"):
        setpoints.setpoint_records(2**64 - 2, np.arange(4), np.zeros((4, 3)), np.tile([0, 0, 0, 1.0], (4, 1)),
                             np.tile([0, 0, 1.0], (4, 1)), np.zeros((4, 3)))
