"""Hostile input through every request handler and decoder, without a session.

Each case is one payload handed to the code the server runs for a query of that kind:
``Server._light`` (meshes, skills, skill get/delete, status) and the worker entry points
``workers.run_fit / run_plan / run_stream_plan / run_warmup`` (in this process, on a real
catalog: the built-in ``plane`` and a fitted skill), plus the stream decoders and the
bridge's ingest. Payloads: random bytes, truncated/padded/flipped valid requests, objects
of hostile values (wrong types, NaN/Infinity/1e999 tokens, 400-digit integers, huge and
ragged arrays, unknown fields and versions), mutations of valid requests at every depth,
and payloads over every size limit.

Every case must end, within :data:`HANG_S` (a SIGALRM deadline per case), with replies that
are structured: a version-1 reply object, ``ok`` or an error whose code is one of
``ERROR_CODES`` and never ``internal`` (a crash caught by the server). Memory stays bounded
(peak RSS growth below :data:`MAX_RSS_GROWTH_MB`). The case count is printed at the end
(at least 10,000 per run); ``MESHDMP_FUZZ_SCALE`` multiplies it.
"""

from __future__ import annotations

import collections
import copy
import json
import math
import os
import random
import resource
import signal
import struct
import time
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from meshdmp.client.bridge import Bridge, BridgeConfig
from meshdmp.errors import ProtocolError
from meshdmp.protocol import messages
from meshdmp.protocol import setpoints
from meshdmp.client.robot import SimulatedImpedanceRobot
from meshdmp.server import workers
from meshdmp.server.config import ServerConfig, mesh_spec
from meshdmp.server.service import Server
from meshdmp.server.store import SkillStore

#: a case taking longer than this is a hang (s); the slowest legitimate case here is ~1 s
HANG_S = 15.0
#: deadline for plan / stream_start cases: a *valid* mutant may ask for the documented maximum
#: (600 s of motion with a moving centre, 600,000 steps), which takes ~16 s for 432 s on this
#: loaded 2-core machine (seed 9078 of test_mutated_valid_requests): legitimate work, not a hang
PLAN_HANG_S = 60.0
MAX_RSS_GROWTH_MB = 600
SCALE = float(os.environ.get("MESHDMP_FUZZ_SCALE", "1"))
MESH = "plane"

#: kind -> request class (the decoder the server applies to that key's payloads)
KINDS = {"meshes": messages.MeshesRequest, "skills_list": messages.SkillsListRequest,
         "skill_get": messages.SkillGetRequest, "skill_delete": messages.SkillDeleteRequest,
         "status": messages.Request, "stream_stop": messages.StreamStopRequest, "fit": messages.FitRequest,
         "plan": messages.PlanRequest, "stream_start": messages.StreamStartRequest,
         "warmup": messages.WarmupRequest}
LIGHT = ("meshes", "skills_list", "skill_get", "skill_delete", "status")

CASES: collections.Counter = collections.Counter()
SLOWEST: dict[str, float] = collections.defaultdict(float)
SPENT: dict[str, float] = collections.defaultdict(float)
CODES: collections.Counter = collections.Counter()


def _n(k: int) -> int:
    return max(10, int(k * SCALE))


class _Hang(Exception):
    pass


def _alarm(signum, frame):
    raise _Hang("a case ran longer than its deadline "
                f"({HANG_S} s, {PLAN_HANG_S} s for plan/stream_start)")


