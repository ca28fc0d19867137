"""The planning service end to end: `meshdmp serve` in a separate process, real zenoh
sessions on 127.0.0.1 (multicast scouting off, free ports), the Python client here."""

from __future__ import annotations

import signal
import time

import numpy as np
import pytest

import zenoh
from meshdmp.client.client import Client
from meshdmp.dmp import SKILL_FORMAT, SKILL_VERSION
from meshdmp.errors import (
    BadRequestError,
    NoServerError,
    RequestRefusedError,
    ServiceTimeoutError,
)
from meshdmp.protocol import keys
from meshdmp.protocol import messages
from meshdmp.server.process import (
    free_port,
    start_server_process,
    stop_server_process,
    wait_for_server,
)

MESHES = ["paper_surface", "plane"]
#: the unit-scale paper surface and the 4 m plane run their built-in figure-8s at several m/s:
#: these tests are about the service's mechanics, so they plan for a robot with room to spare
#: (the default limits and their refusal: test_limits_service.py)
ROOMY = {"max_speed": 10.0, "max_angular_speed": 50.0, "max_jump": 0.02, "max_angle_jump": 0.2}


class RunningServer:
    def __init__(self, tmp, name, meshes=MESHES, db=None, port=None, extra=None):
        self.port = port or free_port()
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        self.db = db or tmp / f"{name}.sqlite"
        self.id = name
        self.log_path = tmp / f"{name}.log"
        self.meshes, self.extra = meshes, extra
        self.proc = None

    def start(self):
        with open(self.log_path, "a") as log:
            self.proc = start_server_process(self.endpoint, self.db, self.id, self.meshes,
                                             extra=self.extra, log=log)
        return self

    def wait(self, client, timeout=120.0):
        try:
            wait_for_server(client, self.id, self.proc, timeout=timeout)
        except Exception:
            print(self.log_path.read_text())
            raise
        return self

    def stop(self):
        if self.proc is not None:
            return stop_server_process(self.proc)


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("service")
    srv = RunningServer(tmp, "svc-test").start()
    yield srv
    assert srv.stop() == 0, srv.log_path.read_text()


@pytest.fixture(scope="module")
def client(server):
    with Client([server.endpoint], timeout=60.0) as c:
        server.wait(c)
        yield c


@pytest.fixture(scope="module")
def skill(client):
    return client.fit("paper_surface", name="figure-8")


def test_meshes_are_listed_with_their_server(client, server):
    meshes = client.meshes()
    assert [(m["name"], m["server"]) for m in meshes] == [("paper_surface", server.id),
                                                         ("plane", server.id)]
    paper = meshes[0]
    assert paper["n_vertices"] == 784 and paper["n_faces"] == 1458
    assert paper["source"] == "builtin:paper_surface"
    assert client.servers() == [server.id]
    # on loopback without access control the server says so, once
    assert server.log_path.read_text().count("access control is off") == 1


def test_fit_list_get(client, skill):
    sid = skill["skill"]["id"]
    # the built-in figure-8 on paper_surface: 3.94e-3 m, as fitted locally (README table)
    assert skill["rmse"] <= 6e-3 and skill["period"] == pytest.approx(2.0)
    listed = {s["id"]: s for s in client.skills()}
    assert listed[sid]["name"] == "figure-8" and listed[sid]["mesh"] == "paper_surface"
    got = client.skill(sid)
    assert got["params"]["n_basis"] == 20 and len(got["params"]["weights"]) == 20


def test_a_deleted_skill_is_gone_even_where_it_was_cached(client):
    sid = client.fit("plane", period=1.0, dt=0.002)["skill"]["id"]
    assert len(client.plan("plane", sid, duration=0.2, limits=ROOMY)) == 201  # now cached in the worker
    assert client.delete_skill(sid)["deleted"]["id"] == sid
    assert sid not in [s["id"] for s in client.skills()]
    with pytest.raises(RequestRefusedError, match="not_found"):
        client.plan("plane", sid, duration=0.2, limits=ROOMY)


