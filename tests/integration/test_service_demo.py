"""`meshdmp demo --robot point-mass` (apps.demo.main) end to end on a short stream."""

from __future__ import annotations

import argparse

from meshdmp.apps import demo


def test_demo_runs_and_reports(tmp_path, capsys):
    code = demo.main(argparse.Namespace(duration=2.0, out=str(tmp_path), robot="point-mass"))
    out = capsys.readouterr().out
    assert code == 0, out + (tmp_path / "demo_server.log").read_text()
    assert "2001 of 2001 set-points" in out and "gaps 0" in out and "end: completed" in out
    assert "send lateness" in out and "reproduction RMSE" in out
    assert (tmp_path / "service_stream.csv").read_text().count("\n") == 2002
    assert "server stopped (exit code 0)" in out
    # the free mass: no arm, no joint limits, the same default bridge limits
    assert "bridge limits (the defaults)" in out and "iiwa14 (pybullet" not in out
    assert "joint limits" not in out and "the plan is within reach" not in out
    assert "tracking error (simulated impedance robot" in out
