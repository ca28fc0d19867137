"""Server-side recordings and the plan's tool clearance, through a real `meshdmp serve`.

One server process (peer mode on a free loopback port, multicast off) serving the
built-in ``panel`` and ``plane``, recording to a temporary folder that was seeded with
the leftover ``*.mcap.part`` of a dead writer (the server must salvage it on start).
Every recording is read back, validated against the Foxglove schemas and compared
value by value with what the server sent.
"""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path

import numpy as np
import pytest

from meshdmp import surfaces
from meshdmp.client.client import Client
from meshdmp.errors import ConfigError, RequestRefusedError
from meshdmp.protocol import messages
from meshdmp.protocol.recording import Recorder, read_recording
from meshdmp.server import process
from meshdmp.server.config import load_config
from meshdmp.protocol.recording_check import foxglove_errors

FOXGLOVE = {"/mesh": "foxglove.SceneUpdate", "/demo": "foxglove.SceneUpdate",
            "/demo/pose": "foxglove.PoseInFrame", "/plan": "foxglove.SceneUpdate",
            "/setpoints": "foxglove.PoseInFrame", "/log": "foxglove.Log"}


def _wait_for(pattern: str, directory: Path, timeout: float = 20.0) -> Path:
    """The one finished recording matching ``pattern`` (files are finished asynchronously)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        hits = sorted(directory.glob(pattern))
        if hits:
            assert len(hits) == 1, hits
            return hits[0]
        time.sleep(0.05)
    raise AssertionError(f"no {pattern} in {directory} after {timeout:g} s: "
                         f"{sorted(p.name for p in directory.iterdir())}")


def _check(path: Path, topics: dict[str, int | None]) -> object:
    """Complete, valid, Foxglove schemas, the expected topics (count or None = any)."""
    rec = read_recording(path)
    assert rec.complete and rec.error is None
    assert foxglove_errors(rec) == []
    found = rec.topics()
    assert set(found) == set(topics), sorted(found)
    for topic, count in topics.items():
        assert found[topic].schema == FOXGLOVE[topic]
        if count is not None:
            assert found[topic].count == count, (topic, found[topic].count)
    return rec


def _seed_leftover(directory: Path) -> int:
    """A ``.mcap.part`` as a killed writer leaves it (flushed chunks, no footer, no lock)."""
    directory.mkdir(parents=True)
    rec = Recorder(directory / "seed.mcap", salvage=False, flush_interval=0.05)
    n = 200
    rec.record_setpoints(np.arange(n) * 1e-3, np.zeros((n, 3)), np.tile([0, 0, 0, 1.0], (n, 1)))
    deadline = time.monotonic() + 10
    while (rec.stats.written < n or rec.stats.flushes < 1) and time.monotonic() < deadline:
        time.sleep(0.01)
    time.sleep(0.1)  # one more flush interval: the chunk with the last message is on disk
    shutil.copy(rec.part, directory / "leftover.mcap.part")
    rec.close().unlink()
    return n


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("recording")
    rec_dir = tmp / "rec"
    seeded = _seed_leftover(rec_dir)
    endpoint = f"tcp/127.0.0.1:{process.free_port()}"
    log_path = tmp / "server.log"
    with open(log_path, "w") as log:
        proc = process.start_server_process(endpoint, tmp / "skills.sqlite", "rec-test",
                                            ["panel", "plane"],
                                            extra=["--record-dir", str(rec_dir)], log=log)
    try:
        with Client([endpoint], timeout=60.0) as c:
            process.wait_for_server(c, "rec-test", proc)
            yield c, rec_dir, seeded
    finally:
        code = process.stop_server_process(proc)
    assert code == 0, log_path.read_text()


@pytest.fixture(scope="module")
def skill(server):
    c, _, _ = server
    # the panel's figure-8 at a polishing speed (0.1 m/s): within the default limits
    return c.fit("panel", name="figure-8", period=10.0)["skill"]


def test_the_server_salvages_a_dead_writers_leftover_on_start(server):
    _, rec_dir, seeded = server
    assert not (rec_dir / "leftover.mcap.part").exists()
    rec = _check(rec_dir / "leftover.mcap", {"/setpoints": seeded})
    t_ns, P, _ = rec.poses("/setpoints")
    np.testing.assert_array_equal(np.diff(t_ns), 1_000_000)


def test_a_fit_records_the_demonstration_and_the_mesh(server, skill):
    _, rec_dir, _ = server
    path = _wait_for(f"fit-{skill['id']}.mcap", rec_dir)
    rec = _check(path, {"/mesh": 1, "/demo": 1, "/demo/pose": None, "/log": 1})
    mesh = surfaces.builtin("panel")
    # what the server generated (its built-in amplitude: 0.1 m on the panel at a 10 s period)
    t, X = surfaces.figure8_demo(mesh, period=10.0,
                                 amplitude=surfaces.builtin_demo_amplitude(mesh, 10.0))
    t_ns, P, Q = rec.poses("/demo/pose")
    np.testing.assert_array_equal(P, X)  # lossless
    np.testing.assert_array_equal(t_ns - t_ns[0], np.round((t - t[0]) * 1e9).astype(np.int64))
    (_, scene), = rec.decoded("/mesh")
    tri = scene["entities"][0]["triangles"][0]
    V = np.array([[p["x"], p["y"], p["z"]] for p in tri["points"]])
    np.testing.assert_array_equal(V, mesh.vertices)
    np.testing.assert_array_equal(np.reshape(tri["indices"], (-1, 3)), mesh.faces)
    (name, media, data), = rec.attachments
    assert (name, media) == ("mesh/panel.obj", "model/obj")
    assert data.count(b"\nv ") == len(mesh.vertices) and data.count(b"\nf ") == len(mesh.faces)
    meta = dict(rec.metadata)["meshdmp"]
    assert meta["kind"] == "fit" and meta["skill"] == skill["id"] and meta["mesh"] == "panel"
    assert json.loads(meta["rmse"]) == pytest.approx(skill["rmse"])


def test_a_plan_records_the_path_and_every_sample_it_sent(server, skill):
    c, rec_dir, _ = server
    traj = c.plan("panel", skill["id"], duration=1.5)
    assert traj.clearance is None  # no tool given: no check, reply as before
    path = _wait_for(f"plan-{skill['id']}-*.mcap", rec_dir)
    rec = _check(path, {"/mesh": 1, "/plan": 1, "/setpoints": len(traj), "/log": 1})
    t_ns, P, Q = rec.poses("/setpoints")
    np.testing.assert_array_equal(P, traj.positions)
    np.testing.assert_array_equal(Q, traj.orientations)
    np.testing.assert_array_equal(t_ns - t_ns[0], np.round(traj.t * 1e9).astype(np.int64))
    (_, scene), = rec.decoded("/plan")
    line = scene["entities"][0]["lines"][0]["points"]
    np.testing.assert_array_equal([[p["x"], p["y"], p["z"]] for p in line], traj.positions)
    path.unlink()  # later tests glob plan-* again


def _recorded_stream(rec_dir: Path, stream_id: str, n_expected: int | None):
    path = _wait_for(f"stream-{stream_id}-*.mcap", rec_dir)
    return _check(path, {"/mesh": 1, "/plan": 1, "/setpoints": n_expected, "/log": 2})


def test_a_stream_records_the_setpoints_as_sent(server, skill):
    c, rec_dir, _ = server
    chunks = []
    with c.open_stream() as rx:
        rep = c.start_stream("panel", skill["id"], stream_id=rx.stream_id, duration=1.0)
        report = rx.run(timeout=10.0, on_chunk=chunks.append)
    assert report.complete and "clearance" not in rep
    sent = np.concatenate([ch.records for ch in chunks])
    rec = _recorded_stream(rec_dir, rx.stream_id, len(sent))
    t_ns, P, Q = rec.poses("/setpoints")
    np.testing.assert_array_equal(P, sent["position"])
    np.testing.assert_array_equal(Q, sent["orientation"])
    # stamped at each set-point's play-out time on the server's clock
    np.testing.assert_array_equal(t_ns, rep["header"]["start_time_ns"] + sent["t_ns"])
    logs = [m["message"] for _, m in rec.decoded("/log")]
    assert "ended: completed" in logs[-1] and f"last_seq {len(sent) - 1}" in logs[-1]
    meta = dict(rec.metadata)["meshdmp"]
    assert meta["kind"] == "stream" and meta["stream_id"] == rx.stream_id


def test_a_stopped_stream_is_recorded_up_to_its_last_sent_setpoint(server, skill):
    c, rec_dir, _ = server
    chunks = []
    with c.open_stream() as rx:
        c.start_stream("panel", skill["id"], stream_id=rx.stream_id, duration=10.0)
        deadline = time.monotonic() + 10
        for ch in rx.chunks(timeout=5.0):
            chunks.append(ch)
            if time.monotonic() > deadline or len(chunks) == 40:  # 0.4 s in
                (stopped,) = c.stop_stream(rx.stream_id)
                break
        chunks.extend(rx.chunks(timeout=2.0))  # what was in flight
    last = stopped["last_seq"]
    sent = np.concatenate([ch.records for ch in chunks])
    assert 399 <= last < 2000 and sent["seq"][-1] == last
    rec = _recorded_stream(rec_dir, rx.stream_id, last + 1)
    _, P, _ = rec.poses("/setpoints")
    np.testing.assert_array_equal(P, sent["position"])
    assert "ended: stopped" in [m["message"] for _, m in rec.decoded("/log")][-1]


TOOL = {"radius": 0.02, "length": 0.15, "tip_length": 0.01, "every": 10}


def test_a_plan_whose_tool_gouges_is_refused_with_the_clearance_summary(server, skill):
    c, rec_dir, _ = server
    with pytest.raises(RequestRefusedError) as info:
        c.plan("panel", skill["id"], duration=1.0, tool=TOOL)
    e = info.value
    assert e.code == messages.GOUGING == "gouging"
    report = e.details["clearance"]
    assert report["n_samples"] == 1001 and report["n_checked"] == 101
    assert report["n_gouging"] > 0 and report["max_gouge_depth"] > TOOL["radius"] / 10
    assert report["ok"] is False and report["tool"]["radius"] == TOOL["radius"]
    assert "gouges the surface" in e.server_message
    # the same refusal for a stream: nothing is streamed
    with pytest.raises(RequestRefusedError) as info:
        c.start_stream("panel", skill["id"], duration=1.0, tool=TOOL)
    assert info.value.code == "gouging"
    assert not list(rec_dir.glob(f"plan-{skill['id']}-*.mcap"))  # refused plans: no file


def test_allow_gouge_returns_the_plan_with_its_clearance_report(server, skill):
    c, _, _ = server
    plain = c.plan("panel", skill["id"], duration=1.0)
    traj = c.plan("panel", skill["id"], duration=1.0, tool=TOOL, allow_gouge=True)
    np.testing.assert_array_equal(traj.positions, plain.positions)  # the check changes nothing
    report = traj.clearance
    assert report["n_gouging"] > 0 and report["ok"] is False
    assert report["first_gouging"] == sorted(report["first_gouging"])
    assert all(i % 10 == 0 or i == 1000 for i in report["first_gouging"])


def test_a_flat_pad_on_the_plane_passes_the_check(server):
    c, _, _ = server
    sk = c.fit("plane", name="figure-8", amplitude=0.2)["skill"]["id"]  # within limits
    traj = c.plan("plane", sk, duration=0.5, tool={"radius": 0.05, "every": 5})
    assert traj.clearance["ok"] is True and traj.clearance["n_gouging"] == 0
    assert traj.clearance["n_checked"] == 101


def test_the_recording_folder_comes_from_the_toml_file_or_the_flag(tmp_path):
    (tmp_path / "srv.toml").write_text('[recording]\ndir = "recs"\n')
    assert load_config(tmp_path / "srv.toml").record_dir == str(tmp_path / "recs")
    assert load_config(tmp_path / "srv.toml", record_dir="/data/x").record_dir == "/data/x"
    assert load_config(None).record_dir is None  # off by default
    (tmp_path / "bad.toml").write_text('[recording]\nfolder = "recs"\n')
    with pytest.raises(ConfigError, match=r"unknown field `folder` - at `\$.recording`; allowed: dir"):
        load_config(tmp_path / "bad.toml")
