"""Hostile input through a real session, and broken meshes through the server's mesh loading.

A `meshdmp serve` process on 127.0.0.1 (multicast off) gets a few hundred hostile payloads
on every key from a raw zenoh session (the bulk of the fuzzing is in
tests/unit/test_fuzz_handlers.py, without a session): each query ends with structured
replies (never ``internal``, never a timeout), the server stays up with bounded memory and
then shuts down cleanly. The service accepts no mesh uploads: meshes are named in its
configuration, so the broken meshes of ../shared/meshes/broken go through the server's
own loading path (``workers.load_entry``) and a real ``meshdmp serve``: a clear error that
names the file and the defect (a server never starts half-configured), or, with
``--repair``, a served mesh with its repair report.
"""

from __future__ import annotations

import json
import os
import random
import time
from pathlib import Path

import pytest
import zenoh

from meshdmp.client.client import Client
from meshdmp.protocol.zconfig import client_config, open_session
from meshdmp.errors import InvalidMeshError, MeshDMPError
from meshdmp.protocol import keys
from meshdmp.protocol import messages
from meshdmp.server import workers
from meshdmp.server.config import MeshSpec
from meshdmp.server.process import free_port, start_server_process, stop_server_process, \
    wait_for_server

N_CASES = 300
MESH = "plane"
#: broken mesh -> words its error must contain (without --repair)
BROKEN = {"gc_moebius.obj": "not orientable", "gc_triple_vierbein.obj": "more than two faces",
          "gc_hourglass_ico.obj": "pinched", "trimesh_soup.stl": "connected components",
          "trimesh_wallhole.obj": "pinched", "trimesh_bunny.ply": "more than two faces"}
#: what --repair makes of them (True: served after repair)
REPAIRABLE = {"gc_moebius.obj": False, "gc_triple_vierbein.obj": True,
              "gc_hourglass_ico.obj": True, "trimesh_soup.stl": False,
              "trimesh_wallhole.obj": True, "trimesh_bunny.ply": True}


def group_rss_mb(pgid: int) -> float:
    """Resident memory of every process in a process group (server, workers, streamer), MB."""
    total = 0
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            stat = Path(f"/proc/{pid}/stat").read_text()
            if int(stat.rsplit(")", 1)[1].split()[2]) != pgid:
                continue
            status = Path(f"/proc/{pid}/status").read_text()
        except (OSError, IndexError, ValueError):
            continue
        for line in status.splitlines():
            if line.startswith("VmRSS:"):
                total += int(line.split()[1])
    return total / 1024


def hostile_payloads(skill: str, server: str, rng: random.Random):
    """``(key, target, payload)`` cases on every key of the protocol."""
    plan = {"version": 1, "skill": skill, "duration": 0.01}
    goods = {
        keys.meshes_key(MESH): {"version": 1}, keys.SKILLS_LIST: {"version": 1},
        keys.SKILLS_GET: {"version": 1, "skill": skill},
        keys.SKILLS_DELETE: {"version": 1, "skill": "sk_0000000000000000"},
        keys.status_key(server): {"version": 1}, keys.stream_stop_key("nope"): {"version": 1},
        keys.fit_key(MESH): {"version": 1, "n_basis": 3,
                             "demo": {"builtin": "figure8", "period": 0.1, "dt": 0.01}},
        keys.plan_key(MESH): plan, keys.stream_start_key(MESH): {**plan, "delay_s": 0.0},
        keys.warmup_key(MESH): {"version": 1, "centres": [[0.0, 0.0, 0.0]]},
    }
    values = [None, True, -1, 0, 1e308, 10**30, "", "x" * 200, [], {}, [[0.0, 1e300, 0.0]],
              [1, 2], {"t": [0]}, 0.5, "sk_0000000000000000", [[0.0, 0.0]] * 20]
    for i in range(N_CASES):
        key = rng.choice(sorted(goods))
        good = json.dumps(goods[key]).encode()
        op = i % 6
        if op == 0:
            payload = rng.randbytes(rng.randint(0, 300))
        elif op == 1:
            payload = good[:rng.randint(0, len(good) - 1)]
        elif op == 2:  # one field replaced, or an unknown one added
            obj = json.loads(good)
            obj[rng.choice(sorted(obj) + ["extra"])] = rng.choice(values)
            payload = json.dumps(obj).encode()
        elif op == 3:
            payload = good.replace(b'"version": 1', rng.choice(
                [b'"version": 2', b'"version": "1"', b'"version": NaN', b'"version": 1e999']))
        elif op == 4:  # over the size limit of its kind (9 MiB is over every limit)
            payload = good[:-1] + b" " * rng.choice([70_000, 1_100_000, 9 * 2**20]) + b"}"
        else:
            payload = good.replace(b"0.01", rng.choice([b"NaN", b"-1", b"1e999", b"1" * 500]))
        target = zenoh.QueryTarget.ALL if key in (keys.SKILLS_LIST, keys.SKILLS_GET,
                                                  keys.SKILLS_DELETE) else \
            zenoh.QueryTarget.BEST_MATCHING
        yield key, target, payload


