"""The main job (`meshdmp demo`) end to end on a 3 s stream: server -> fit -> plan -> stream ->
bridge -> simulated impedance robot, with its recordings and pictures checked."""

from __future__ import annotations

import argparse
import re

import numpy as np

from meshdmp import surfaces
from meshdmp.clearance import SurfaceDistance
from meshdmp.orientation import quaternion_angle
from meshdmp.recording import read_recording
from meshdmp.server import demo


def test_the_main_job_drives_the_simulated_robot_and_leaves_recordings_and_pictures(
        tmp_path, capsys):
    code = demo.main(argparse.Namespace(duration=3.0, out=str(tmp_path)))
    out = capsys.readouterr().out
    assert code == 0, out + (tmp_path / "demo_server.log").read_text()
    # the summary
    assert "3001 of 3001 set-points" in out and "gaps 0, out of order 0; end: completed" in out
    assert "bridge: 3001 set-points received, 3001 accepted, 0 rejected, played out" in out
    assert "watchdog: completed" in out
    m = re.search(r"position RMS ([\d.]+) mm, max ([\d.]+) mm; orientation RMS ([\d.]+) deg, "
                  r"max ([\d.]+) deg", out)
    assert m, out
    rms_mm, max_mm, rms_deg, max_deg = map(float, m.groups())
    assert 0 < rms_mm <= max_mm and 0 < rms_deg <= max_deg
    assert "server stopped (exit code 0)" in out

    # the bridge's recording: complete, valid, commanded and followed at the same ticks
    rb = read_recording(tmp_path / "bridge.mcap")
    assert rb.complete and rb.validate() == []
    assert set(rb.topics()) == {"/mesh", "/setpoints", "/robot/pose", "/log"}
    tc, Pc, Qc = rb.poses("/setpoints")
    tf, Pf, Qf = rb.poses("/robot/pose")
    np.testing.assert_array_equal(tc, tf)
    assert len(tc) >= 3001
    # the tracking error printed is the one recorded (commanded vs followed)
    e = np.linalg.norm(Pc - Pf, axis=1)
    assert abs(np.sqrt(np.mean(e ** 2)) * 1e3 - rms_mm) < 0.006
    assert abs(e.max() * 1e3 - max_mm) < 0.006
    assert abs(np.degrees(quaternion_angle(Qc, Qf).max()) - max_deg) < 0.006
    # every commanded pose is on the panel (the bridge's surface check held), and steps are small
    mesh = surfaces.builtin("panel")
    surface = SurfaceDistance(mesh.vertices, mesh.faces)
    assert max(surface.distance(p, 0.01) for p in Pc[::10]) <= 0.002
    assert np.linalg.norm(np.diff(Pc, axis=0), axis=1).max() <= 1.0 / 1000 * (1 + 1e-9)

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
        assert rec.complete and rec.validate() == [], p
        assert str(p.relative_to(tmp_path)) in out
    _, P_srv, Q_srv = read_recording(server[2]).poses("/setpoints")
    csv = np.loadtxt(tmp_path / "service_stream.csv", delimiter=",", skiprows=1)
    assert len(csv) == len(P_srv) == 3001
    np.testing.assert_allclose(P_srv, csv[:, 2:5], rtol=0, atol=1e-8)  # the CSV has 9 digits
    np.testing.assert_allclose(Q_srv, csv[:, 5:9], rtol=0, atol=1e-8)
