"""Round-trip and bad-input tests of every request, the reply envelope and the keys."""

from __future__ import annotations

import json

import numpy as np
import pytest

from meshdmp.errors import (
    MessageTooLargeError,
    NotFoundError,
    OffSurfaceError,
    ProtocolError,
    UnsupportedVersionError,
)
from meshdmp.protocol import keys
from meshdmp.protocol import messages

rng = np.random.default_rng(2235)
T = np.arange(20) * 0.1
X = rng.normal(size=(20, 3))

REQUESTS = [
    messages.MeshesRequest(),
    messages.SkillsListRequest(),
    messages.SkillGetRequest(skill="sk_0123abcd"),
    messages.SkillDeleteRequest(skill="sk_0123abcd"),
    messages.StreamStopRequest(),
    messages.FitRequest(),
    messages.FitRequest(demo=messages.Demonstration(t=T, positions=X), n_basis=15, alpha=10.0,
                   name="wipe", frame="velocity"),
    messages.FitRequest(demo=messages.Demonstration(t=T, positions=X, period=0.7)),  # a recording, period given
    messages.FitRequest(demo=messages.Demonstration(builtin="figure8", period=1.5, dt=0.002,
                                          amplitude=0.3, centre=np.array([0.0, 0.1, 0.2]))),
    messages.PlanRequest(skill="sk_1", duration=2.0, dt=0.002),
    messages.PlanRequest(skill="sk_1", start=np.array([1.0, 0, 0.5]), centre=np.zeros(3),
                    orientation=False, cutoff_hz=2.0, period=1.25),
    messages.PlanRequest(skill="sk_1", centre_path=messages.CentrePath(t=np.array([0.0, 1.0, 2.0]),
                                                             points=np.eye(3))),
    messages.StreamStartRequest(skill="sk_1", stream_id="bridge-1", rate_hz=500.0, chunk_size=5,
                           lead_s=0.1, delay_s=0.0, duration=3.0),
    messages.StreamStartRequest(skill="sk_1"),
    messages.WarmupRequest(centres=np.zeros((2, 3))),
    messages.WarmupRequest(path=np.eye(3), spacing=0.1, radius=0.5),
]


@pytest.mark.parametrize("req", REQUESTS, ids=lambda r: type(r).__name__)
def test_every_request_round_trips_and_carries_the_version(req):
    payload = req.encode()
    obj = json.loads(payload)
    assert obj["version"] == 1
    back = type(req).decode(payload)
    assert back.to_dict() == req.to_dict()


@pytest.mark.parametrize("cls", sorted({type(r) for r in REQUESTS}, key=lambda c: c.__name__))
def test_every_request_refuses_versions_garbage_and_unknown_fields(cls):
    good = json.loads([r for r in REQUESTS if type(r) is cls][0].encode())
    with pytest.raises(UnsupportedVersionError, match="version 2"):
        cls.decode(json.dumps({**good, "version": 2}))
    with pytest.raises(ProtocolError, match="missing required field `version`"):
        cls.decode(json.dumps({k: v for k, v in good.items() if k != "version"}))
    with pytest.raises(ProtocolError, match="unknown field `bogus`"):
        cls.decode(json.dumps({**good, "bogus": 1}))
    with pytest.raises(ProtocolError, match="no payload"):
        cls.decode(b"")
    with pytest.raises(ProtocolError, match="not valid JSON"):
        cls.decode(b"{\"version\": 1,")
    with pytest.raises(ProtocolError, match="UTF-8"):
        cls.decode(b"\x80\x81")
    with pytest.raises(ProtocolError, match="Expected `object`, got `array`"):
        cls.decode(b"[1]")
    with pytest.raises(MessageTooLargeError, match="limit"):
        cls.decode(b" " * (cls.MAX_BYTES + 1))


def _plan(**fields):
    return json.dumps({"version": 1, "skill": "sk_1", **fields})