class Service:
    """The server's request path, in this process."""

    def __init__(self, tmp) -> None:
        db = tmp / "skills.sqlite"
        self.config = ServerConfig(server_id="fuzz", meshes=[mesh_spec(MESH)],
                                   skills_db=str(db), worker_nice=0)
        self.saved = (workers._CATALOG, workers._INIT_ERROR, workers._STREAM_DEFAULTS)
        workers._init(self.config.to_dict(), None, None)
        assert workers._INIT_ERROR is None, workers._INIT_ERROR
        self.server = Server(self.config)  # not started: no session, no processes
        self.server.store = SkillStore(db)
        self.server.mesh_infos = {MESH: workers._catalog().mesh(MESH).info()}
        fit = json.loads(workers.run_fit(MESH, messages.FitRequest(
            demo=messages.Demonstration(builtin="figure8", period=1.0, dt=0.01),
            n_basis=5).encode())[0])
        assert fit["ok"], fit
        self.skill = fit["skill"]["id"]
        self.keep = json.loads(workers.run_fit(MESH, messages.FitRequest(
            demo=messages.Demonstration(builtin="figure8", period=1.0, dt=0.01)).encode())[0])

    def close(self) -> None:
        workers._CATALOG, workers._INIT_ERROR, workers._STREAM_DEFAULTS = self.saved
        self.server.pool.progress.close()
        self.server.pool.progress.join_thread()

    def answer(self, kind: str, payload: bytes) -> list[bytes]:
        """The encoded replies the server would send for ``payload`` on a ``kind`` key."""
        if kind in LIGHT:
            try:
                rep = self.server._light(kind, MESH, payload, None)
            except Exception as exc:  # what Server._handle does
                rep = messages.error_reply_for(self.server.id, exc)
            return [messages.encode(rep)]
        if kind == "stream_stop":  # the stop itself needs the streamer: decode only
            try:
                messages.StreamStopRequest.decode(payload)
                rep = messages.ok_reply(self.server.id, stopped=[])
            except Exception as exc:
                rep = messages.error_reply_for(self.server.id, exc)
            return [messages.encode(rep)]
        if kind == "fit":
            return workers.run_fit(MESH, payload)
        if kind == "plan":
            return workers.run_plan(MESH, payload)
        if kind == "warmup":
            return workers.run_warmup(MESH, payload, 1, 1)
        records, meta = workers.run_stream_plan(MESH, payload)
        if records is None:
            return [meta]
        # what the server then hands to its streamer: a header and valid chunks
        from meshdmp.server.streaming import make_header

        header = make_header(records, meta, meta["stream_id"] or "fuzz", self.server.id)
        setpoints.decode_control(header.encode())
        for s in range(0, len(records), header.chunk_size):
            setpoints.decode_chunk(setpoints.encode_chunk(records[s:s + header.chunk_size]))
        return [messages.encode(messages.ok_reply(self.server.id, n=len(records)))]

    def check(self, kind: str, payload: bytes | str) -> list[dict[str, Any]]:
        """Run one case under the deadline; assert every reply is structured."""
        if isinstance(payload, str):
            payload = payload.encode("utf-8", "surrogatepass")
        previous = signal.signal(signal.SIGALRM, _alarm)
        signal.setitimer(signal.ITIMER_REAL, PLAN_HANG_S if kind in ("plan", "stream_start") else HANG_S)
        t0 = time.perf_counter()
        try:
            raw = self.answer(kind, payload)
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, previous)
        elapsed = time.perf_counter() - t0
        SLOWEST[kind] = max(SLOWEST[kind], elapsed)
        SPENT[kind] += elapsed
        CASES[kind] += 1
        assert raw, f"{kind}: no reply"
        replies = [messages.decode_reply(r) for r in raw]  # structured: version 1, ok, error
        for rep in replies:
            if rep["ok"]:
                CODES["ok"] += 1
                continue
            code = rep["error"]["code"]
            CODES[code] += 1
            assert code in messages.ERROR_CODES and code != messages.INTERNAL, (kind, payload[:300], rep)
            assert rep["error"]["message"].strip(), rep
        return replies


@pytest.fixture(scope="module")
def service(tmp_path_factory):
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    svc = Service(tmp_path_factory.mktemp("fuzz"))
    svc.rss0_kb = rss0
    yield svc
    svc.close()


# -- payload building -------------------------------------------------------------------------

class Raw:
    """A JSON token written as is (NaN, 1e999, a 400-digit integer, a huge array, ...)."""

    def __init__(self, text: str) -> None:
        self.text = text

    def __repr__(self) -> str:
        return f"Raw({self.text[:40]!r}{'...' if len(self.text) > 40 else ''})"


def render(obj: Any) -> str:
    """JSON text of ``obj`` with :class:`Raw` tokens inlined (NaN/inf floats as tokens)."""
    if isinstance(obj, Raw):
        return obj.text
    if isinstance(obj, dict):
        return "{" + ",".join(f"{json.dumps(str(k))}:{render(v)}" for k, v in obj.items()) + "}"
    if isinstance(obj, (list, tuple)):
        return "[" + ",".join(render(v) for v in obj) + "]"
    return json.dumps(obj)  # floats nan/inf become NaN/Infinity tokens


