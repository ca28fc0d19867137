"""Faults, each bounded: the server SIGKILLed and restarted during queries and a stream, the
router restarted under a running stream, the bridge process SIGKILLed mid-stream.

Real processes on 127.0.0.1 (multicast off). Every client call ends with an answer or a
clear error (a :class:`~meshdmp.errors.MeshDMPError` saying what happened), every skill a
client was told about survives in SQLite, every recording (the server's ``--record-dir``
and the bridge's) is readable afterwards, and no process is left behind.
"""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from meshdmp.client.bridge import BridgeConfig, run_bridge
from meshdmp.client.client import Client, new_stream_id
from meshdmp.errors import MeshDMPError
from meshdmp.protocol import setpoints
from meshdmp.protocol.recording import Recorder, read_recording
from meshdmp.client.robot import SimulatedImpedanceRobot
from meshdmp.server.process import free_port, start_server_process, stop_server_process, \
    wait_for_server
from meshdmp.protocol.recording_check import foxglove_errors

MESH = "plane"
#: the built-in figure-8 on the 4 m plane runs at ~3.7 m/s: the bridge's speed limit is raised
BRIDGE = BridgeConfig(max_speed=6.0, stall_timeout=0.25, start_timeout=20.0)


def group_alive(pgid: int) -> list[int]:
    """Pids still alive in a process group (a server and its workers/streamer)."""
    out = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            stat = Path(f"/proc/{pid}/stat").read_text()
        except OSError:
            continue
        fields = stat.rsplit(")", 1)[1].split()
        if int(fields[2]) == pgid and fields[0] != "Z":
            out.append(int(pid))
    return out


def wait_group_gone(pgid: int, timeout: float = 10.0) -> float:
    t0 = time.monotonic()
    while group_alive(pgid):
        assert time.monotonic() - t0 < timeout, f"orphans of {pgid}: {group_alive(pgid)}"
        time.sleep(0.05)
    return time.monotonic() - t0


def kill_group(proc: subprocess.Popen) -> None:
    if group_alive(proc.pid):
        os.killpg(proc.pid, signal.SIGKILL)
    if proc.poll() is None:
        proc.wait(10)
    if proc.stdout is not None:
        proc.stdout.close()


class Caller(threading.Thread):
    """A client process stand-in: fits and plans in a loop, recording every outcome."""

    def __init__(self, endpoint: str, skill: str, k: int) -> None:
        super().__init__(daemon=True, name=f"caller-{k}")
        self.endpoint, self.skill, self.k = endpoint, skill, k
        self.stop = threading.Event()
        self.outcomes: list[tuple[float, str, str]] = []  # (time, "ok"/error class, detail)
        self.fitted: list[str] = []

    def run(self) -> None:
        with Client([self.endpoint], timeout=10.0, wait=25.0) as c:
            i = self.k
            while not self.stop.is_set():
                try:
                    if i % 3 == 0:
                        sid = c.fit(MESH, period=1.0, dt=0.01, n_basis=5, amplitude=0.1)["skill"]["id"]
                        self.fitted.append(sid)
                        self.outcomes.append((time.monotonic(), "ok", f"fit {sid}"))
                    else:
                        n = len(c.plan(MESH, self.skill, duration=0.2))
                        self.outcomes.append((time.monotonic(), "ok", f"plan {n}"))
                except MeshDMPError as exc:
                    self.outcomes.append((time.monotonic(), type(exc).__name__, str(exc)))
                except Exception as exc:  # anything else is a failure of the client
                    self.outcomes.append((time.monotonic(), "UNEXPECTED", repr(exc)))
                i += 1
                time.sleep(0.02)


def assert_recordings_readable(directory: Path) -> dict[str, int]:
    """Every file in ``directory`` is a finished or salvaged, readable, valid MCAP."""
    files = sorted(directory.iterdir())
    assert files and not [f for f in files if f.name.endswith(".part")], files
    kinds: dict[str, int] = {}
    for f in files:
        rec = read_recording(f)
        assert rec.error is None and foxglove_errors(rec) == [], (f, rec.error)
        kinds[f.name.split("-")[0]] = kinds.get(f.name.split("-")[0], 0) + 1
    return kinds


