"""The bridge on real zenoh (loopback, multicast off) against a publisher process that gets killed."""

from __future__ import annotations

import json
import math
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from meshdmp.client.bridge import Bridge, BridgeConfig
from meshdmp.recording import Recorder, read_recording, salvage_leftovers
from meshdmp.robot import SimulatedImpedanceRobot

PUBLISHER = Path(__file__).with_name("_stream_publisher.py")
ROOT = Path(__file__).resolve().parents[2]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Publisher:
    """The stand-in server process (see _stream_publisher.py)."""

    def __init__(self, **opts):
        self.endpoint = f"tcp/127.0.0.1:{_free_port()}"
        opts["listen"] = self.endpoint
        self.proc = subprocess.Popen([sys.executable, str(PUBLISHER), json.dumps(opts)],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                                     cwd=ROOT)
        line = self.proc.stdout.readline().strip()
        assert line == "ready", f"publisher did not start: {line!r}"

    def go(self) -> None:
        self.proc.stdin.write("go\n")
        self.proc.stdin.flush()
        assert self.proc.stdout.readline().strip() == "streaming"

    def kill(self) -> int:
        kill_ns = time.time_ns()
        self.proc.send_signal(signal.SIGKILL)
        self.proc.wait(timeout=10)
        return kill_ns

    def close(self) -> None:
        if self.proc.poll() is None:
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        for f in (self.proc.stdin, self.proc.stdout):
            f.close()


def _session(endpoint):
    import zenoh

    from meshdmp.client.zconfig import make_config

    return zenoh.open(make_config(mode="peer", connect=[endpoint], listen=[], multicast=False,
                                  extra={"transport/link/tx/lease": 1000}))


def _run(tmp_path, *, kill_after=None, mesh=None, config=None, **opts):
    """Start publisher + bridge; optionally SIGKILL the publisher; return what happened."""
    pub = Publisher(stream_id="s1", record=str(tmp_path / "server.mcap"), **opts)
    robot = SimulatedImpedanceRobot()
    recorder = Recorder(tmp_path / "bridge.mcap", mesh=mesh, salvage=False)
    kill_ns = None
    session = _session(pub.endpoint)
    try:
        bridge = Bridge(session, "s1", robot, recorder, config=config or BridgeConfig(), mesh=mesh)
        bridge.start()
        if opts.get("server_id"):  # connected once the token is seen (history)
            deadline = time.monotonic() + 5
            while not bridge.ingest._alive and time.monotonic() < deadline:
                time.sleep(0.005)
            assert bridge.ingest._alive, "the bridge never saw the server's liveliness token"
        pub.go()
        if kill_after is not None:
            time.sleep(kill_after)
            kill_ns = pub.kill()
        assert bridge.wait(timeout=15), "the bridge did not finish"
        report = bridge.close()
    finally:
        session.close()
        pub.close()
    recorder.close()
    return report, robot, kill_ns


def _assert_smooth(robot, config, report):
    h = robot.history()
    P = h["commanded_position"]
    assert np.isfinite(P).all()
    steps = np.linalg.norm(np.diff(P, axis=0), axis=1)
    assert steps.max() <= config.max_speed / config.rate_hz * (1 + 1e-9)
    assert report.max_step == pytest.approx(steps.max())
    assert steps[-3:].max() < 1e-9  # at rest at the end
    return h


@pytest.mark.parametrize("liveliness", [True, False], ids=["liveliness", "no-token"])
def test_killed_server_is_noticed_the_bridge_stops_smoothly_and_recordings_survive(tmp_path, liveliness):
    cfg = BridgeConfig()
    report, robot, kill_ns = _run(tmp_path, kill_after=0.8, n=2500, lead=0.05,
                                  server_id="pub-1" if liveliness else "", config=cfg)
    assert report.outcome == ("source_lost" if liveliness else "underrun"), report.events
    # noticed within 50 ms of the buffer running dry (before it, with liveliness)
    assert report.detect_delay is not None and report.detect_delay <= 0.05
    if liveliness:
        assert report.detect_delay < 0
    h = _assert_smooth(robot, cfg, report)
    # the stop ramp: bounded deceleration, distance v0 T / 2
    v = np.linalg.norm(np.diff(h["commanded_position"], axis=0), axis=1) * cfg.rate_hz
    i0 = int(np.searchsorted(h["t"], report.stop_started_at)) - 1
    v_stop = v[i0:]
    assert (np.diff(v_stop) <= 1e-6).all()
    assert (-np.diff(v_stop) * cfg.rate_hz).max() <= max(cfg.max_decel, v_stop[0] / cfg.stop_time) * 1.05
    # the bridge's recording is complete, valid, and equals what was commanded
    rb = read_recording(tmp_path / "bridge.mcap")
    assert rb.complete and rb.validate() == []
    _, P_rec, Q_rec = rb.poses("/setpoints")
    np.testing.assert_array_equal(P_rec, h["commanded_position"])
    np.testing.assert_array_equal(Q_rec, h["commanded_orientation"])
    _, F_rec, _ = rb.poses("/robot/pose")
    assert len(F_rec) == len(P_rec)
    logs = [m["message"] for _, m in rb.decoded("/log")]
    assert any(report.outcome in m for m in logs)
    # the killed server's recording: salvaged, readable up to within 0.5 s of the kill
    assert (tmp_path / "server.mcap.part").exists()
    (res,) = salvage_leftovers(tmp_path)
    rs = read_recording(res.output)
    assert rs.complete and rs.validate() == []
    t_ns, P_srv, _ = rs.poses("/setpoints")
    assert kill_ns - int(t_ns.max()) < 0.5e9
    assert np.isfinite(P_srv).all() and len(P_srv) > 300