@pytest.mark.parametrize("payload, error, match", [
    (_plan(duration="long"), ProtocolError, r"Expected `float`, got `str` - at `\$.duration`"),
    (_plan(duration=True), ProtocolError, r"Expected `float`, got `bool` - at `\$.duration`"),
    (_plan(duration=-1), ProtocolError, r"Expected `float` >= 0.001 - at `\$.duration`"),
    (_plan(duration=1e6), ProtocolError, r"Expected `float` <= 600.0 - at `\$.duration`"),
    (_plan(dt=0), ProtocolError, r"`float` >= 0.0001 - at `\$.dt`"),
    (_plan(duration=600, dt=0.001), MessageTooLargeError, "samples, over the limit"),
    ('{"version": 1, "skill": "sk_1", "duration": NaN}', ProtocolError, "NaN"),
    ('{"version": 1, "skill": "sk_1", "duration": Infinity}', ProtocolError, "Infinity"),
    (_plan(start=[1, 2]), ProtocolError, r"`array` of length 3 - at `\$.start`"),
    (_plan(start=[1, "a", 2]), ProtocolError, r"Expected `float`, got `str` - at `\$.start\[1\]`"),
    (_plan(start=[1, True, 2]), ProtocolError, r"got `bool` - at `\$.start\[1\]`"),
    (_plan(centre=[0, 0, 0], centre_path={"t": [0], "points": [[0, 0, 0]]}), ProtocolError,
     "not both"),
    (_plan(centre_path={"t": [0, 0], "points": [[0, 0, 0], [1, 1, 1]]}), ProtocolError,
     "strictly increasing"),
    (_plan(centre_path={"t": [0, 1], "points": [[0, 0, 0]]}), ProtocolError,
     r"`points` has 1 - at `\$.centre_path`"),
    (_plan(centre_path={"t": list(range(10_001)), "points": [[0, 0, 0]] * 10_001}),
     MessageTooLargeError, r"10001 entries, over the limit of 10000 - at `\$.centre_path.t`"),
    (_plan(tool={"radus": 0.1}), ProtocolError,
     r"unknown field `radus` - at `\$.tool`; allowed: every, length, radius, tip_length"),
    (_plan(tool={"radius": 0.01, "length": 0.01, "tip_length": 0.02}), ProtocolError,
     "`tip_length` .* must not exceed `length`"),
    (_plan(centre_path=[1, 2]), ProtocolError, "centre_path"),
    (_plan(orientation=1), ProtocolError, r"Expected `bool`, got `int` - at `\$.orientation`"),
    (json.dumps({"version": 1, "skill": "a/b"}), ProtocolError,
     r"1 to 64 characters from A-Z a-z 0-9 _ - \(an id\) - at `\$.skill`"),
    (json.dumps({"version": 1, "skill": "sk\n"}), ProtocolError, r"an id\) - at `\$.skill`"),
    (json.dumps({"version": 1, "skill": 7}), ProtocolError, r"got `int` - at `\$.skill`"),
    (json.dumps({"version": 1}), ProtocolError, "missing required field `skill`"),
    (_plan(start=[10**400, 0, 0]), ProtocolError, r"out of range - at `\$.start\[0\]`"),
    (_plan(start=[2e6, 0, 0]), ProtocolError, r"<= 1000000.0 - at `\$.start\[0\]`"),
    (_plan(limits={"max_speed": 0}), ProtocolError, r">= 1e-09 - at `\$.limits.max_speed`"),
])
def test_plan_request_bad_fields_name_the_field(payload, error, match):
    with pytest.raises(error, match=match):
        messages.PlanRequest.decode(payload)


def _fit(demo, **fields):
    return json.dumps({"version": 1, "demo": demo, **fields})


@pytest.mark.parametrize("payload, error, match", [
    (_fit({"t": [0, 1], "positions": [[0, 0, 0]] * 2}), ProtocolError, "at least 10"),
    (_fit({"t": list(range(12)), "positions": [[0, 0, 0]] * 11}), ProtocolError,
     r"`t` has 12 samples but `positions` has 11; .* - at `\$.demo`"),
    (_fit({"t": [0] * 12, "positions": [[0, 0, 0]] * 12}), ProtocolError, "strictly"),
    (_fit({"t": list(range(12)), "positions": [[0, 0]] * 12}), ProtocolError,
     r"`array` of length 3 - at `\$.demo.positions\[0\]`"),
    (_fit({"t": list(range(12)), "positions": [[0, 0, 0]] * 11 + [[0, 0, None]]}),
     ProtocolError, r"got `null` - at `\$.demo.positions\[11\]\[2\]`"),
    (_fit({"t": list(range(12))}), ProtocolError, r"missing required field `positions`.* - at `\$.demo`"),
    (_fit({"builtin": "circle"}), ProtocolError, r"at `\$.demo.builtin`; expected one of: figure8"),
    (_fit({"builtin": "figure8", "t": list(range(12))}), ProtocolError, "`t` is for a recorded"),
    (_fit({"t": list(range(12)), "positions": [[0, 0, 0]] * 12, "amplitude": 1}), ProtocolError,
     "`amplitude` is for a built-in"),
    (_fit({"builtin": "figure8", "period": 100, "dt": 0.0001}), MessageTooLargeError,
     "over the limit"),
    (_fit({"builtin": "figure8", "colour": "red"}), ProtocolError,
     r"unknown field `colour` - at `\$.demo`; allowed: amplitude, builtin, centre, dt, period"),
    (_fit({"t": list(range(12)), "positions": [[0, 0, 0]] * 12, "period": -1}), ProtocolError,
     r">= 0.001 - at `\$.demo.period`"),
    (_fit({"t": list(range(12)), "positions": [[0, 0, 0]] * 12, "period": "2 s"}), ProtocolError,
     r"got `str` - at `\$.demo.period`"),
    (_fit([1, 2]), ProtocolError, r"Expected `object`, got `array` - at `\$.demo`"),
    (json.dumps({"version": 1}), ProtocolError, "missing required field `demo`"),
    (_fit({"builtin": "figure8"}, n_basis=0), ProtocolError, r"`int` >= 1 - at `\$.n_basis`"),
    (_fit({"builtin": "figure8"}, n_basis=2.5), ProtocolError, r"got `float` - at `\$.n_basis`"),
    (_fit({"builtin": "figure8"}, name="x" * 200), ProtocolError,
     r"`str` of length <= 128 - at `\$.name`"),
])
def test_fit_request_bad_fields(payload, error, match):
    with pytest.raises(error, match=match):
        messages.FitRequest.decode(payload)