ROWS = {n: Raw("[" + ",".join(["[0.0,0.0,0.0]"] * n) + "]")
        for n in (messages.MAX_PATH_POINTS + 1, messages.MAX_DEMO_SAMPLES + 1)}
TOKENS = [Raw("NaN"), Raw("-Infinity"), Raw("Infinity"), Raw("1e999"), Raw("-1e999"),
          Raw("1" + "0" * 400), Raw("-" + "9" * 400), Raw("1" * 5000), Raw("1e-400"),
          Raw("[" * 50_000), Raw("[" * 3000 + "]" * 3000), *ROWS.values(),
          Raw("[" + ",".join(["1"] * 200_000) + "]"), Raw('"' + "x" * 70_000 + '"')]
NUMBERS = [0, -1, 1, 2, 3, 20, 0.5, 0.01, 1e-4, -0.0, 1e-9, 5e-324, 1e308, -1e308, 10**30,
           -(10**30), 2**63, 2**64 + 1, 1.5, 0.001]
STRINGS = ["", "x", "sk_0000000000000000", "../../etc/passwd", "a" * 129, "\u0000", "é",
           "figure8", "NaN", "1", "sk_", "*", "meshdmp/v1/**"]

scalars = (st.sampled_from(NUMBERS) | st.sampled_from(STRINGS) | st.sampled_from(TOKENS)
           | st.none() | st.booleans() | st.integers() | st.floats()
           | st.text(max_size=12))
hostile = st.recursive(
    scalars,
    lambda inner: (st.lists(inner, max_size=4)
                   | st.lists(st.lists(st.sampled_from(NUMBERS) | st.floats(), min_size=0,
                                       max_size=4), max_size=6)
                   | st.dictionaries(st.text(max_size=10) | st.sampled_from(
                       ["t", "positions", "points", "builtin", "period", "dt", "radius",
                        "length", "version", "type"]), inner, max_size=5)),
    max_leaves=10)


def good_requests(skill: str) -> dict[str, list[dict[str, Any]]]:
    """Cheap valid requests per kind (the seeds of the mutations)."""
    t = (np.arange(12) * 0.1).tolist()
    X = [[np.cos(5 * x), np.sin(5 * x), 0.0] for x in t]
    path = {"t": [0.0, 0.005, 0.01], "points": [[0.0, 0.0, 0.0], [0.1, 0.0, 0.0],
                                                 [0.1, 0.1, 0.0]]}
    plan = {"version": 1, "skill": skill, "duration": 0.01, "start": [0.5, 0.0, 0.0]}
    return {
        "meshes": [{"version": 1}], "skills_list": [{"version": 1}],
        "status": [{"version": 1}], "stream_stop": [{"version": 1}],
        "skill_get": [{"version": 1, "skill": skill}],
        "skill_delete": [{"version": 1, "skill": "sk_0000000000000000"}],
        "fit": [{"version": 1, "n_basis": 3, "name": "f",
                 "demo": {"builtin": "figure8", "period": 0.1, "dt": 0.01}},
                {"version": 1, "n_basis": 3, "alpha": 10.0, "demo": {"t": t, "positions": X}}],
        "plan": [plan, {**plan, "centre_path": path, "dt": 0.005, "orientation": False},
                 {**plan, "centre": [0.0, 0.0, 0.0], "cutoff_hz": 2.0}],
        "stream_start": [{**plan, "stream_id": "fz", "rate_hz": 500.0, "chunk_size": 7,
                          "lead_s": 0.0, "delay_s": 0.0},
                         {**plan, "centre_path": path}],
        "warmup": [{"version": 1, "centres": [[0.0, 0.0, 0.0]]},
                   {"version": 1, "path": [[0.0, 0.0, 0.0], [0.1, 0.0, 0.0]], "spacing": 0.05,
                    "radius": 0.2}],
    }


def _paths(obj: Any, prefix: tuple = ()) -> list[tuple]:
    out = []
    items = obj.items() if isinstance(obj, dict) else enumerate(obj) \
        if isinstance(obj, list) else []
    for k, v in items:
        out.append(prefix + (k,))
        out.extend(_paths(v, prefix + (k,)))
    return out