def test_server_killed_and_restarted_during_queries_and_a_stream(tmp_path):
    ep = f"tcp/127.0.0.1:{free_port()}"
    db, rec_dir = tmp_path / "skills.sqlite", tmp_path / "recordings"
    log = open(tmp_path / "server.log", "a")
    args = ["--record-dir", str(rec_dir)]
    srv = start_server_process(ep, db, "fault-a", [MESH], extra=args, log=log)
    callers: list[Caller] = []
    try:
        with Client([ep], timeout=30.0) as c:
            wait_for_server(c, "fault-a", srv)
            before = [c.fit(MESH, period=1.0, dt=0.01, name=f"b{i}",
                             amplitude=0.1)["skill"]["id"]  # 0.9 m/s: within the limits
                      for i in range(3)]
            skill = before[0]
            callers = [Caller(ep, skill, k) for k in range(3)]
            for th in callers:
                th.start()
            rx = c.open_stream(new_stream_id())
            rep = c.start_stream(MESH, skill, stream_id=rx.stream_id, duration=6.0,
                                 delay_s=0.05)
            rx.use_header(setpoints.StreamHeader.from_dict(rep["header"]))  # watches the server
            time.sleep(1.5)
            killed_at = time.monotonic()
            os.kill(srv.pid, signal.SIGKILL)  # the main process only: children must follow
            srv.wait(10)
            report = rx.run(timeout=10.0)  # ends: the server's token disappeared
            rx.close()
            noticed = time.monotonic() - killed_at
            orphans_s = wait_group_gone(srv.pid)
            assert report.server_gone and not report.complete and not report.gaps, \
                report.summary()
            assert 500 < report.setpoints < 6001
            with pytest.raises(MeshDMPError, match="no MeshDMP server is reachable"):
                c.plan(MESH, skill, duration=0.1)  # no retrying: a clear error at once
            srv = start_server_process(ep, db, "fault-a", [MESH], extra=args, log=log)
            wait_for_server(c, "fault-a", srv)
            restarted_at = time.monotonic()
            time.sleep(2.0)  # the callers keep going against the new server
            for th in callers:
                th.stop.set()
            for th in callers:
                th.join(60)
            assert not any(th.is_alive() for th in callers), "a client call never ended"
            after = c.stream(MESH, skill, duration=0.5, delay_s=0.05)
            assert after.complete, after.summary()
            listed = {s["id"] for s in c.skills()}
    finally:
        for th in callers:
            th.stop.set()
        stop_server_process(srv)
        kill_group(srv)
        log.close()

    outcomes = [o for th in callers for o in th.outcomes]
    bad = [o for o in outcomes if o[1] not in ("ok", "NoServerError", "ServiceTimeoutError",
                                                "ServiceError", "RequestRefusedError")]
    assert not bad, bad
    errors = [o for o in outcomes if o[1] != "ok"]
    assert all(o[2].strip() for o in errors)  # every error says what happened
    for th in callers:  # every client recovered once the server was back
        assert any(t > restarted_at and kind == "ok" for t, kind, _ in th.outcomes), \
            th.outcomes[-5:]
    told = set(before) | {s for th in callers for s in th.fitted}
    assert told <= listed, told - listed  # no skill a client was told about is lost
    with sqlite3.connect(db) as con:
        assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        stored = {r[0] for r in con.execute("SELECT id FROM skills")}
    assert told <= stored
    kinds = assert_recordings_readable(rec_dir)  # the killed stream's file was salvaged
    assert kinds.get("stream", 0) >= 2 and kinds.get("fit", 0) >= len(before)
    print(f"\nserver SIGKILL: stream receiver noticed in {noticed * 1e3:.0f} ms, children "
          f"gone {orphans_s:.2f} s after; {len(outcomes)} client calls, errors "
          f"{sorted({o[1] for o in errors})}; {len(told)} skills told, all stored; "
          f"recordings {kinds}")