def test_hostile_queries_through_a_real_session(tmp_path):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with open(tmp_path / "server.log", "w") as log:
        proc = start_server_process(endpoint, tmp_path / "skills.sqlite", "hostile", [MESH],
                                    log=log)
    session = None
    try:
        with Client([endpoint], timeout=30.0) as c:
            wait_for_server(c, "hostile", proc)
            skill = c.fit(MESH, period=1.0, dt=0.01, n_basis=5)["skill"]["id"]
            rss0 = group_rss_mb(proc.pid)
            session = open_session(client_config([endpoint]))
            deadline = time.monotonic() + 10  # until it has seen the server's declarations
            while not [r for r in session.liveliness().get(keys.SERVERS_ALL, timeout=0.5)
                       if r.ok is not None]:
                assert time.monotonic() < deadline, "the raw session never saw the server"
                time.sleep(0.05)
            codes: dict[str, int] = {}
            t0 = time.monotonic()
            slowest = 0.0
            for key, target, payload in hostile_payloads(skill, "hostile", random.Random(7)):
                q0 = time.monotonic()
                replies = list(session.get(key, payload=payload, target=target, timeout=20.0,
                                           consolidation=zenoh.ConsolidationMode.NONE))
                slowest = max(slowest, time.monotonic() - q0)
                assert replies, (key, payload[:100])  # every query is answered
                for r in replies:
                    assert r.ok is not None, (key, payload[:100], r.err.payload.to_bytes())
                    rep = messages.decode_reply(r.ok.payload.to_bytes())
                    code = "ok" if rep["ok"] else rep["error"]["code"]
                    assert code != messages.INTERNAL, (key, payload[:200], rep)
                    codes[code] = codes.get(code, 0) + 1
            elapsed = time.monotonic() - t0
            rss1 = group_rss_mb(proc.pid)
            status = c.status()[0]  # still up and answering
            assert status["server"] == "hostile" and status["worker_restarts"] == 0
            assert skill in [s["id"] for s in c.skills()]
            print(f"\n{N_CASES} hostile queries through zenoh in {elapsed:.1f} s (slowest "
                  f"{slowest * 1e3:.0f} ms): replies by code {codes}; server group RSS "
                  f"{rss0:.0f} -> {rss1:.0f} MB")
            assert rss1 - rss0 < 300
    finally:
        if session is not None:
            session.close()
        code = stop_server_process(proc)
    assert code == 0, (tmp_path / "server.log").read_text()[-3000:]  # a clean shutdown


def test_broken_meshes_get_clear_errors_from_the_mesh_loading_path(shared_meshes):
    for name, words in BROKEN.items():
        path = shared_meshes / "broken" / name
        with pytest.raises(InvalidMeshError) as err:
            workers.load_entry(MeshSpec(name="m", file=str(path)))
        text = str(err.value)
        assert name in text and words in text, text
        if REPAIRABLE[name]:
            entry = workers.load_entry(MeshSpec(name="m", file=str(path), repair=True))
            assert len(entry.mesh.faces) > 0
        else:
            with pytest.raises(InvalidMeshError, match=name):
                workers.load_entry(MeshSpec(name="m", file=str(path), repair=True))


def test_a_server_configured_with_a_broken_mesh_refuses_to_start(tmp_path, shared_meshes):
    bad = shared_meshes / "broken" / "gc_moebius.obj"
    with open(tmp_path / "server.log", "w") as log:
        proc = start_server_process(f"tcp/127.0.0.1:{free_port()}", tmp_path / "s.sqlite",
                                    "broken", [MESH, f"moebius={bad}"], log=log)
    try:
        code = proc.wait(60)
    finally:
        stop_server_process(proc)
    text = (tmp_path / "server.log").read_text()
    assert code == 1, text
    assert "gc_moebius.obj" in text and "not orientable" in text, text
    assert "Traceback" not in text  # a message, not a crash


def test_repaired_meshes_are_served_with_their_report(tmp_path, shared_meshes):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    meshes = [f"hourglass={shared_meshes / 'broken' / 'gc_hourglass_ico.obj'}",
              f"wallhole={shared_meshes / 'broken' / 'trimesh_wallhole.obj'}", MESH]
    with open(tmp_path / "server.log", "w") as log:
        proc = start_server_process(endpoint, tmp_path / "s.sqlite", "repaired", meshes,
                                    extra=["--repair"], log=log)
    try:
        with Client([endpoint], timeout=60.0) as c:
            wait_for_server(c, "repaired", proc)
            served = {m["name"]: m for m in c.meshes()}
            assert sorted(served) == ["hourglass", MESH, "wallhole"]
            for name in ("hourglass", "wallhole"):
                assert served[name].get("report"), served[name]  # what was repaired
                try:  # a fit on a tiny repaired mesh: a skill, or a clear refusal
                    c.fit(name, period=1.0, dt=0.01, n_basis=5)
                except MeshDMPError as exc:
                    assert "internal" not in str(exc), exc
            assert c.meshes(MESH)[0]["name"] == MESH  # the good mesh beside them
    finally:
        assert stop_server_process(proc) == 0, (tmp_path / "server.log").read_text()[-2000:]