def _parent(obj: Any, path: tuple) -> Any:
    for k in path[:-1]:
        obj = obj[k]
    return obj


# -- the bulk: hypothesis over every kind -----------------------------------------------------

kinds = st.sampled_from(sorted(KINDS))


def fuzz(examples: int) -> settings:
    """Hypothesis settings of a fuzz test: ``examples`` cases (times ``MESHDMP_FUZZ_SCALE``);
    no hypothesis deadline (each case has its own SIGALRM deadline, :data:`HANG_S`)."""
    return settings(max_examples=_n(examples), deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                           HealthCheck.filter_too_much])


@fuzz(1500)
@given(kind=kinds, payload=st.binary(max_size=600))
def test_random_bytes(service, kind, payload):
    service.check(kind, payload)


@fuzz(1500)
@given(kind=kinds, data=st.data())
def test_truncated_padded_and_flipped_requests(service, kind, data):
    good = render(data.draw(st.sampled_from(good_requests(service.skill)[kind]))).encode()
    op = data.draw(st.sampled_from(["cut", "flip", "prefix", "suffix", "utf16", "bom"]))
    if op == "cut":
        payload = good[:data.draw(st.integers(0, len(good)))]
    elif op == "flip":
        buf = bytearray(good)
        for _ in range(data.draw(st.integers(1, 4))):
            buf[data.draw(st.integers(0, len(buf) - 1))] = data.draw(st.integers(0, 255))
        payload = bytes(buf)
    elif op == "prefix":
        payload = data.draw(st.binary(max_size=8)) + good
    elif op == "suffix":
        payload = good + data.draw(st.sampled_from([b"}", b",", b"\x00", b" " * 10, b"[]",
                                                    b'{"version":1}']))
    elif op == "utf16":
        payload = good.decode().encode("utf-16")
    else:
        payload = b"\xef\xbb\xbf" + good
    service.check(kind, payload)


@fuzz(1200)
@given(kind=kinds, data=st.data())
def test_objects_of_hostile_values(service, kind, data):
    names = sorted(KINDS[kind].allowed() | {"versoin", "duraton", "type", "extra"})
    obj = data.draw(st.dictionaries(st.sampled_from(names), hostile, max_size=6))
    if data.draw(st.booleans()):
        obj["version"] = 1
    service.check(kind, render(obj))


POOL = [*NUMBERS, *STRINGS, *TOKENS, None, True, False, [], {}, [1, 2, 3], [[0.0, 0.0, 0.0]],
        [[0, 0]], [[0.0, 0.0, 0.0, 0.0]], [True, False, True], {"t": [0.0]}, [None],
        float("nan"), float("inf"), -float("inf"), [float("nan"), 0.0, 0.0], "🤖" * 10]


def _hostile_value(rng: random.Random) -> Any:
    r = rng.random()
    if r < 0.7:
        return copy.deepcopy(rng.choice(POOL))  # never share (and later mutate) a pool entry
    if r < 0.8:
        return rng.uniform(-1e3, 1e3)
    if r < 0.9:
        return rng.randint(-2**70, 2**70)
    return [[rng.uniform(-5, 5) for _ in range(rng.choice([2, 3, 4]))]
            for _ in range(rng.randint(0, 12))]


def mutate(obj: dict[str, Any], rng: random.Random) -> dict[str, Any]:
    """1 to 3 random mutations of a request object, at any depth."""
    obj = json.loads(json.dumps(obj))
    for _ in range(rng.randint(1, 3)):
        paths = _paths(obj)
        op = rng.choice(["replace", "replace", "replace", "perturb", "perturb", "delete", "add",
                         "wrap", "version"])
        if op == "version":
            obj["version"] = rng.choice([0, 2, -1, "1", 1.0, True, None, 2**64, Raw("1e999"),
                                         [1]])
        elif op == "add" or not paths:
            dicts = [obj] + [_parent(obj, p)[p[-1]] for p in paths
                             if isinstance(_parent(obj, p)[p[-1]], dict)]
            rng.choice(dicts)[rng.choice(["x", "duraton", "version", "t", "radius"])] = \
                _hostile_value(rng)
        else:
            path = rng.choice(paths)
            parent = _parent(obj, path)
            numbers = [p for p in paths if type(_parent(obj, p)[p[-1]]) in (int, float)
                       and math.isfinite(_parent(obj, p)[p[-1]])]
            if op == "perturb" and numbers:  # a plausible value: the request may stay valid
                path = rng.choice(numbers)
                parent = _parent(obj, path)
                x = parent[path[-1]]
                parent[path[-1]] = rng.choice([x * rng.uniform(-3, 3), x + rng.gauss(0, 1), -x,
                                               0, x * 1e3, int(x)])
            elif op == "delete":
                del parent[path[-1]]
            elif op == "wrap":
                parent[path[-1]] = [parent[path[-1]]]
            else:
                parent[path[-1]] = _hostile_value(rng)
    return obj


