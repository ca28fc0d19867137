"""A client written from protocol/README.md alone: raw zenoh + json + struct, no meshdmp.

Run by pytest, this module starts `meshdmp serve` as a process (through the command line,
so nothing of meshdmp is imported here) and runs itself as a script against it; the script
lists meshes, fits a skill from its own figure-8 samples, plans, receives a stream, sends a
bad request, and finally checks that no meshdmp module was ever imported.
"""

from __future__ import annotations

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
    assert out["header"]["n_setpoints"] == 1001 and out["header"]["frame_id"] == "world"
    assert out["end"]["reason"] == "completed" and out["stream_in_order"]
    assert out["quaternions_unit"]
    assert out["bad_version_error"] == "unsupported_version"
    assert out["typo_error"]["code"] == "bad_request" and "duraton" in out["typo_error"][
        "message"]
    assert server.returncode == 0


if __name__ == "__main__":
    run(sys.argv[1])
