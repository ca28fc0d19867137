"""Every limit in protocol/README.md ("Limits") is the one the decoders enforce.

The README table is parsed; each row has a check here that sends a request exactly at the
limit (accepted) and one just over it (refused with the documented error code). A row added
to, or changed in, the README without a check here fails the first test.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from meshdmp.errors import ProtocolError
from meshdmp.protocol import codec
from meshdmp.protocol import messages
from meshdmp.protocol import setpoints

README = Path(__file__).resolve().parents[2] / "protocol" / "README.md"
SMALL = (messages.MeshesRequest, messages.GeometryRequest, messages.SkillsListRequest, messages.SkillGetRequest,
         messages.SkillDeleteRequest, messages.StreamStopRequest, messages.Request)
PLAN_LIKE = (messages.PlanRequest, messages.StreamStartRequest, messages.WarmupRequest)


def readme_limits() -> dict[str, tuple[str, str]]:
    """``what -> (limit, error)`` of the README's Limits table."""
    text = README.read_text(encoding="utf-8")
    section = text.split("\n## Limits\n", 1)[1].split("\n## ", 1)[0]
    rows = {}
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 3 and cells[0] not in ("what", "---"):
            rows[cells[0]] = (cells[1], cells[2].replace("`", ""))
    return rows


def refused(decode, payload) -> str | None:
    """The error code ``decode(payload)`` produces, or None if it was accepted."""
    try:
        decode(payload)
    except ProtocolError as exc:
        return messages.error_code(exc)
    return None


def padded(obj: dict, size: int) -> bytes:
    """``obj`` as JSON of exactly ``size`` bytes (whitespace before the closing brace)."""
    text = json.dumps(obj, separators=(",", ":"))
    return (text[:-1] + " " * (size - len(text)) + "}").encode()


def _demo(n: int) -> dict:
    t = (np.arange(n) * 0.001).tolist()
    return {"version": 1, "demo": {"t": t, "positions": [[0.0, 0.0, 0.0]] * n}}


def check_small_payloads(limit: str, code: str) -> None:
    assert limit == f"{messages.MAX_SMALL_REQUEST_BYTES // 1024} KiB"
    for cls in SMALL:
        obj = {"version": 1, **({"skill": "sk_1"} if issubclass(cls, messages.SkillRequest) else {})}
        assert refused(cls.decode, padded(obj, messages.MAX_SMALL_REQUEST_BYTES)) is None, cls
        assert refused(cls.decode, padded(obj, messages.MAX_SMALL_REQUEST_BYTES + 1)) == code, cls


def check_fit_payload(limit: str, code: str) -> None:
    assert limit == f"{messages.MAX_FIT_REQUEST_BYTES // 2**20} MiB"
    obj = {"version": 1, "demo": {"builtin": "figure8"}}
    assert refused(messages.FitRequest.decode, padded(obj, messages.MAX_FIT_REQUEST_BYTES)) is None
    assert refused(messages.FitRequest.decode, padded(obj, messages.MAX_FIT_REQUEST_BYTES + 1)) == code


def check_plan_payloads(limit: str, code: str) -> None:
    assert limit == f"{messages.MAX_PLAN_REQUEST_BYTES // 2**20} MiB"
    for cls in PLAN_LIKE:
        obj = {"version": 1, **({"centres": [[0.0, 0.0, 0.0]]} if cls is messages.WarmupRequest
                                else {"skill": "sk_1"})}
        assert refused(cls.decode, padded(obj, messages.MAX_PLAN_REQUEST_BYTES)) is None, cls
        assert refused(cls.decode, padded(obj, messages.MAX_PLAN_REQUEST_BYTES + 1)) == code, cls


def check_demo_samples(limit: str, code: str) -> None:
    assert limit == f"{messages.MIN_DEMO_SAMPLES} .. {messages.MAX_DEMO_SAMPLES:,}"
    low, high = code.split(" / ")
    fit = messages.FitRequest.decode
    assert refused(fit, json.dumps(_demo(messages.MIN_DEMO_SAMPLES - 1))) == low
    assert refused(fit, json.dumps(_demo(messages.MIN_DEMO_SAMPLES))) is None
    assert refused(fit, json.dumps(_demo(messages.MAX_DEMO_SAMPLES))) is None
    assert refused(fit, json.dumps(_demo(messages.MAX_DEMO_SAMPLES + 1))) == high
    builtin = {"version": 1, "demo": {"builtin": "figure8", "dt": 0.001}}
    for period, expected in ((0.009, low), (100.0, None), (100.002, high)):
        builtin["demo"]["period"] = period
        assert refused(fit, json.dumps(builtin)) == expected, period


def check_path_points(limit: str, code: str) -> None:
    assert limit == f"{messages.MAX_PATH_POINTS:,}" == f"{messages.MAX_WARM_CENTRES:,}"
    for n, expected in ((messages.MAX_PATH_POINTS, None), (messages.MAX_PATH_POINTS + 1, code)):
        rows = [[0.0, 0.0, 0.0]] * n
        path = {"t": list(range(n)), "points": rows}
        for cls in (messages.PlanRequest, messages.StreamStartRequest):
            obj = {"version": 1, "skill": "sk_1", "centre_path": path}
            assert refused(cls.decode, json.dumps(obj)) == expected, (cls, n)
        for field in ("centres", "path"):
            obj = {"version": 1, field: rows}
            assert refused(messages.WarmupRequest.decode, json.dumps(obj)) == expected, (field, n)