def test_demo_sample_limit_is_enforced():
    n = messages.MAX_DEMO_SAMPLES + 1
    payload = _fit({"t": [0.0] * n, "positions": [[0, 0, 0]] * n})
    with pytest.raises(MessageTooLargeError, match=r"100001 entries, over the limit of 100000 - at `\$.demo.t`"):
        messages.FitRequest.decode(payload)


def test_stream_request_defaults_and_limits():
    req = messages.StreamStartRequest.decode(json.dumps({"version": 1, "skill": "sk_1"}))
    assert req.rate_hz is None and req.chunk_size is None  # the server's defaults apply
    full = req.with_defaults({"chunk_size": 20})
    assert (full.rate_hz, full.chunk_size, full.lead_s, full.delay_s) == (1000.0, 20, 0.05, 0.2)
    assert full.dt == pytest.approx(0.001) and full.n_samples == 15001
    with pytest.raises(ProtocolError, match="unknown field `dt`"):
        messages.StreamStartRequest.decode(json.dumps({"version": 1, "skill": "s", "dt": 0.01}))
    with pytest.raises(MessageTooLargeError, match="set-points"):
        messages.StreamStartRequest.decode(json.dumps({"version": 1, "skill": "s",
                                                  "duration": 600, "rate_hz": 5000}))
    with pytest.raises(ProtocolError, match=r"\(an id\) - at `\$.stream_id`"):
        messages.StreamStartRequest.decode(json.dumps({"version": 1, "skill": "s",
                                                  "stream_id": "a*"}))
    with pytest.raises(ProtocolError, match=r"<= 1000 - at `\$.chunk_size`"):
        messages.StreamStartRequest.decode(json.dumps({"version": 1, "skill": "s",
                                                  "chunk_size": 1001}))


def test_warmup_request_needs_centres_or_path():
    with pytest.raises(ProtocolError, match="give `centres`"):
        messages.WarmupRequest.decode(json.dumps({"version": 1}))
    with pytest.raises(MessageTooLargeError):
        messages.WarmupRequest.decode(json.dumps({"version": 1, "centres": [[0, 0, 0]] * 10_001}))


def test_centre_path_interpolates_and_holds_its_ends():
    path = messages.CentrePath(t=np.array([0.0, 2.0]), points=np.array([[0, 0, 0], [2.0, 4, 0]]))
    np.testing.assert_allclose(path(1.0), [1, 2, 0])
    np.testing.assert_allclose(path(-1.0), [0, 0, 0])
    np.testing.assert_allclose(path(5.0), [2, 4, 0])


def test_reply_envelopes():
    ok = messages.ok_reply("srv", skills=[])
    assert messages.decode_reply(messages.encode(ok)) == ok
    err = messages.error_reply_for("srv", NotFoundError("no skill 'x'"))
    assert err["error"] == {"code": "not_found", "message": "no skill 'x'"}
    assert messages.decode_reply(messages.encode(err))["ok"] is False
    with pytest.raises(ProtocolError, match="missing required field `ok`"):
        messages.decode_reply(b'{"version": 1}')
    with pytest.raises(ProtocolError, match="carries `error`"):
        messages.decode_reply(b'{"version": 1, "ok": false}')
    with pytest.raises(UnsupportedVersionError):
        messages.decode_reply(b'{"version": 3, "ok": true}')
    with pytest.raises(ProtocolError, match="not JSON compliant"):
        messages.encode({"x": float("nan")})


