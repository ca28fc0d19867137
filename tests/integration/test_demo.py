"""The main job (`meshdmp demo`) end to end on a 3 s stream: server -> fit -> plan -> stream ->
bridge -> simulated KUKA LBR iiwa 14 pressing on the fender, with its recordings and pictures checked."""

from __future__ import annotations

import argparse
import re

import numpy as np

from meshdmp import surfaces
from meshdmp.clearance import SurfaceDistance
from meshdmp.rotations import quat_angle_many
from meshdmp.protocol.recording import read_recording
from meshdmp.apps import demo
from meshdmp.protocol.recording_check import foxglove_errors


def test_the_main_job_drives_the_simulated_robot_and_leaves_recordings_and_pictures(
        tmp_path, capsys):
    code = demo.main(argparse.Namespace(duration=3.0, out=str(tmp_path), robot="iiwa14"))
    out = capsys.readouterr().out
    assert code == 0, out + (tmp_path / "demo_server.log").read_text()
    # the summary
    assert "3001 of 3001 set-points" in out and "gaps 0, out of order 0; end: completed" in out
    assert "bridge: 3001 set-points received, 3001 accepted, 0 rejected, played out" in out
    assert "watchdog: completed" in out
    assert re.search(r"  dwell: (no tick held mid-stream \(no dwell\)|\d+ ticks held mid-stream "
                     r"\(.*\) in \d+ hold\(s\), longest [\d.]+ ms at [\d.]+ s into the play-out)", out), out
    # the bridge ran with its default motion limits; the plan moves at a polishing speed
    assert "bridge limits (the defaults): 1 m/s, 6 rad/s" in out
    speed = float(re.search(r"peak speed ([\d.]+) m/s", out).group(1))
    assert 0.05 < speed <= 0.15
    # the shipped cell: the server chose the disc's spin and reports the joint margins
    m = re.search(r"disc spin about the tool axis (-?[\d.]+) deg \(chosen.*joint margins to the "
                  r"position limits A1 \d+, .*A7 \d+ deg \(smallest ([\d.]+) deg", out)
    assert m, out
    assert float(m.group(2)) >= 5.0  # the cell's joint_margin_deg
    assert re.search(r"bridge pre-flight in its cell: \d+ buffered set-points checked", out), out
    m = re.search(r"tangential error RMS ([\d.]+) mm, max ([\d.]+) mm; orientation RMS ([\d.]+) "
                  r"deg, max ([\d.]+) deg", out)
    assert m, out
    rms_mm, max_mm, rms_deg, max_deg = map(float, m.groups())
    assert 0 < rms_mm <= max_mm and rms_mm <= 2.0 and 0 < rms_deg <= max_deg and rms_deg <= 0.5
    f = re.search(r"contact force \(20 ms mean, over the ([\d.]+) s of contact\) ([\d.]+) \+- "
                  r"([\d.]+) N, ([\d.]+) % within", out)
    assert f and float(f.group(1)) > 2.5 and abs(float(f.group(2)) - 10.0) < 2.0, out
    assert float(f.group(4)) >= 90.0  # over the contact phase: the approach is reported apart
    assert "joint limits (KUKA's LBR iiwa 14 R820): 0 violations" in out
    assert re.search(r"simulation: [\d.]+ s simulated in [\d.]+ s of compute", out)
    assert "server stopped (exit code 0)" in out

    # the bridge's recording: complete, valid, commanded and followed at the same ticks, the arm
    rb = read_recording(tmp_path / "bridge.mcap")
    assert rb.complete and foxglove_errors(rb) == []
    assert set(rb.topics()) == {"/mesh", "/setpoints", "/robot/pose", "/log", "/robot/joint_states",
                                "/robot/links", "/robot/arm"}
    tc, Pc, Qc = rb.poses("/setpoints")
    tf, Pf, Qf = rb.poses("/robot/pose")
    np.testing.assert_array_equal(tc, tf)
    assert len(tc) >= 3001
    assert rb.topics()["/robot/joint_states"].count >= 3000 // 20
    # the followed TCP stays on the part, close to the commanded point along it
    e = np.linalg.norm(Pc - Pf, axis=1)
    assert np.percentile(e, 50) < 2e-3
    assert np.degrees(quat_angle_many(Qc, Qf).max()) < 1.0
    # the arm waited 5 cm above the plan's start; from the end of its approach on every
    # commanded pose is on the fender (the bridge's surface check held), and steps are small
    mesh = surfaces.builtin("fender")
    surface = SurfaceDistance(mesh.vertices, mesh.faces)
    d = np.array([surface.distance(p, 0.1) for p in Pc])
    above = np.flatnonzero(np.abs(d - 0.05) < 1e-3)  # waiting 5 cm above the start
    assert len(above)
    on = np.flatnonzero(d <= 0.002)
    assert len(on) and (d[on[0]:] <= 0.002).all() and len(d) - on[0] >= 3000
    # one jump at most, while waiting: the simulated arm placed from its parked pose (5 cm off
    # the part) to 5 cm above the stream's first set-point (RobotBackend.prepare); every
    # commanded step after it at most max_speed / 1 kHz
    steps = np.linalg.norm(np.diff(Pc, axis=0), axis=1)
    big = np.flatnonzero(steps > 1.0 / 1000 * (1 + 1e-9))
    assert len(big) <= 1, steps[big]
    if len(big):
        assert big[0] < on[0] and abs(d[big[0]] - 0.05) < 1e-3 and abs(d[big[0] + 1] - 0.05) < 1e-3

    # the pictures
    for name in ("tracking.png", "tracking-3d.png"):
        data = (tmp_path / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000, name
        assert name in out

    # the server's recordings: one each, complete, valid; the stream holds what was received
    server = sorted((tmp_path / "server").glob("*.mcap"))
    assert [p.name.split("-", 1)[0] for p in server] == ["fit", "plan", "stream"], server
    for p in server:
        rec = read_recording(p)
        assert rec.complete and foxglove_errors(rec) == [], p
        assert str(p.relative_to(tmp_path)) in out
    _, P_srv, Q_srv = read_recording(server[2]).poses("/setpoints")
    csv = np.loadtxt(tmp_path / "service_stream.csv", delimiter=",", skiprows=1)
    assert len(csv) == len(P_srv) == 3001
    np.testing.assert_allclose(P_srv, csv[:, 2:5], rtol=0, atol=1e-8)  # the CSV has 9 digits
    np.testing.assert_allclose(Q_srv, csv[:, 5:9], rtol=0, atol=1e-8)