def test_fit_query_learns_an_uneven_multi_cycle_recording(client, server, tmp_path, capsys):
    """A kinesthetic recording through the query: 6 s (three cycles) of the paper's figure-8 at
    uneven 2 ms +-20 % timestamps, 3 mm noise, the tool 20 mm above the surface (paper units)."""
    from meshdmp import surfaces

    mesh = surfaces.builtin("paper_surface")
    t, X, _ = surfaces.figure8_recording(mesh, duration=6.0, amplitude=1.0, step=0.002, jitter=0.2,
                                         noise=3e-3, hover=0.02, seed=3)
    rep = client.fit("paper_surface", t, X, name="recorded")
    demo = rep["demo"]
    assert rep["period"] == pytest.approx(2.0, rel=2e-3) and rep["rmse"] < 0.05
    assert demo["period_source"] == "repeat" and demo["cycles_recorded"] == pytest.approx(3.0, abs=0.02)
    assert demo["uniform"] is False and demo["smoother"] == "savitzky-golay"
    assert demo["hover_median"] == pytest.approx(0.02, abs=3e-3)
    assert client.skill(rep["skill"]["id"])["params"]["fit"]["cycles"] == demo["cycles"]
    assert len(client.plan("paper_surface", rep["skill"]["id"], duration=0.5,
                           limits=ROOMY)) == 501
    # the same recording cut to 0.7 cycles: refused, saying why
    short = t < 1.4
    with pytest.raises(RequestRefusedError, match="invalid.*shorter than one cycle"):
        client.fit("paper_surface", t[short], X[short])
    assert client.fit("paper_surface", t, X, period=2.0)["demo"]["period_source"] == "given"
    # and from the command line, which prints what the server found
    from meshdmp.apps.cli import main

    csv = tmp_path / "recording.csv"
    csv.write_text("t,x,y,z\n" + "\n".join(f"{a:.6f},{x:.6f},{y:.6f},{z:.6f}" for a, (x, y, z) in zip(t, X)))
    assert main(["fit", "--connect", server.endpoint, "--mesh", "paper_surface", "--demo", str(csv)]) == 0
    out = capsys.readouterr().out
    assert "period 2.00" in out and "2.99 cycles recorded" in out and "hover +20" in out


def test_long_plan_arrives_in_parts_and_reassembles(client, skill):
    traj = client.plan("paper_surface", skill["skill"]["id"], duration=3.0, limits=ROOMY)
    assert len(traj) == 3001 > messages.PLAN_PART_SAMPLES  # so it came in several parts
    np.testing.assert_allclose(np.diff(traj.t), 0.001, atol=1e-9)
    assert np.isfinite(traj.positions).all() and traj.orientations.shape == (3001, 4)
    np.testing.assert_allclose(np.linalg.norm(traj.orientations, axis=1), 1, atol=1e-9)
    # a rhythmic skill: after one period it is back near where it was
    assert np.linalg.norm(traj.positions[2000] - traj.positions[0]) < 0.1


def test_stream_delivers_every_setpoint_once_in_order(client, skill):
    report = client.stream("paper_surface", skill["skill"]["id"], duration=2.0,
                           limits=ROOMY)
    assert report.complete, report.summary()
    h = report.header
    assert (h.rate_hz, h.chunk_size, h.n_setpoints, h.mesh) == (1000.0, 10, 2001,
                                                                 "paper_surface")
    assert report.chunks == 201 and len(report.lateness_ms) == 201
    print("2 s stream:", report.summary())


def test_stop_ends_a_stream_early(client, skill):
    with client.open_stream() as rx:
        client.start_stream("paper_surface", skill["skill"]["id"], stream_id=rx.stream_id,
                            duration=20.0, delay_s=0.0, limits=ROOMY)
        chunks = rx.chunks(timeout=10.0)
        for _ in range(20):
            next(chunks)
        stopped = client.stop_stream(rx.stream_id)
        assert [s["stream_id"] for s in stopped] == [rx.stream_id]
        for _ in chunks:
            pass
        report = rx.report
    assert report.end.reason == "stopped" and not report.gaps
    assert 20 * 10 <= report.setpoints < 20001
    assert report.end.last_seq == report.setpoints - 1
    with pytest.raises(RequestRefusedError, match="not_found"):
        client.stop_stream(rx.stream_id)


@pytest.mark.parametrize("key", [
    keys.meshes_key("plane"), keys.fit_key("plane"), keys.plan_key("plane"),
    keys.stream_start_key("plane"), keys.warmup_key("plane"), keys.SKILLS_LIST,
    keys.SKILLS_GET, keys.SKILLS_DELETE, keys.stream_stop_key("nope"),
])
def test_garbage_gets_a_structured_error_and_the_server_stays_up(client, server, key):
    for payload in (b"", b"\x00\xff", b"{", b"[]", b'{"version": 2}', b'{"version": 1, "x": 1}',
                    b'{"version": 1, "skill": ["a"]}'):
        replies = list(client.session.get(key, payload=payload, timeout=10.0,
                                          consolidation=zenoh.ConsolidationMode.NONE))
        assert len(replies) == 1, (key, payload)
        rep = messages.decode_reply(replies[0].ok.payload.to_bytes())
        assert rep["ok"] is False and rep["server"] == server.id
        assert rep["error"]["code"] in ("bad_request", "unsupported_version"), rep
    assert len(client.meshes()) == 2  # still serving


