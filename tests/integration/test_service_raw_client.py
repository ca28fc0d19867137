"""A client written from protocol/README.md alone: raw zenoh + json + struct, no meshdmp.

Run by pytest, this module starts `meshdmp serve` as a process (through the command line,
so nothing of meshdmp is imported here) and runs itself as a script against it; the script
lists meshes, fetches a mesh's geometry and checks its content hash, fits a skill from its own
figure-8 samples, plans (JSON, and binary parts decoded with struct from the page's tables:
the same numbers bit for bit), receives a stream, sends a bad request, and finally checks that
no meshdmp module was ever imported.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import queue
import signal
import socket
import struct
import subprocess
import sys
import time

import zenoh

JSON = zenoh.Encoding.APPLICATION_JSON
NONE = zenoh.ConsolidationMode.NONE
CHUNK_HEADER = "<4sHHQIIQ"   # protocol/README.md, "Binary chunk"
RECORD = "<QqI4x3d4d3d3d"
PLAN_RECORD = "<dI4x3d4d3d3d3d"  # protocol/README.md, "Binary plan parts"


def query_raw(session, key, request, timeout=60.0):
    """All replies of one query as (encoding, bytes): JSON replies and binary parts."""
    out = [(str(r.ok.encoding), r.ok.payload.to_bytes())
           for r in session.get(key, payload=json.dumps(request).encode(), encoding=JSON,
                                consolidation=NONE, timeout=timeout) if r.ok is not None]
    if not out:
        raise SystemExit(f"no reply on {key}")
    return out


def decode_plan_parts(payloads):
    """Binary plan parts -> {field: list per sample} (README's header and record tables)."""
    parts = []
    for p in payloads:
        magic, version, flags, first, count, size, n = struct.unpack_from(CHUNK_HEADER, p)
        assert magic == b"MDPL" and version == 1 and size == 144
        assert len(p) == 32 + 144 * count
        parts.append((first, flags, n, p))
    parts.sort()
    out = {k: [] for k in ("t", "hit_boundary", "positions", "orientations", "normals",
                           "velocities", "centres")}
    at = 0
    for first, flags, n, p in parts:
        assert first == at
        for rec in struct.iter_unpack(PLAN_RECORD, p[32:]):
            out["t"].append(rec[0])
            out["hit_boundary"].append(bool(rec[1] & 1))
            out["positions"].append(list(rec[2:5]))
            out["orientations"].append(list(rec[5:9]))
            out["normals"].append(list(rec[9:12]))
            out["velocities"].append(list(rec[12:15]))
            out["centres"].append(list(rec[15:18]))
            at += 1
    assert at == n and parts[-1][1] & 1  # LAST on the final part
    if not parts[0][1] & 2:
        out["orientations"] = None
    if not parts[0][1] & 4:
        out["centres"] = None
    return out


def bits(x):
    """The float64 bytes of a (nested list of) number(s): equal means bit for bit."""
    if isinstance(x, list):
        return b"".join(bits(v) for v in x)
    return struct.pack("<d", x) if not isinstance(x, bool) else bytes([x])


def query(session, key, request, target=zenoh.QueryTarget.BEST_MATCHING, timeout=60.0):
    """All replies of one query, decoded (README: consolidation NONE, JSON both ways)."""
    replies = []
    for r in session.get(key, payload=json.dumps(request).encode(), encoding=JSON,
                         target=target, consolidation=NONE, timeout=timeout):
        assert r.ok is not None, f"zenoh error on {key}: {r.err.payload.to_string()}"
        rep = json.loads(r.ok.payload.to_bytes())
        assert rep["version"] == 1
        replies.append(rep)
    if not replies:
        raise SystemExit(f"no reply on {key}: no server, or access control refused us")
    return replies


def decode_chunk(payload):
    magic, version, flags, first_seq, count, size, send_ns = struct.unpack_from(CHUNK_HEADER,
                                                                              payload)
    assert magic == b"MDSP" and version == 1 and size == 128
    assert len(payload) == 32 + 128 * count
    records = [struct.unpack_from(RECORD, payload, 32 + 128 * i) for i in range(count)]
    return flags, first_seq, send_ns, records


def figure8(centre, amplitude, period=2.0, dt=0.005):
    """One period of a lemniscate in the z = centre[2] plane."""
    n = int(round(period / dt))
    t = [i * dt for i in range(n)]
    w = 2 * math.pi / period
    pos = [[centre[0] + amplitude * math.cos(w * ti),
            centre[1] + 0.5 * amplitude * math.sin(2 * w * ti), centre[2]] for ti in t]
    return t, pos


def run(endpoint):
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("listen/endpoints", "[]")
    conf.insert_json5("scouting/multicast/enabled", "false")
    out = {}
    with zenoh.open(conf) as s:
        deadline = time.monotonic() + 60
        servers = []
        while not servers and time.monotonic() < deadline:
            servers = [str(r.ok.key_expr) for r in s.liveliness().get("meshdmp/v1/servers/*",
                                                                      timeout=1.0) if r.ok]
            time.sleep(0.1)
        out["servers"] = servers

        meshes = query(s, "meshdmp/v1/meshes/*", {"version": 1}, zenoh.QueryTarget.ALL)
        out["meshes"] = sorted(r["mesh"]["name"] for r in meshes if r["ok"])
        plane = next(r["mesh"] for r in meshes if r["mesh"]["name"] == "plane")

        (enc0, head), (enc1, geo) = query_raw(s, "meshdmp/v1/geometry/plane", {"version": 1})
        head = json.loads(head)
        magic, version, flags, nv, nf, size, _ = struct.unpack_from(CHUNK_HEADER, geo)
        assert (magic, version, size) == (b"MDMG", 1, 24) and enc1 == "application/octet-stream"
        assert len(geo) == 32 + 24 * nv + 12 * nf
        vertices = [geo_v for geo_v in struct.iter_unpack("<3d", geo[32:32 + 24 * nv])]
        faces = list(struct.iter_unpack("<3I", geo[32 + 24 * nv:]))
        digest = "sha256:" + hashlib.sha256(geo[32:]).hexdigest()
        out["geometry"] = {"hash_ok": digest == head["hash"] == plane["hash"],
                           "counts_ok": (nv, nf) == (plane["n_vertices"], plane["n_faces"])
                           == (len(vertices), len(faces)), "units": head["units"],
                           "bbox_ok": [min(v[k] for v in vertices) for k in range(3)]
                           == plane["bbox_min"]}
        lo, hi = plane["bbox_min"], plane["bbox_max"]
        centre = [(a + b) / 2 for a, b in zip(lo, hi)]
        t, pos = figure8(centre, 0.05 * (hi[0] - lo[0]))  # 0.2 m: 0.9 m/s, within limits

        fit = query(s, "meshdmp/v1/fit/plane",
                    {"version": 1, "demo": {"t": t, "positions": pos}, "name": "raw client"})[0]
        assert fit["ok"], fit
        skill = fit["skill"]["id"]
        out["fit_rmse"] = fit["rmse"]

        parts = query(s, "meshdmp/v1/plan/plane",
                      {"version": 1, "skill": skill, "duration": 3.0, "dt": 0.001})
        assert all(p["ok"] for p in parts), parts[0]
        parts.sort(key=lambda p: p["part"])
        assert [p["part"] for p in parts] == list(range(parts[0]["parts"]))
        positions = [x for p in parts for x in p["positions"]]
        out["plan_samples"], out["plan_parts"] = len(positions), len(parts)
        assert len(positions) == parts[0]["n"]

        replies = query_raw(s, "meshdmp/v1/plan/plane", {"version": 1, "skill": skill,
                                                         "duration": 3.0, "dt": 0.001,
                                                         "encoding": "binary"})
        heads = [json.loads(p) for e, p in replies if e == "application/json"]
        blobs = [p for e, p in replies if e == "application/octet-stream"]
        assert len(heads) == 1 and heads[0]["ok"] and heads[0]["parts"] == len(blobs), heads
        binary = decode_plan_parts(blobs)
        same = {}
        for name in binary:
            from_json = [x for p in parts for x in (p.get(name) or [])] or None
            same[name] = (binary[name] is None and from_json is None) or (
                binary[name] is not None and bits(binary[name]) == bits(from_json))
        out["binary_plan_same_bits"] = same
        out["binary_plan_report_same"] = all(heads[0][k] == parts[0][k] for k in (
            "peaks", "limits", "tool_orientation", "time_scaling", "n", "dt"))

        stream_id = "raw-client-1"
        inbox = queue.Queue()
        subs = [s.declare_subscriber(f"meshdmp/v1/stream/{stream_id}/setpoints",
                                     lambda x: inbox.put(("data", x.payload.to_bytes()))),
                s.declare_subscriber(f"meshdmp/v1/stream/{stream_id}/control",
                                     lambda x: inbox.put(("control", x.payload.to_bytes())))]
        start = query(s, "meshdmp/v1/streams/start/plane",
                      {"version": 1, "skill": skill, "duration": 1.0, "stream_id": stream_id})[0]
        assert start["ok"], start
        header, end, seqs, quats_ok = None, None, [], True
        while end is None or (seqs and seqs[-1] < end["last_seq"]):
            kind, payload = inbox.get(timeout=10.0)
            if kind == "control":
                m = json.loads(payload)
                assert m["version"] == 1
                if m["type"] == "header":
                    header = m
                else:
                    end = m
                continue
            flags, first_seq, send_ns, records = decode_chunk(payload)
            for rec in records:
                seqs.append(rec[0])
                q = rec[6:10]
                quats_ok &= abs(math.sqrt(sum(v * v for v in q)) - 1) < 1e-6
        for sub in subs:
            sub.undeclare()
        out["header"] = header
        out["end"] = end
        out["stream_in_order"] = seqs == list(range(header["n_setpoints"]))
        out["quaternions_unit"] = quats_ok

        bad = query(s, "meshdmp/v1/plan/plane", {"version": 2, "skill": skill})[0]
        out["bad_version_error"] = bad["error"]["code"]
        bad = query(s, "meshdmp/v1/plan/plane", {"version": 1, "skill": skill,
                                                 "duraton": 1.0})[0]
        out["typo_error"] = bad["error"]
    out["imported_meshdmp"] = sorted(m for m in sys.modules if m.split(".")[0] == "meshdmp")
    print(json.dumps(out))


def _free_port():
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def test_a_client_from_the_docs_alone_can_do_everything(tmp_path):
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    with open(tmp_path / "server.log", "w") as log:
        server = subprocess.Popen(
            [sys.executable, "-m", "meshdmp.apps.cli", "serve", "--mesh", "plane", "--listen",
             endpoint, "--db", str(tmp_path / "skills.sqlite"), "--id", "raw-test"],
            stdout=log, stderr=log, start_new_session=True)
    try:
        done = subprocess.run([sys.executable, __file__, endpoint], capture_output=True,
                              text=True, timeout=240, env={**os.environ, "PYTHONPATH": ""})
    finally:
        server.send_signal(signal.SIGTERM)
        server.wait(30)
    assert done.returncode == 0, done.stderr + (tmp_path / "server.log").read_text()
    out = json.loads(done.stdout.strip().splitlines()[-1])
    assert out["imported_meshdmp"] == []
    assert out["servers"] == ["meshdmp/v1/servers/raw-test"]
    assert out["meshes"] == ["plane"]
    assert out["fit_rmse"] < 0.05
    assert out["plan_samples"] == 3001 and out["plan_parts"] == 2
    assert out["binary_plan_same_bits"] == {k: True for k in (
        "t", "hit_boundary", "positions", "orientations", "normals", "velocities", "centres")}
    assert out["binary_plan_report_same"]
    assert out["geometry"] == {"hash_ok": True, "counts_ok": True, "units": "m",
                               "bbox_ok": True}
    assert out["header"]["n_setpoints"] == 1001 and out["header"]["frame_id"] == "world"
    assert out["end"]["reason"] == "completed" and out["stream_in_order"]
    assert out["quaternions_unit"]
    assert out["bad_version_error"] == "unsupported_version"
    assert out["typo_error"]["code"] == "bad_request" and "duraton" in out["typo_error"][
        "message"]
    assert server.returncode == 0


if __name__ == "__main__":
    run(sys.argv[1])