#: mutants checked per hypothesis example of the mutation test
MUTANTS = 10


@fuzz(800)
@given(kind=kinds, seed=st.integers(0, 2**32 - 1))
def test_mutated_valid_requests(service, kind, seed):
    """Mutation fuzzing: ``MUTANTS`` mutants of a valid request per example (seeded, so a
    failing example names its seed and replays)."""
    rng = random.Random(seed)
    goods = good_requests(service.skill)[kind]
    for _ in range(MUTANTS):
        service.check(kind, render(mutate(rng.choice(goods), rng)))


def test_oversized_payloads_and_huge_arrays(service):
    limits = {"fit": messages.MAX_FIT_REQUEST_BYTES, "plan": messages.MAX_PLAN_REQUEST_BYTES,
              "stream_start": messages.MAX_PLAN_REQUEST_BYTES, "warmup": messages.MAX_PLAN_REQUEST_BYTES}
    goods = good_requests(service.skill)
    for kind in KINDS:
        limit = limits.get(kind, messages.MAX_SMALL_REQUEST_BYTES)
        good = render(goods[kind][0])
        over = good[:-1] + " " * (limit + 1 - len(good)) + "}"
        (rep,) = service.check(kind, over)
        assert rep["error"]["code"] == messages.TOO_LARGE, rep
        service.check(kind, b"{" * (limit + 1))
        service.check(kind, good[:-1] + ',"junk":' + render(Raw("[" * 100_000)) + "}")
    huge = ROWS[messages.MAX_DEMO_SAMPLES + 1]
    t_huge = Raw("[" + ",".join(f"{i * 0.001:.3f}" for i in range(messages.MAX_DEMO_SAMPLES + 1))
                 + "]")
    for payload, code in [
        ({"version": 1, "demo": {"t": t_huge, "positions": huge}}, messages.TOO_LARGE),
        ({"version": 1, "centres": ROWS[messages.MAX_PATH_POINTS + 1]}, messages.TOO_LARGE),
        ({"version": 1, "path": ROWS[messages.MAX_PATH_POINTS + 1]}, messages.TOO_LARGE),
        ({"version": 1, "path": [[0.0, 0.0, 0.0], [1.9, 0.0, 0.0]], "spacing": 1e-9},
         messages.TOO_LARGE),
    ]:
        kind = "fit" if "demo" in payload else "warmup"
        (rep,) = service.check(kind, render(payload))
        assert rep["error"]["code"] == code, rep
    for kind in ("plan", "stream_start"):
        obj = dict(goods[kind][0], centre_path={"t": Raw("[" + ",".join(
            str(i) for i in range(messages.MAX_PATH_POINTS + 1)) + "]"),
            "points": ROWS[messages.MAX_PATH_POINTS + 1]})
        (rep,) = service.check(kind, render(obj))
        assert rep["error"]["code"] == messages.TOO_LARGE, rep
        for duration, dt in ((599.0, 0.001), (1e308, 0.1), (600.0, 1e-4), (601.0, 0.1)):
            fields = {"duration": duration} if kind == "stream_start" else \
                {"duration": duration, "dt": dt}
            if kind == "stream_start" and duration == 599.0:
                fields["rate_hz"] = 1002.0  # 600,199 set-points
            (rep,) = service.check(kind, render({**goods[kind][1], **fields}))
            assert rep["error"]["code"] in (messages.TOO_LARGE, messages.BAD_REQUEST), rep


# -- stream decoders and the bridge's ingest --------------------------------------------------

def _records(n: int, first: int = 0) -> np.ndarray:
    return setpoints.setpoint_records(first, np.arange(n) * 1_000_000, np.zeros((n, 3)),
                               np.tile([0, 0, 0, 1.0], (n, 1)), np.tile([0, 0, 1.0], (n, 1)),
                               np.zeros((n, 3)), last=True)