def test_client_errors_say_what_went_wrong(client, skill):
    with pytest.raises(BadRequestError, match="too_large"):
        client.plan("paper_surface", skill["skill"]["id"], duration=500.0)
    with pytest.raises(RequestRefusedError, match="not_found.*sk_doesnotexist") as e:
        client.plan("paper_surface", "sk_doesnotexist")
    assert e.value.code == "not_found" and not isinstance(e.value, BadRequestError)
    # a mesh nobody serves gets no reply at all (the mesh is in the key): the client says
    # which meshes are served
    replies = list(client.session.get(keys.plan_key("no_such_mesh"), timeout=5.0,
                                      payload=messages.PlanRequest(skill="sk_x").encode()))
    assert replies == []
    with pytest.raises(NoServerError, match=r"no server serves mesh 'no_such_mesh'.*served: "
                                            r"paper_surface, plane.*Client\.meshes\(\)"):
        client.plan("no_such_mesh", skill["skill"]["id"])


def _raw(client, key, request: dict) -> list[dict]:
    """Replies to one raw JSON query (as a client written from protocol/README.md sends)."""
    import json

    return [messages.decode_reply(r.ok.payload.to_bytes()) for r in client.session.get(
        key, payload=json.dumps({"version": 1, **request}).encode(), timeout=30.0,
        consolidation=zenoh.ConsolidationMode.NONE) if r.ok is not None]


def test_the_protocol_page_holds_against_the_server(client, skill):
    """The points where protocol/README.md and the server disagreed (issue 10)."""
    sid = skill["skill"]["id"]
    # skill get: the params are the skill's versioned JSON, format "meshdmp.skill"
    params = _raw(client, keys.SKILLS_GET, {"skill": sid})[0]["params"]
    assert (params["format"], params["version"]) == (SKILL_FORMAT, SKILL_VERSION)
    assert SKILL_FORMAT == "meshdmp.skill"  # as protocol/README.md says
    # warm-up: centres and path together warm both (2 centres + 2 m of path every 0.5 m)
    *_, rep = _raw(client, keys.warmup_key("plane"),  # progress..., result
                   {"centres": [[0.5, 0.5, 0.0], [-0.5, 0.5, 0.0]],
                    "path": [[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0]], "spacing": 0.5})
    assert rep["ok"] and rep["type"] == "result" and rep["centres"] == 2 + 5
    # stream start: orientation false is a bad request that names the field
    [rep] = _raw(client, keys.stream_start_key("plane"),
                 {"skill": sid, "duration": 0.1, "orientation": False})
    assert rep["error"]["code"] == "bad_request" and "`$.orientation`" in rep["error"]["message"]
    # "one period", with or without the closing sample (one equal to the first is dropped)
    t = np.arange(0.0, 1.0 + 5e-4, 0.001)  # 1001 samples, the last one closes the loop
    X = np.column_stack([0.3 * np.cos(2 * np.pi * t), 0.3 * np.sin(2 * np.pi * t), 0 * t])
    assert client.fit("plane", t, X)["period"] == pytest.approx(1.0)
    circle = client.fit("plane", t[:-1], X[:-1])
    assert circle["period"] == pytest.approx(1.0)
    # off-surface tolerance: 5 % of the diagonal, in the meshes reply; beyond it, invalid
    plane = next(m for m in client.meshes() if m["name"] == "plane")
    tol = plane["offset_tolerance"]
    assert tol == pytest.approx(0.05 * plane["diagonal"])
    circle = circle["skill"]["id"]
    assert len(client.plan("plane", circle, start=[0.3, 0.0, 0.9 * tol], duration=0.1,
                           limits=ROOMY)) == 101  # 1.9 m/s
    with pytest.raises(RequestRefusedError, match="invalid.*tolerance") as e:
        client.plan("plane", circle, start=[0.3, 0.0, 1.1 * tol], duration=0.1, limits=ROOMY)
    assert e.value.code == "invalid"


def test_warmup_reports_progress_and_cache_statistics(client):
    mesh = next(m for m in client.meshes() if m["name"] == "plane")
    lo, hi = np.array(mesh["bbox_min"]), np.array(mesh["bbox_max"])
    centres = lo + (hi - lo) * np.array([[0.3, 0.3, 0.0], [0.5, 0.5, 0.0], [0.7, 0.6, 0.0]])
    progress = []
    t0 = time.monotonic()
    results = client.warmup("plane", centres, progress=progress.append)
    elapsed = time.monotonic() - t0
    assert len(results) == 1
    r = results[0]
    assert r["type"] == "result" and r["centres"] == 3 and r["stats"]["entries"] >= 3
    # progress messages are best effort (throttled; one racing the result is dropped)
    assert all(0 < p["done"] <= p["total"] == 3 for p in progress)
    # the documented rate: the first at once, then one per 0.2 s at most, and the worker's
    # last (done == total)
    assert len(progress) <= 2 + elapsed / 0.2


