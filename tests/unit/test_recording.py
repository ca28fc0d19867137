"""MCAP recordings: lossless read-back, Foxglove schemas, indexes, crash safety and salvage."""

from __future__ import annotations

import base64
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from meshdmp.protocol.recording import (
    SCHEMAS,
    Recorder,
    RecordingError,
    read_recording,
    salvage_leftovers,
    summarize,
)
from meshdmp.protocol.recording_check import foxglove_errors, message_errors, official, schema_errors

def _small_mesh():
    # a 2x2 grid of quads (exact binary fractions are not needed: floats must round-trip)
    rng = np.random.default_rng(5)
    V = np.array([[x, y, 0.0] for y in range(3) for x in range(3)], float)
    V += rng.normal(scale=1e-3, size=V.shape)
    F = []
    for j in range(2):
        for i in range(2):
            a = 3 * j + i
            F += [[a, a + 1, a + 4], [a, a + 4, a + 3]]
    F = np.array(F)
    return SimpleNamespace(vertices=V, faces=F, name="grid",
                           info=lambda: {"name": "grid", "n_vertices": 9, "n_faces": 8})


def test_the_declared_schemas_are_the_official_definitions():
    # every foxglove.* JSON Schema written into the files has, at every level, the fields of
    # Foxglove's official definition (foxglove-schemas-protobuf), all required
    foxglove = [name for name in SCHEMAS if name.startswith("foxglove.")]
    assert len(foxglove) == 5
    for name in foxglove:
        assert schema_errors(SCHEMAS[name], official(name).DESCRIPTOR) == [], name
    # and the check can fail: a field missing two levels down, a renamed field, one not required
    broken = json.loads(json.dumps(SCHEMAS["foxglove.PoseInFrame"]))
    del broken["properties"]["pose"]["properties"]["orientation"]["properties"]["w"]
    assert "$.pose.orientation: declares fields ['x', 'y', 'z']" in \
        schema_errors(broken, official("foxglove.PoseInFrame").DESCRIPTOR)[0]
    broken = json.loads(json.dumps(SCHEMAS["foxglove.Log"]))
    broken["required"].remove("line")
    assert "requires" in schema_errors(broken, official("foxglove.Log").DESCRIPTOR)[0]
    assert official("meshdmp.JointState") is None and official("foxglove.NoSuch") is None


def test_official_check_catches_missing_fields_wrong_types_bad_times_and_enums():
    good = {"timestamp": {"sec": 1, "nsec": 2}, "frame_id": "world",
            "pose": {"position": {"x": 0, "y": 0.5, "z": 1}, "orientation": {"x": 0, "y": 0, "z": 0, "w": 1}}}
    assert message_errors("foxglove.PoseInFrame", good) == []
    bad = json.loads(json.dumps(good))
    del bad["pose"]["orientation"]["w"]
    bad["timestamp"]["nsec"] = 10**9
    errs = message_errors("foxglove.PoseInFrame", bad)
    assert any("$.pose.orientation: missing field 'w'" in e for e in errs), errs
    assert any("$.timestamp" in e and "out of range" in e for e in errs), errs
    bad = {**good, "frame_id": 3}
    assert "frame_id" in message_errors("foxglove.PoseInFrame", bad)[0]
    bad = {**good, "colour": "red"}
    assert "no field named \"colour\"" in message_errors("foxglove.PoseInFrame", bad)[0]
    log = {"timestamp": {"sec": 0, "nsec": 0}, "level": 9, "message": "", "name": "", "file": "", "line": 0}
    assert "9 is not a value of foxglove.Log.Level" in message_errors("foxglove.Log", log)[0]
    assert "Value out of range" in message_errors("foxglove.Log", {**log, "level": 2, "line": -1})[0]
    model = {"pose": good["pose"], "scale": {"x": 1, "y": 1, "z": 1}, "color": {"r": 1, "g": 1, "b": 1, "a": 1},
             "override_color": False, "url": "", "media_type": "model/stl", "data": "not base64!"}
    assert message_errors("foxglove.ModelPrimitive", model)  # the STL bytes must be base64