CHUNK = setpoints.encode_chunk(_records(4, 7))
HEADER = setpoints.StreamHeader("fz", 1000.0, 4, 11, 1, MESH, "sk_1").encode()
END = setpoints.StreamEnd(10, "completed", "").encode()


def _decode_or_refuse(fn, payload) -> bool:
    CASES["stream decoders"] += 1
    try:
        fn(payload)
        return True
    except ProtocolError:
        return False


@fuzz(1200)
@given(magic=st.sampled_from([b"MDSP", b"MDSQ", b"\x00" * 4]),
       version=st.sampled_from([0, 1, 2, 65535]), flags=st.integers(0, 65535),
       first=st.sampled_from([0, 7, 2**64 - 1, 2**63]),
       count=st.sampled_from([0, 1, 4, 1000, 1001, 2**32 - 1]),
       size=st.sampled_from([128, 0, 127, 129, 2**32 - 1]), cut=st.integers(-200, 200),
       field=st.sampled_from(["position", "orientation", "normal", "velocity"]),
       value=st.sampled_from([np.nan, np.inf, -np.inf, 0.0, 2.0, 1e308, -1e-300]),
       int_field=st.sampled_from(["seq", "t_ns", "flags"]),
       int_value=st.sampled_from([0, 5, 8, 2**31, 2**32 - 1]))
def test_chunk_headers_and_records(magic, version, flags, first, count, size, cut, field,
                                   value, int_field, int_value):
    rec = _records(4, 7).copy()
    rec[field][2] = value
    rec[int_field][1] = int_value
    body = rec.tobytes()
    payload = setpoints.CHUNK_HEADER.pack(magic, version, flags, first, count, size, 123) + body
    payload = payload[:len(payload) + cut] if cut < 0 else payload + b"\x00" * cut
    if _decode_or_refuse(setpoints.decode_chunk, payload):
        chunk = setpoints.decode_chunk(payload)
        assert np.isfinite(chunk.positions).all() and 1 <= chunk.count <= setpoints.MAX_CHUNK_RECORDS


@fuzz(800)
@given(base=st.sampled_from([HEADER, END]), data=st.data())
def test_control_messages(base, data):
    obj = json.loads(base)
    key = data.draw(st.sampled_from(sorted(obj) + ["extra"]))
    if data.draw(st.booleans()):
        obj[key] = data.draw(hostile)
    else:
        obj.pop(key, None)
    payload = render(obj).encode()
    if data.draw(st.booleans()):
        payload = payload[:data.draw(st.integers(0, len(payload)))]
    _decode_or_refuse(setpoints.decode_control, payload)
    _decode_or_refuse(messages.decode_reply, payload)


@fuzz(600)
@given(payload=st.one_of(st.binary(max_size=400),
                         st.sampled_from([CHUNK, HEADER, END]).flatmap(
                             lambda good: st.integers(0, len(good)).map(lambda i: good[:i]))),
       control=st.booleans())
def test_bridge_ingest_never_raises(payload, control):
    bridge = Bridge(None, "fz", SimulatedImpedanceRobot(), config=BridgeConfig())
    CASES["bridge ingest"] += 1
    if control:
        bridge.ingest.control(payload, 0.0)
    else:
        bridge.ingest.chunk(payload, 0.0)
        bridge.ingest.chunk(CHUNK, 0.001)  # and a good chunk is still taken after it
        assert bridge.ingest.chunks >= 1


def test_memory_bounded_and_case_count(service):
    grown = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - service.rss0_kb) / 1024
    total = sum(CASES.values())
    print(f"\nfuzz: {total} cases ({dict(CASES)}); replies by code {dict(CODES)}; slowest "
          f"case per kind (s) { {k: round(v, 3) for k, v in SLOWEST.items()} }; time per kind "
          f"(s) { {k: round(v, 1) for k, v in SPENT.items()} }; peak RSS "
          f"growth {grown:.0f} MB")
    assert grown < MAX_RSS_GROWTH_MB
    if SCALE >= 1 and CASES["plan"] > 0 and CASES["bridge ingest"] > 0:  # the whole file ran
        assert total >= 10_000