def test_status_reports_finished_streams(client):
    status = client.status()
    assert len(status) == 1 and status[0]["workers"] == 1
    finished = status[0]["finished"]
    assert finished and {"lateness_ms", "realtime", "chunks_sent"} <= set(finished[0])


def test_a_timeout_is_reported_as_a_timeout(client, skill):
    with pytest.raises(ServiceTimeoutError, match="did not finish answering"):
        # 60 s of plan: ~0.2 s of compute even as binary parts, so 20 ms is always too short
        client.plan("paper_surface", skill["skill"]["id"], duration=60.0, timeout=0.02,
                    limits=ROOMY)


def test_restart_keeps_skills_the_client_says_the_server_is_gone_and_sigterm_ends_streams(
        tmp_path):
    srv = RunningServer(tmp_path, "restart-test", meshes=["plane"]).start()
    with Client([srv.endpoint], timeout=60.0) as c:
        srv.wait(c)
        sid = c.fit("plane", name="before restart")["skill"]["id"]
        srv.proc.send_signal(signal.SIGKILL)  # no clean shutdown
        srv.proc.wait(10)
        t0 = time.monotonic()
        with pytest.raises(NoServerError, match="no MeshDMP server is reachable.*access "
                                                "control"):
            c.skills()
        # said at once (about 1 s: the liveliness check), not after the 60 s request timeout
        assert time.monotonic() - t0 < 20.0
        srv.start()  # same port, same SQLite file
        c.wait = 120.0  # the client retries while the server is away
        assert sid in [s["id"] for s in c.skills()]
        traj = c.plan("plane", sid, duration=0.5, limits=ROOMY)
        assert len(traj) == 501
        # SIGTERM mid-stream: the stream ends "stopped", saying the server is shutting down
        with c.open_stream() as rx:
            c.start_stream("plane", sid, stream_id=rx.stream_id, duration=20.0, delay_s=0.0,
                           limits=ROOMY)
            chunks = rx.chunks(timeout=10.0)
            for _ in range(10):
                next(chunks)
            srv.proc.send_signal(signal.SIGTERM)
            for _ in chunks:
                pass
        assert rx.report.end is not None, rx.report.summary()
        assert (rx.report.end.reason, rx.report.end.message) == ("stopped",
                                                                 "server shutting down")
    assert srv.proc.wait(30) == 0


def test_command_line_clients(client, server, skill, tmp_path, capsys):
    from meshdmp.apps.cli import main

    ep = ["--connect", server.endpoint]
    assert main(["meshes", *ep]) == 0
    assert "paper_surface" in capsys.readouterr().out
    assert main(["skills", *ep]) == 0
    assert skill["skill"]["id"] in capsys.readouterr().out
    out_csv = tmp_path / "plan.csv"
    assert main(["plan", *ep, "--mesh", "paper_surface", "--skill", "latest", "--duration",
                 "0.5", "--time-scaling", "--out", str(out_csv)]) == 0
    assert "planned 501 samples" in capsys.readouterr().out
    rows = np.loadtxt(out_csv, delimiter=",", skiprows=1)
    assert rows.shape == (501, 15)  # t, xyz, v, n, q, hit_boundary
    assert main(["stream", *ep, "--mesh", "paper_surface", "--skill", skill["skill"]["id"],
                 "--duration", "0.5", "--time-scaling"]) == 0
    assert "501 of 501 set-points" in capsys.readouterr().out
    assert main(["warmup", *ep, "--mesh", "plane", "--centre", "0.1,0.2,0"]) == 0
    assert "warmed 1 centres" in capsys.readouterr().out
    skill_json = tmp_path / "skill.json"
    assert main(["skills", *ep, "--get", skill["skill"]["id"], "--out", str(skill_json)]) == 0
    assert skill_json.exists()
    # the lead's `meshdmp fit` routes --connect here
    from meshdmp.apps.client_cmds import remote_fit
    import argparse

    assert remote_fit(argparse.Namespace(connect=server.endpoint, mesh="plane", demo="figure8",
                                         n_basis=12, alpha=22.0, out=None)) == 0
    assert "fitted skill sk_" in capsys.readouterr().out
    # `meshdmp serve --help` names every built-in surface
    from meshdmp import surfaces

    with pytest.raises(SystemExit) as e:
        main(["serve", "--help"])
    assert e.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    assert all(name in text.split("a built-in name (")[1].split(")")[0]
               for name in surfaces.BUILTIN)
    # errors reach the user as one line, exit code 1
    assert main(["plan", *ep, "--mesh", "paper_surface", "--skill", "sk_nope"]) == 1
    assert "not_found" in capsys.readouterr().err