def test_round_trip_is_lossless_and_valid(tmp_path):
    rng = np.random.default_rng(2235)
    n = 500
    t = np.arange(n) * 1e-3
    P = rng.normal(size=(n, 3))
    Q = rng.normal(size=(n, 4))
    Q /= np.linalg.norm(Q, axis=1, keepdims=True)
    F = P + rng.normal(scale=1e-3, size=P.shape)
    mesh = _small_mesh()
    plan = SimpleNamespace(positions=rng.normal(size=(50, 3)), centres=rng.normal(size=(50, 3)))
    demo_t, demo_X = np.arange(20) * 0.01, rng.normal(size=(20, 3))
    path = tmp_path / "run.mcap"
    with Recorder(path, mesh=mesh, t0_ns=1_700_000_000_000_000_000) as rec:
        rec.record_setpoints(t, P, Q)  # bulk, as the server does
        for k in range(n):  # one by one, as the bridge does
            rec.record_robot_pose(float(t[k]), F[k], Q[k])
        rec.record_plan(plan, t=0.0)
        rec.record_demo(demo_t, demo_X)
        rec.record_log(0.25, "watchdog: stream ended", "warning")
    assert path.exists() and not (tmp_path / "run.mcap.part").exists()
    r = read_recording(path)
    assert r.complete and r.error is None
    assert foxglove_errors(r) == []
    ts, P2, Q2 = r.poses("/setpoints")
    np.testing.assert_array_equal(P2, P)
    np.testing.assert_array_equal(Q2, Q)
    np.testing.assert_array_equal(ts, 1_700_000_000_000_000_000 + np.round(t * 1e9).astype(np.int64))
    tf, F2, Q3 = r.poses("/robot/pose")
    np.testing.assert_array_equal(F2, F)
    np.testing.assert_array_equal(Q3, Q)
    _, D2, _ = r.poses("/demo/pose")
    np.testing.assert_array_equal(D2, demo_X)
    (_, plan_msg), = r.decoded("/plan")
    pts = plan_msg["entities"][0]["lines"][0]["points"]
    np.testing.assert_array_equal([[p["x"], p["y"], p["z"]] for p in pts], plan.positions)
    assert plan_msg["entities"][1]["id"] == "plan/centre"
    (_, mesh_msg), = r.decoded("/mesh")
    tri = mesh_msg["entities"][0]["triangles"][0]
    np.testing.assert_array_equal([[p["x"], p["y"], p["z"]] for p in tri["points"]], mesh.vertices)
    np.testing.assert_array_equal(np.reshape(tri["indices"], (-1, 3)), mesh.faces)
    (_, log_msg), = r.decoded("/log")
    assert log_msg["level"] == 3 and log_msg["message"] == "watchdog: stream ended"
    # the attachment is the mesh, losslessly
    (name, media, data), = r.attachments
    assert name == "mesh/grid.obj" and media == "model/obj"
    V = np.array([[float(x) for x in line.split()[1:]] for line in data.decode().splitlines()
                  if line.startswith("v ")])
    np.testing.assert_array_equal(V, mesh.vertices)
    meta = dict(r.metadata)
    assert json.loads(meta["mesh"]["n_faces"]) == 8


def test_file_is_indexed_with_small_chunks_for_foxglove(tmp_path):
    from mcap.reader import make_reader

    path = tmp_path / "idx.mcap"
    with Recorder(path) as rec:
        n = 3000
        rec.record_setpoints(np.arange(n) * 1e-3, np.zeros((n, 3)), np.tile([0, 0, 0, 1.0], (n, 1)))
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary.statistics.message_count == 3000
        assert len(summary.chunk_indexes) >= 10
        assert max(c.uncompressed_size for c in summary.chunk_indexes) < 40 * 1024
        assert all(c.message_index_offsets for c in summary.chunk_indexes)
        assert sum(1 for _ in reader.iter_messages()) == 3000
    s = summarize(path)
    assert s["topics"]["/setpoints"]["count"] == 3000
    assert s["duration_s"] == pytest.approx(2.999)


def test_model_primitive_carries_stl_bytes(tmp_path):
    mesh = _small_mesh()
    path = tmp_path / "model.mcap"
    with Recorder(path, mesh=mesh, mesh_as="model"):
        pass
    r = read_recording(path)
    assert foxglove_errors(r) == []
    (_, msg), = r.decoded("/mesh")
    model = msg["entities"][0]["models"][0]
    stl = base64.b64decode(model["data"])
    assert model["media_type"] == "model/stl"
    assert int.from_bytes(stl[80:84], "little") == 8 and len(stl) == 84 + 50 * 8


def test_full_queue_drops_and_counts_instead_of_blocking(tmp_path):
    rec = Recorder(tmp_path / "drop.mcap", queue_size=10)
    t0 = time.perf_counter()
    for k in range(5000):
        rec.record_setpoints(k * 1e-3, [0, 0, 0], [0, 0, 0, 1.0])
    elapsed = time.perf_counter() - t0
    rec.close()
    assert rec.stats.dropped > 0  # a full queue drops: it never waits for the writer
    assert rec.stats.written + rec.stats.dropped == 5000
    assert elapsed < 5.0  # a hang bound only: 5000 calls take ~1 ms (bench_bridge.py)


_WRITER = textwrap.dedent("""
    import sys, time
    from meshdmp.protocol.recording import Recorder
    rec = Recorder(sys.argv[1], t0_ns=0)
    t0 = time.monotonic()
    k = 0
    print("started", flush=True)
    while True:
        t = time.monotonic() - t0
        rec.record_setpoints(t, [t, 0.0, 0.0], [0, 0, 0, 1.0])
        rec.record_robot_pose(t, [t, 0.0, 0.0], [0, 0, 0, 1.0])
        k += 1
        time.sleep(0.001)
""")