def test_bad_setpoints_over_the_wire_are_rejected_and_never_reach_the_robot(tmp_path):
    from meshdmp import surfaces

    mesh = surfaces.builtin("plane")
    inject = [[150, "position", [float("nan"), 0.0, 0.0]],
              [300, "position", [0.1, 0.0, 0.0]],      # a 5 cm jump
              [450, "position", [0.05 * math.cos(math.pi * 0.45), 0.05 * math.sin(math.pi * 0.45),
                                 0.0035]]]             # 3.5 mm off the plane
    cfg = BridgeConfig(max_speed=5.0, max_jump=0.02)   # so that 450 fails only the surface check
    report, robot, _ = _run(tmp_path, n=800, lead=0.05, server_id="pub-2", inject=inject,
                            mesh=mesh, config=cfg)
    assert report.outcome == "completed", report.events
    assert report.rejected == {"non_finite": 1, "jump": 1, "off_surface": 1}
    assert report.accepted == 797 and report.received == 800
    h = _assert_smooth(robot, cfg, report)
    P = h["commanded_position"]
    assert np.abs(P[:, 2]).max() == 0.0
    assert np.abs(np.linalg.norm(P[:, :2], axis=1) - 0.05).max() < 1e-4
    rb = read_recording(tmp_path / "bridge.mcap")
    assert rb.validate() == []
    rejected = [m["message"] for _, m in rb.decoded("/log") if "rejected set-point" in m["message"]]
    assert len(rejected) == 3
    (_, mesh_msg), = rb.decoded("/mesh")
    assert len(mesh_msg["entities"][0]["triangles"][0]["indices"]) == 3 * len(mesh.faces)


def test_real_server_killed_mid_stream(tmp_path):
    """``meshdmp serve`` -> stream -> bridge -> simulated robot; SIGKILL the server mid-stream."""
    import os
    import signal as sig

    demo = pytest.importorskip("meshdmp.server.demo")
    from meshdmp.client.client import Client, new_stream_id

    endpoint = f"tcp/127.0.0.1:{demo.free_port()}"
    server_id = f"bridge-e2e-{os.getpid()}"
    srv_dir = tmp_path / "srv"  # the server's own recordings
    with open(tmp_path / "server.log", "w") as log:
        proc = demo.start_server_process(endpoint, tmp_path / "skills.sqlite", server_id, ["plane"],
                                         extra=["--record-dir", str(srv_dir)], log=log)
    try:
        with Client([endpoint], timeout=60.0) as c:
            demo.wait_for_server(c, server_id, proc)
            skill = c.fit("plane", name="figure-8")["skill"]["id"]
            # the built-in figure-8 on the 4 m plane runs at ~3.7 m/s: loosen the speed limit
            cfg = BridgeConfig(max_speed=6.0)
            robot = SimulatedImpedanceRobot()
            stream_id = new_stream_id()
            with Recorder(tmp_path / "bridge.mcap", salvage=False) as rec:
                bridge = Bridge(c.session, stream_id, robot, rec, config=cfg).start()
                c.start_stream("plane", skill, stream_id=stream_id, duration=5.0)
                deadline = time.monotonic() + 10
                while bridge.report.play_started_at is None and bridge.playout.state != "done" \
                        and time.monotonic() < deadline:
                    time.sleep(0.01)
                time.sleep(0.5)
                kill_ns = time.time_ns()
                os.killpg(proc.pid, sig.SIGKILL)  # the server and its planning workers
                proc.wait(10)
                assert bridge.wait(timeout=15)
                report = bridge.close()
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, sig.SIGKILL)
            proc.wait(10)
    assert report.outcome in ("source_lost", "underrun"), report.events
    assert report.detect_delay <= 0.05
    assert report.rejected_total == 0 and report.played > 400
    _assert_smooth(robot, cfg, report)
    rb = read_recording(tmp_path / "bridge.mcap")
    assert rb.complete and rb.validate() == []
    # the server's recordings: the fit was finished before the kill; the stream's is a
    # leftover .part that salvages into a valid file holding what was sent up to within
    # 0.5 s of the kill, and nothing that was not sent yet (at most the 50 ms lead ahead)
    rf = read_recording(srv_dir / f"fit-{skill}.mcap")
    assert rf.complete and rf.validate() == []
    (part,) = srv_dir.glob(f"stream-{stream_id}-*.mcap.part")
    (res,) = salvage_leftovers(srv_dir)
    assert res.part == part and not part.exists()
    rs = read_recording(res.output)
    assert rs.complete and rs.validate() == []
    assert {"/mesh", "/plan", "/setpoints", "/log"} <= set(rs.topics())
    t_ns, P_srv, _ = rs.poses("/setpoints")
    assert -0.05e9 <= kill_ns - int(t_ns.max()) < 0.5e9, (kill_ns - int(t_ns.max())) / 1e9
    np.testing.assert_array_equal(np.diff(t_ns), 1_000_000)  # no hole from seq 0 on
    assert len(P_srv) >= 50, len(P_srv)  # the kill came >= 0.5 s into the stream
    assert np.abs(P_srv[:, 2]).max() == 0.0  # on the plane