def check_plan_samples(limit: str, code: str) -> None:
    assert limit == f"{messages.MAX_PLAN_SAMPLES:,}"
    dt = 0.001
    at = (messages.MAX_PLAN_SAMPLES - 1) * dt
    for duration, expected in ((at, None), (at + dt, code)):
        obj = {"version": 1, "skill": "sk_1", "duration": duration, "dt": dt}
        assert refused(messages.PlanRequest.decode, json.dumps(obj)) == expected, duration


def check_stream_setpoints(limit: str, code: str) -> None:
    assert limit == f"{messages.MAX_STREAM_SETPOINTS:,}"
    rate = 1001.0  # 600,000 set-points inside the 600 s duration limit
    at = (messages.MAX_STREAM_SETPOINTS - 1) / rate
    for duration, expected in ((at, None), (at + 1.0 / rate, code)):
        obj = {"version": 1, "skill": "sk_1", "duration": duration, "rate_hz": rate}
        assert refused(messages.StreamStartRequest.decode, json.dumps(obj)) == expected, duration


def check_duration(limit: str, code: str) -> None:
    assert limit == f"{messages.MAX_DURATION_S:g} s"
    for duration, expected in ((messages.MAX_DURATION_S, None), (messages.MAX_DURATION_S + 1e-3, code)):
        obj = {"version": 1, "skill": "sk_1", "duration": duration, "dt": 0.1}
        assert refused(messages.PlanRequest.decode, json.dumps(obj)) == expected
        obj = {"version": 1, "skill": "sk_1", "duration": duration, "rate_hz": 10.0}
        assert refused(messages.StreamStartRequest.decode, json.dumps(obj)) == expected


def _chunk(n: int) -> bytes:
    rec = setpoints.setpoint_records(0, np.arange(n) * 1000, np.zeros((n, 3)),
                              np.tile([0, 0, 0, 1.0], (n, 1)), np.tile([0, 0, 1.0], (n, 1)),
                              np.zeros((n, 3)), last=True)
    return setpoints.encode_chunk(rec)


def check_chunk_records(limit: str, code: str) -> None:
    assert limit == f"1..{setpoints.MAX_CHUNK_RECORDS}" and code == "decoder refuses"
    assert setpoints.decode_chunk(_chunk(setpoints.MAX_CHUNK_RECORDS)).count == setpoints.MAX_CHUNK_RECORDS
    assert setpoints.decode_chunk(_chunk(1)).count == 1
    over = bytearray(_chunk(1))
    for count in (0, setpoints.MAX_CHUNK_RECORDS + 1):
        struct_fields = list(setpoints.CHUNK_HEADER.unpack_from(over, 0))
        struct_fields[4] = count
        payload = setpoints.CHUNK_HEADER.pack(*struct_fields) + bytes(over[32:]) * max(count, 1)
        with pytest.raises(ProtocolError, match="count"):
            setpoints.decode_chunk(payload)


def check_control_message(limit: str, code: str) -> None:
    assert limit == f"{setpoints.MAX_CONTROL_BYTES // 1024} KiB" and code == "decoder refuses"
    obj = json.loads(setpoints.StreamEnd(3, "completed", "").encode())
    assert refused(setpoints.decode_control, padded(obj, setpoints.MAX_CONTROL_BYTES)) is None
    assert refused(setpoints.decode_control, padded(obj, setpoints.MAX_CONTROL_BYTES + 1)) is not None


def check_names(limit: str, code: str) -> None:
    assert limit == f"{messages.MAX_NAME_LEN} characters"
    for n, expected in ((messages.MAX_NAME_LEN, None), (messages.MAX_NAME_LEN + 1, code)):
        obj = {"version": 1, "name": "n" * n, "demo": {"builtin": "figure8"}}
        assert refused(messages.FitRequest.decode, json.dumps(obj)) == expected


def check_coordinates(limit: str, code: str) -> None:
    assert limit == "magnitude ≤ 1e6 (m, s)" and codec.MAX_ABS_VALUE == 1e6
    for x, expected in ((codec.MAX_ABS_VALUE, None), (codec.MAX_ABS_VALUE * 1.0001, code),
                        (-1e308, code), (10**400, code)):
        p = [0.0, x, 0.0]
        for obj, cls in (({"skill": "sk_1", "start": p}, messages.PlanRequest),
                         ({"skill": "sk_1", "centre": p}, messages.StreamStartRequest),
                         ({"centres": [p]}, messages.WarmupRequest),
                         ({"demo": {"builtin": "figure8", "centre": p}}, messages.FitRequest)):
            assert refused(cls.decode, json.dumps({"version": 1, **obj})) == expected, (cls, x)
    t = {"version": 1, "demo": {"t": [0.0] * 9 + [2e6], "positions": [[0.0, 0.0, 0.0]] * 10}}
    assert refused(messages.FitRequest.decode, json.dumps(t)) == code


CHECKS = {
    "request payload: meshes, geometry, skills, stop, status": check_small_payloads,
    "request payload: fit": check_fit_payload,
    "request payload: plan, stream start, warm-up": check_plan_payloads,
    "demonstration samples": check_demo_samples,
    "centre path points, warm-up centres, warm-up path": check_path_points,
    "plan samples (`duration / dt + 1`)": check_plan_samples,
    "stream set-points (`duration * rate_hz + 1`)": check_stream_setpoints,
    "duration": check_duration,
    "chunk records": check_chunk_records,
    "stream control message": check_control_message,
    "names (skill name)": check_names,
    "coordinates and times in arrays and points (`start`, `centre`, demonstrations, centre "
    "paths, warm-up)": check_coordinates,
}


def test_every_documented_limit_has_a_check():
    assert sorted(readme_limits()) == sorted(CHECKS)


@pytest.mark.parametrize("what", sorted(CHECKS))
def test_documented_limit_is_enforced(what):
    limit, code = readme_limits()[what]
    CHECKS[what](limit, code)