def test_killed_writer_leaves_a_part_that_salvages_to_within_half_a_second(tmp_path):
    path = tmp_path / "crash.mcap"
    proc = subprocess.Popen([sys.executable, "-c", _WRITER, str(path)], stdout=subprocess.PIPE,
                            text=True)
    try:
        assert proc.stdout.readline().strip() == "started"
        time.sleep(1.5)
        # the time the writer has reached when killed (its own clock starts ~ at "started")
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stdout.close()
    part = tmp_path / "crash.mcap.part"
    assert part.exists() and not path.exists()
    raw = read_recording(part)
    assert not raw.complete and raw.error
    _, P, _ = raw.poses("/setpoints")  # x = the writer's clock when it recorded the sample
    results = salvage_leftovers(tmp_path)
    assert len(results) == 1 and results[0].output == path and not part.exists()
    r = read_recording(path)
    assert r.complete and foxglove_errors(r) == []
    _, P2, _ = r.poses("/setpoints")
    np.testing.assert_array_equal(P2, P)
    assert P2[-1, 0] > 1.5 - 0.5  # the child's clock reached >= 1.5 s: at most 0.5 s is lost


def test_kill_loses_at_most_the_last_flush_interval(tmp_path):
    # in-process variant with an exact reference: stop writing, copy the .part as a
    # crash would leave it, compare with what was recorded
    path = tmp_path / "live.mcap"
    rec = Recorder(path, t0_ns=0)
    n = 1200
    for k in range(n):
        rec.record_setpoints(k * 1e-3, [k * 1e-3, 0, 0], [0, 0, 0, 1.0])
        time.sleep(0.001)
    time.sleep(0.3)  # > flush interval: everything queued is on disk now
    snapshot = tmp_path / "copy.mcap.part"
    snapshot.write_bytes((tmp_path / "live.mcap.part").read_bytes())
    # a live writer's part is never salvaged
    assert [r.part for r in salvage_leftovers(tmp_path)] == [snapshot]
    assert (tmp_path / "live.mcap.part").exists()
    rec.close()
    r = read_recording(tmp_path / "copy.mcap")
    _, P, _ = r.poses("/setpoints")
    assert len(P) == n


def test_bad_paths_and_files_say_what_is_wrong(tmp_path):
    with pytest.raises(RecordingError, match="must end with .mcap"):
        Recorder(tmp_path / "x.bag")
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"this is not an mcap file at all")
    with pytest.raises(RecordingError, match="not an MCAP file"):
        read_recording(junk)
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    r = read_recording(empty)
    assert not r.complete and "empty" in r.error
    with pytest.raises(RecordingError, match="cannot read"):
        read_recording(tmp_path / "missing.mcap")
    rec = Recorder(tmp_path / "busy.mcap")
    try:
        with pytest.raises(RecordingError, match="another process"):
            Recorder(tmp_path / "busy.mcap", salvage=False)
    finally:
        rec.close()
    assert os.path.exists(tmp_path / "busy.mcap")


def _bridge_like_recording(path):
    mesh = _small_mesh()
    t = np.arange(300) * 1e-3
    P = np.stack([0.5 + 0.4 * np.cos(2 * np.pi * t), 1 + 0.4 * np.sin(2 * np.pi * t), 0 * t], 1)
    Q = np.tile([1.0, 0, 0, 0], (300, 1))
    with Recorder(path, mesh=mesh) as rec:
        rec.record_plan(SimpleNamespace(positions=P), t=0.0)
        for k in range(300):
            rec.record_setpoints(float(t[k]), P[k], Q[k])
            rec.record_robot_pose(float(t[k]), P[max(k - 20, 0)], Q[k])
    return path


def test_plot_recording_writes_both_pictures(tmp_path):
    import matplotlib.image as mpimg

    from meshdmp.apps.plots import plot_recording

    path = _bridge_like_recording(tmp_path / "run.mcap")
    written = plot_recording(path, tmp_path / "fig.png")
    assert [w.name for w in written] == ["fig.png", "fig-3d.png"]
    for w in written:
        assert w.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        img = mpimg.imread(w)
        assert img.shape[0] > 300 and img.shape[1] > 300
        assert img[..., :3].std() > 0.05  # not a blank canvas


def test_inspect_cli_summarises_validates_salvages_and_plots(tmp_path, capsys):
    from meshdmp.apps.cli import main

    path = _bridge_like_recording(tmp_path / "run.mcap")
    assert main(["inspect", str(path), "--validate", "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["complete"] and s["validation_errors"] == []
    assert s["topics"]["/setpoints"] == {**s["topics"]["/setpoints"], "count": 300,
                                         "schema": "foxglove.PoseInFrame"}
    assert main(["inspect", str(path), "--plot", str(tmp_path / "p.png")]) == 0
    out = capsys.readouterr().out
    assert "foxglove.FrameTransform" in out and "p-3d.png" in out and (tmp_path / "p.png").exists()
    # a crash leftover: cut the file in the middle of its data
    data = path.read_bytes()
    part = tmp_path / "cut.mcap.part"
    part.write_bytes(data[: len(data) // 2])
    assert main(["inspect", str(part)]) == 0
    assert "TRUNCATED" in capsys.readouterr().out
    assert main(["inspect", str(part), "--salvage"]) == 0
    out = capsys.readouterr().out
    assert "salvaged" in out and (tmp_path / "cut.mcap").exists() and not part.exists()