def test_router_restarted_under_a_stream(tmp_path):
    ep = f"tcp/127.0.0.1:{free_port()}"
    log = open(tmp_path / "cluster.log", "a")

    def router() -> subprocess.Popen:
        return subprocess.Popen([sys.executable, "-m", "meshdmp.apps.cli", "router", "--listen", ep],
                                stdout=log, stderr=log, start_new_session=True)

    rt = router()
    srv = start_server_process(None, tmp_path / "skills.sqlite", "fault-r", [MESH], log=log,
                               extra=["--mode", "client", "--listen", "none", "--connect", ep])
    try:
        with Client([ep], timeout=30.0) as c:
            wait_for_server(c, "fault-r", srv)
            started = c.status()[0]["started_ns"]
            skill = c.fit(MESH, amplitude=0.2)["skill"]["id"]  # 0.9 m/s: within the limits
            sid = new_stream_id()
            with Recorder(tmp_path / "bridge.mcap", salvage=False) as rec:
                result = {}

                def follow():
                    result["report"] = run_bridge(c.session, sid, SimulatedImpedanceRobot(),
                                                  rec, config=BRIDGE, ready=ready.set)

                ready = threading.Event()
                th = threading.Thread(target=follow, daemon=True)
                th.start()
                assert ready.wait(10)
                c.start_stream(MESH, skill, stream_id=sid, duration=5.0, delay_s=0.05)
                time.sleep(1.5)
                os.killpg(rt.pid, signal.SIGKILL)
                rt.wait(10)
                with pytest.raises(MeshDMPError, match="no reply"):  # a clear error at once
                    c.plan(MESH, skill, duration=0.1)
                th.join(30)
                assert not th.is_alive()
            bridge = result["report"]
            rt = router()
            c.wait = 30.0
            t0 = time.monotonic()
            assert len(c.plan(MESH, skill, duration=0.2)) == 201  # the same server, back
            back = time.monotonic() - t0
            c.wait = 0.0
            status = c.status()[0]
            assert status["started_ns"] == started and status["worker_restarts"] == 0
            assert skill in {s["id"] for s in c.skills()}
            after = c.stream(MESH, skill, duration=0.5, delay_s=0.05)
            assert after.complete, after.summary()
    finally:
        stop_server_process(srv)
        kill_group(srv)
        kill_group(rt)
        log.close()
    assert bridge.outcome in ("source_lost", "stall", "underrun"), (bridge.outcome,
                                                                    bridge.events)
    assert bridge.rejected_total == 0 and bridge.played > 500
    rb = read_recording(tmp_path / "bridge.mcap")
    assert rb.complete and foxglove_errors(rb) == []
    print(f"\nrouter SIGKILL mid-stream: bridge {bridge.outcome} ({bridge.message}), stop "
          f"{bridge.stop_duration:.3f} s; queries answered again {back:.2f} s after the router "
          "restart, same server, skills kept")


def _bridge_process(ep: str, sid: str, record: Path, log) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "meshdmp.apps.cli", "bridge", sid, "--connect", ep, "--record",
         str(record), "--max-speed", "6", "--start-timeout", "30", "--json"],
        stdout=subprocess.PIPE, stderr=log, text=True, start_new_session=True)


def _lines_until(proc: subprocess.Popen, word: str, most: int = 5) -> list[str]:
    """The bridge's first lines of output, up to the one saying ``word`` (at most ``most``)."""
    assert proc.stdout is not None
    lines: list[str] = []
    while not lines or word not in lines[-1]:
        assert len(lines) < most, f"no {word!r} in the bridge's first lines: {lines}"
        lines.append(proc.stdout.readline())
    return lines