@pytest.mark.parametrize("exc, code", [
    (UnsupportedVersionError("v"), "unsupported_version"),
    (MessageTooLargeError("big"), "too_large"),
    (ProtocolError("bad"), "bad_request"),
    (NotFoundError("none"), "not_found"),
    (OffSurfaceError("far"), "invalid"),
    (ZeroDivisionError("bug"), "internal"),
])
def test_error_codes(exc, code):
    rep = messages.error_reply_for("srv", exc)
    assert rep["error"]["code"] == code
    if code == "internal":
        assert "still up" in rep["error"]["message"]


def test_keys_are_versioned_and_refuse_unsafe_names():
    assert keys.plan_key("paper_surface") == "meshdmp/v1/plan/paper_surface"
    assert keys.fit_key("bunny.v2") == "meshdmp/v1/fit/bunny.v2"
    assert keys.meshes_key() == "meshdmp/v1/meshes/*"
    assert keys.warmup_key("m").startswith("meshdmp/v1/admin/")
    assert keys.SKILLS_DELETE.startswith("meshdmp/v1/admin/")
    assert keys.stream_id_of(keys.setpoints_key("s-1")) == "s-1"
    for bad in ("a/b", "*", "", "x" * 65, "$a", "..", "a b"):
        with pytest.raises(ProtocolError):
            keys.check_mesh_name(bad)
    for bad in ("a.b", "a/b", "**", ""):
        with pytest.raises(ProtocolError):
            keys.check_id(bad, what="stream id")
    with pytest.raises(ProtocolError, match="not a stream key"):
        keys.stream_id_of("meshdmp/v1/plan/x")


def test_a_fit_frame_is_centre_or_velocity():
    good = json.loads(messages.FitRequest(frame="centre").encode())
    assert messages.FitRequest.decode(json.dumps(good)).frame == "centre"
    with pytest.raises(ProtocolError, match="expected one of: centre, velocity"):
        messages.FitRequest.decode(json.dumps({**good, "frame": "world"}))


def test_another_version_is_refused_as_such_whatever_else_it_carries():
    # the version is checked before the fields: a version-2 request with fields this side
    # does not know (or of other types) is unsupported_version, not bad_request
    for cls in (messages.PlanRequest, messages.FitRequest, messages.MeshesRequest):
        with pytest.raises(UnsupportedVersionError, match="version 2; this side speaks version 1"):
            cls.decode(json.dumps({"version": 2, "skill": 7, "demo": "x", "v2_field": [1]}))
    with pytest.raises(ProtocolError, match=r"Expected `int`, got `str` - at `\$.version`"):
        messages.PlanRequest.decode(json.dumps({"version": "1", "skill": "sk_1"}))


def test_arrays_are_held_as_float64_numpy_and_defaults_are_not_sent():
    req = messages.FitRequest.decode(json.dumps({"version": 1, "demo": {
        "t": list(range(12)), "positions": [[i, 0, 1] for i in range(12)]}}))
    assert req.demo.t.dtype == np.float64 and req.demo.t.shape == (12,)
    assert req.demo.positions.shape == (12, 3) and req.demo.positions[3, 0] == 3.0
    plan = messages.PlanRequest.decode(json.dumps({"version": 1, "skill": "sk_1", "start": [1, 2, 3],
                                              "limits": {"max_speed": 0.5}}))
    assert plan.start.tolist() == [1.0, 2.0, 3.0] and plan.limits.max_speed == 0.5
    assert plan.limits.max_jump == 0.005  # absent limits: MotionLimits' defaults
    assert json.loads(messages.PlanRequest(skill="sk_1").encode()) == {"version": 1, "skill": "sk_1"}


def test_a_null_member_is_an_absent_one_as_version_1_always_read_it():
    # a client may send `null` for a field it leaves to the server; a null coordinate is refused
    req = messages.PlanRequest.decode(json.dumps({"version": 1, "skill": "sk_1", "duration": None,
                                             "cutoff_hz": None, "tool": None,
                                             "limits": {"max_speed": None}}))
    plain = messages.PlanRequest.decode(json.dumps({"version": 1, "skill": "sk_1", "limits": {}}))
    assert req.encode() == plain.encode()
    fit = messages.FitRequest.decode(_fit({"builtin": "figure8", "period": None, "amplitude": None},
                                     n_basis=None))
    assert fit.encode() == messages.FitRequest.decode(_fit({"builtin": "figure8"})).encode()
    with pytest.raises(ProtocolError, match=r"missing required field `skill`"):
        messages.PlanRequest.decode(json.dumps({"version": 1, "skill": None}))
    with pytest.raises(ProtocolError, match=r"got `null` - at `\$.start\[1\]`"):
        messages.PlanRequest.decode(json.dumps({"version": 1, "skill": "s", "start": [0, None, 0]}))
