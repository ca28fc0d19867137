"""Property tests: whatever bytes arrive, every decoder either decodes or raises
ProtocolError (never another exception), and what it accepts re-encodes to the same."""

from __future__ import annotations

import json

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from meshdmp.errors import ProtocolError
from meshdmp.protocol import messages
from meshdmp.protocol import setpoints

REQUEST_TYPES = [messages.MeshesRequest, messages.SkillsListRequest, messages.SkillGetRequest,
                 messages.SkillDeleteRequest, messages.StreamStopRequest, messages.FitRequest, messages.PlanRequest,
                 messages.StreamStartRequest, messages.WarmupRequest]

GOOD = [
    messages.FitRequest(demo=messages.Demonstration(t=np.arange(12) * 0.1,
                                          positions=np.arange(36.0).reshape(12, 3))).encode(),
    messages.PlanRequest(skill="sk_1", start=np.zeros(3), duration=2.0).encode(),
    messages.StreamStartRequest(skill="sk_1", centre_path=messages.CentrePath(
        t=np.array([0.0, 1.0]), points=np.zeros((2, 3)))).encode(),
    messages.WarmupRequest(centres=np.ones((2, 3))).encode(),
    setpoints.StreamHeader("s", 1000.0, 10, 5, 0, "m", "sk").encode(),
]

json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-2**70, 2**70) | st.floats(allow_nan=True)
    | st.text(max_size=20),
    lambda inner: st.lists(inner, max_size=6) | st.dictionaries(st.text(max_size=12), inner,
                                                               max_size=6),
    max_leaves=30)

field_names = st.sampled_from(["version", "skill", "demo", "t", "positions", "builtin",
                               "start", "centre", "centre_path", "points", "duration", "dt",
                               "rate_hz", "chunk_size", "stream_id", "centres", "path",
                               "n_basis", "alpha", "name", "orientation", "type"])


def _decodes_or_refuses(fn, payload):
    try:
        fn(payload)
    except ProtocolError:
        pass


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=300), st.sampled_from(REQUEST_TYPES))
def test_random_bytes(payload, cls):
    _decodes_or_refuses(cls.decode, payload)
    _decodes_or_refuses(setpoints.decode_control, payload)
    _decodes_or_refuses(setpoints.decode_chunk, payload)
    _decodes_or_refuses(messages.decode_reply, payload)


@settings(max_examples=250, deadline=None)
@given(st.dictionaries(field_names, json_values, max_size=8), st.sampled_from(REQUEST_TYPES),
       st.booleans())
def test_random_json_objects(obj, cls, with_version):
    if with_version:
        obj = {**obj, "version": 1}
    payload = json.dumps(obj).encode()
    try:
        req = cls.decode(payload)
    except ProtocolError:
        return
    assert type(req).decode(req.encode()).to_dict() == req.to_dict()


@settings(max_examples=200, deadline=None)
@given(st.sampled_from(GOOD), st.data())
def test_mutated_valid_payloads(good, data):
    obj = json.loads(good)
    key = data.draw(st.sampled_from(sorted(obj)))
    obj[key] = data.draw(json_values)
    payload = json.dumps(obj).encode()
    for cls in REQUEST_TYPES:
        _decodes_or_refuses(cls.decode, payload)
    _decodes_or_refuses(setpoints.decode_control, payload)


CHUNK = setpoints.encode_chunk(setpoints.setpoint_records(
    5, np.arange(3) * 1_000_000, np.zeros((3, 3)), np.tile([0, 0, 0, 1.0], (3, 1)),
    np.tile([0, 0, 1.0], (3, 1)), np.zeros((3, 3)), last=True))


@settings(max_examples=250, deadline=None)
@given(st.lists(st.tuples(st.integers(0, len(CHUNK) - 1), st.integers(0, 255)), min_size=1,
                max_size=4), st.integers(0, len(CHUNK)))
def test_mutated_chunks(flips, cut):
    buf = bytearray(CHUNK)
    for i, b in flips:
        buf[i] = b
    for payload in (bytes(buf), bytes(buf[:cut])):
        try:
            chunk = setpoints.decode_chunk(payload)
        except ProtocolError:
            continue
        assert chunk.count >= 1 and np.isfinite(chunk.positions).all()
        assert setpoints.decode_chunk(setpoints.encode_chunk(chunk.records.copy(),
                                               send_time_ns=chunk.send_time_ns)).count \
            == chunk.count