def test_bridge_killed_mid_stream_recording_salvaged_server_unaffected(tmp_path):
    ep = f"tcp/127.0.0.1:{free_port()}"
    log = open(tmp_path / "bridge.log", "a")
    srv = start_server_process(ep, tmp_path / "skills.sqlite", "fault-b", [MESH], log=log)
    bridges: list[subprocess.Popen] = []
    record = tmp_path / "robot.mcap"
    try:
        with Client([ep], timeout=30.0) as c:
            wait_for_server(c, "fault-b", srv)
            skill = c.fit(MESH, amplitude=0.2)["skill"]["id"]  # 0.9 m/s: within the limits
            first = new_stream_id()
            bridges.append(_bridge_process(ep, first, record, log))
            _lines_until(bridges[0], "waiting")  # subscribed: the stream may start
            c.start_stream(MESH, skill, stream_id=first, duration=3.0, delay_s=1.0)
            time.sleep(2.0)  # 1 s delay + ~1 s of play-out
            os.killpg(bridges[0].pid, signal.SIGKILL)
            bridges[0].wait(10)
            part = record.with_name(record.name + ".part")
            assert part.exists() and not record.exists()
            killed = read_recording(part)  # readable as it is, up to its last chunk
            assert killed.topics()["/setpoints"].count > 100
            deadline = time.monotonic() + 15
            while first not in [f["stream_id"] for f in c.status()[0]["finished"]]:
                assert time.monotonic() < deadline, "the stream never ended"
                time.sleep(0.2)
            done = [f for f in c.status()[0]["finished"] if f["stream_id"] == first][0]
            assert done["reason"] == "completed" and done["last_seq"] == 3000  # unaffected
            second = new_stream_id()  # a restarted bridge salvages the leftover first
            bridges.append(_bridge_process(ep, second, record, log))
            lines = _lines_until(bridges[1], "waiting")
            assert any("salvaged" in line for line in lines), lines
            c.start_stream(MESH, skill, stream_id=second, duration=1.0, delay_s=1.0)
            out, _ = bridges[1].communicate(timeout=60)
    finally:
        for b in bridges:
            kill_group(b)
        stop_server_process(srv)
        kill_group(srv)
        log.close()
    report = json.loads(out[out.index("{"):out.rindex("}") + 1])
    assert bridges[1].returncode == 0 and report["outcome"] == "completed", report
    salvaged = sorted(tmp_path.glob("robot*.mcap"))
    assert len(salvaged) == 2 and not list(tmp_path.glob("*.part")), salvaged
    for f in salvaged:
        rec = read_recording(f)
        assert rec.error is None and foxglove_errors(rec) == [] and rec.topics()["/setpoints"].count
    print(f"\nbridge SIGKILL: leftover held {killed.topics()['/setpoints'].count} set-points, "
          f"salvaged on the next start; the server's stream completed "
          f"({done['chunks_sent']} chunks); the next bridge run completed")


def test_server_dying_before_the_header_is_reported_as_gone_not_a_timeout(tmp_path):
    """The stream's server is SIGKILLed after its stream-start reply, before its header goes
    out (``delay_s`` 5 s): a receiver that subscribed before the start and is given the
    reply's header only after the death (as :meth:`Client.stream` may be, by a race), and
    one that never gets a header, both end with ``server_gone`` at once, not with a
    silence timeout."""
    ep = f"tcp/127.0.0.1:{free_port()}"
    with open(tmp_path / "server.log", "a") as log:
        srv = start_server_process(ep, tmp_path / "skills.sqlite", "fault-h", [MESH], log=log)
    try:
        with Client([ep], timeout=30.0) as c:
            wait_for_server(c, "fault-h", srv)
            skill = c.fit(MESH, period=1.0, dt=0.01, amplitude=0.1)["skill"]["id"]  # in limits
            with c.open_stream() as given, c.open_stream(given.stream_id) as bare:
                rep = c.start_stream(MESH, skill, stream_id=given.stream_id, duration=1.0,
                                     delay_s=5.0)
                kill_group(srv)
                time.sleep(0.5)  # the token is gone before the header is taken
                given.use_header(setpoints.StreamHeader.from_dict(rep["header"]))
                t0 = time.monotonic()
                r_given = given.run(timeout=4.0)
                r_bare = bare.run(timeout=4.0)
                waited = time.monotonic() - t0
    finally:
        kill_group(srv)
    for r in (r_given, r_bare):
        assert r.server_gone and r.setpoints == 0 and not r.complete, r.summary()
    assert r_given.header.server == "fault-h" and r_bare.header is None
    assert waited < 2.0, waited  # not the 4 s silence timeout
