"""The bridge on real zenoh (loopback, multicast off) against a publisher process that gets killed."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from meshdmp.client.bridge import Bridge, BridgeConfig
from meshdmp.limits import MotionLimits
from meshdmp.protocol.recording import Recorder, read_recording, salvage_leftovers
from meshdmp.client.robot import SimulatedImpedanceRobot
from meshdmp.protocol.recording_check import foxglove_errors

from _stream_helpers import Publisher, free_port as _free_port, session as _session

ROOT = Path(__file__).resolve().parents[2]


def _run(tmp_path, *, kill_after=None, mesh=None, config=None, connect=(), during=None, **opts):
    """Start publisher + bridge; optionally SIGKILL the publisher; return what happened.

    ``connect``: more endpoints for the bridge's session (an intruder's);
    ``during(phase, pub)`` is called with ``"before"`` (subscribed, stream not started) and
    ``"streaming"`` (0.3 s into the stream).
    """
    pub = Publisher(stream_id="s1", record=str(tmp_path / "server.mcap"), **opts)
    robot = SimulatedImpedanceRobot()
    recorder = Recorder(tmp_path / "bridge.mcap", mesh=mesh, salvage=False)
    kill_ns = None
    session = _session(*pub.endpoints, *connect)
    try:
        bridge = Bridge(session, "s1", robot, recorder, config=config or BridgeConfig(), mesh=mesh)
        bridge.start()
        if opts.get("server_id"):  # connected once the token is seen (history)
            deadline = time.monotonic() + 5
            while not bridge.ingest._alive and time.monotonic() < deadline:
                time.sleep(0.005)
            assert bridge.ingest._alive, "the bridge never saw the server's liveliness token"
        if during is not None:
            during("before", pub)
        pub.go()
        if during is not None:
            time.sleep(0.3)
            during("streaming", pub)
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
    assert rb.complete and foxglove_errors(rb) == []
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
    assert rs.complete and foxglove_errors(rs) == []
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
    assert foxglove_errors(rb) == []
    rejected = [m["message"] for _, m in rb.decoded("/log") if "rejected set-point" in m["message"]]
    assert len(rejected) == 3
    (_, mesh_msg), = rb.decoded("/mesh")
    assert len(mesh_msg["entities"][0]["triangles"][0]["indices"]) == 3 * len(mesh.faces)


def _kill_real_server_mid_stream(tmp_path, mesh_name, cfg, *, mesh=None, extra=(),
                                 after=0.5, amplitude=None):
    """``meshdmp serve`` on ``mesh_name`` -> fit the built-in figure-8 -> stream 5 s -> bridge
    -> simulated robot; SIGKILL the server (and its workers) ``after`` s into the play-out.

    Returns (report, robot, kill_ns, skill id, stream id); the bridge records to
    ``tmp_path / "bridge.mcap"``.
    """
    import os
    import signal as sig

    from meshdmp.server import process
    from meshdmp.client.client import Client, new_stream_id

    endpoint = f"tcp/127.0.0.1:{process.free_port()}"
    server_id = f"bridge-e2e-{os.getpid()}"
    with open(tmp_path / "server.log", "w") as log:
        proc = process.start_server_process(endpoint, tmp_path / "skills.sqlite", server_id,
                                            [mesh_name], extra=list(extra), log=log)
    try:
        with Client([endpoint], timeout=60.0) as c:
            process.wait_for_server(c, server_id, proc)
            skill = c.fit(mesh_name, name="figure-8", amplitude=amplitude)["skill"]["id"]
            robot = SimulatedImpedanceRobot()
            stream_id = new_stream_id()
            with Recorder(tmp_path / "bridge.mcap", salvage=False) as rec:
                bridge = Bridge(c.session, stream_id, robot, rec, config=cfg, mesh=mesh).start()
                # planned for this bridge's limits (the server refuses a plan over them)
                c.start_stream(mesh_name, skill, stream_id=stream_id, duration=5.0,
                               limits=MotionLimits.from_dict(cfg.to_dict(), ignore_unknown=True))
                deadline = time.monotonic() + 10
                while bridge.report.play_started_at is None and bridge.playout.state != "done" \
                        and time.monotonic() < deadline:
                    time.sleep(0.01)
                time.sleep(after)
                kill_ns = time.time_ns()
                os.killpg(proc.pid, sig.SIGKILL)  # the server and its planning workers
                proc.wait(10)
                assert bridge.wait(timeout=15)
                report = bridge.close()
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, sig.SIGKILL)
            proc.wait(10)
    return report, robot, kill_ns, skill, stream_id


def test_real_server_killed_mid_stream(tmp_path):
    """``meshdmp serve`` -> stream -> bridge -> simulated robot; SIGKILL the server mid-stream."""
    srv_dir = tmp_path / "srv"  # the server's own recordings
    # the built-in figure-8 on the 4 m plane runs at ~3.7 m/s: loosen the speed limit
    # (prebuffer 50 ms: a jitter underrun on a loaded 2-core machine is not what this tests)
    cfg = BridgeConfig(max_speed=6.0, prebuffer=0.05)
    report, robot, kill_ns, skill, stream_id = _kill_real_server_mid_stream(
        tmp_path, "plane", cfg, extra=["--record-dir", str(srv_dir)])
    assert report.outcome in ("source_lost", "underrun"), report.events
    assert report.detect_delay <= 0.05
    assert report.rejected_total == 0 and report.played > 400
    _assert_smooth(robot, cfg, report)
    rb = read_recording(tmp_path / "bridge.mcap")
    assert rb.complete and foxglove_errors(rb) == []
    # the server's recordings: the fit was finished before the kill; the stream's is a
    # leftover .part that salvages into a valid file holding what was sent up to within
    # 0.5 s of the kill, and nothing that was not sent yet (at most the 50 ms lead ahead)
    rf = read_recording(srv_dir / f"fit-{skill}.mcap")
    assert rf.complete and foxglove_errors(rf) == []
    (part,) = srv_dir.glob(f"stream-{stream_id}-*.mcap.part")
    (res,) = salvage_leftovers(srv_dir)
    assert res.part == part and not part.exists()
    rs = read_recording(res.output)
    assert rs.complete and foxglove_errors(rs) == []
    assert {"/mesh", "/plan", "/setpoints", "/log"} <= set(rs.topics())
    t_ns, P_srv, _ = rs.poses("/setpoints")
    assert -0.05e9 <= kill_ns - int(t_ns.max()) < 0.5e9, (kill_ns - int(t_ns.max())) / 1e9
    np.testing.assert_array_equal(np.diff(t_ns), 1_000_000)  # no hole from seq 0 on
    assert len(P_srv) >= 50, len(P_srv)  # the kill came >= 0.5 s into the stream
    assert np.abs(P_srv[:, 2]).max() == 0.0  # on the plane


ROGUE = {150: "nan", 300: "jump", 450: "future", 600: "past", 750: "other_stream"}


def test_rogue_records_on_the_live_stream_are_rejected_and_the_stream_completes_without_them(tmp_path):
    """A second participant publishes 5 corrupt records in the place of 5 of the stream's own
    (NaN, 1 m jump, seq 100,000 ahead, a past seq, another stream's record): each is refused
    without moving the bridge's sequence or jump reference, and the stream completes with
    exactly those 5 seqs missing."""
    cfg = BridgeConfig(prebuffer=0.2)  # a loaded 2-core machine: no underrun from jitter
    report, robot, _ = _run(tmp_path, n=1000, lead=0.05, server_id="pub-r", config=cfg,
                            rogue=[[s, k] for s, k in ROGUE.items()])
    assert report.outcome == "completed", (report.message, report.events)
    # the rogue's session is a second path: a rogue record delivered after the stream's next
    # records has a past seq and is refused as a duplicate instead of by its own check (either
    # way refused, no state moved); the past-seq record itself is always a duplicate
    expected = {"non_finite": 1, "jump": 2, "seq_window": 1}
    late = report.duplicates - 1
    assert late >= 0 and sum(report.rejected.values()) + late == 4, (report.rejected, late)
    assert all(0 < n <= expected[k] for k, n in report.rejected.items()), report.rejected
    assert report.accepted == 995 and report.received == 1000
    assert report.missing == 5 and report.gap_ranges == [(s, s) for s in sorted(ROGUE)]
    h = _assert_smooth(robot, cfg, report)
    P = h["commanded_position"]
    assert np.abs(np.linalg.norm(P[:, :2], axis=1) - 0.05).max() < 1e-4  # never the rogue's
    assert np.linalg.norm(P[-1] - [0.05 * math.cos(math.pi * 0.999), 0.05 * math.sin(math.pi * 0.999), 0]) < 2e-4
    rb = read_recording(tmp_path / "bridge.mcap")
    rejected = sorted(int(m["message"].split()[3].rstrip(":")) for _, m in rb.decoded("/log")
                      if m["message"].startswith("rejected set-point seq"))
    assert set(rejected) <= {150, 300, 750, 100_450} and len(rejected) == 4 - late


def test_control_messages_of_another_stream_or_server_are_refused_and_change_nothing(tmp_path):
    """An intruder's header (``stream_id: "intruder"``, 3600 set-points, its own server) before
    and during the stream, and an intruder's ``stopped`` end, on the bridge's control key:
    refused and counted; the bridge keeps the real header, keeps watching the real server's
    token (its kill is noticed by liveliness, ahead of the buffer running dry) and is not
    stopped by the forged end."""
    from meshdmp.protocol import keys
    from meshdmp.protocol import setpoints

    intruder_at = f"tcp/127.0.0.1:{_free_port()}"
    intruder = _session(listen=[intruder_at])
    ctl = intruder.declare_publisher(keys.control_key("s1"))
    forged = setpoints.StreamHeader(stream_id="intruder", rate_hz=1000.0, chunk_size=10,
                             n_setpoints=3600, start_time_ns=time.time_ns(), mesh="plane",
                             skill="x", lead_ns=0, server="intruder-srv").encode()
    forged_end = json.dumps({"version": 1, "type": "end", "last_seq": 100, "reason": "stopped",
                             "message": "forged", "stream_id": "intruder",
                             "server": "intruder-srv"}).encode()

    def during(phase, pub):
        deadline = time.monotonic() + 5
        while not ctl.matching_status.matching and time.monotonic() < deadline:
            time.sleep(0.005)
        ctl.put(forged)
        if phase == "streaming":
            ctl.put(forged_end)
        time.sleep(0.05)

    try:
        cfg = BridgeConfig(prebuffer=0.2)  # a loaded 2-core machine: no underrun from jitter
        report, robot, _ = _run(tmp_path, kill_after=0.5, n=2500, lead=0.05, server_id="pub-c",
                                config=cfg, connect=[intruder_at], during=during)
    finally:
        intruder.close()
    headers = [m for _, kind, m in report.events if kind == "header"]
    assert headers == ["stream s1: 2500 set-points at 1000 Hz on 'plane'"], headers
    assert not any(kind == "end" for _, kind, _ in report.events)
    assert report.outcome == "source_lost", (report.message, report.events)
    assert report.detect_delay < 0
    assert report.control_refused == 3, report.refusals
    assert all("intruder" in why for why in report.refusals), report.refusals
    assert report.rejected_total == 0 and report.missing == 0
    _assert_smooth(robot, cfg, report)
    rb = read_recording(tmp_path / "bridge.mcap")
    refused = [m["message"] for _, m in rb.decoded("/log")
               if m["message"].startswith("refused a control message")]
    assert len(refused) == 3


def test_stop_after_a_server_kill_stays_on_the_panel(tmp_path):
    """SIGKILL ``meshdmp serve`` mid-stream on the curved ``panel``: the stop ramp runs past the
    buffered set-points (a 0.4 s ramp covers 200 ms of stream time, the buffer holds < 120 ms),
    and there it walks on the mesh: every commanded pose of the bridge's recording is within
    the bridge's surface tolerance (a straight line left the part by 10 mm here)."""
    from meshdmp import surfaces
    from meshdmp.clearance import SurfaceDistance

    mesh = surfaces.builtin("panel")
    # max_extrapolation 5 cm: most of the ramp is past the path; the angular limits are raised
    # because the built-in figure-8's tool turns faster than the default 6 rad/s on the panel
    # (prebuffer 60 ms against jitter on a loaded machine; the 0.4 s ramp covers 200 ms)
    cfg = BridgeConfig(stop_time=0.4, max_extrapolation=0.05, max_angular_speed=40.0,
                       max_angle_jump=1.0, prebuffer=0.06)
    # the paper's size on the panel (0.1 m, ~0.47 m/s), not the service's gentler default
    report, robot, _, _, _ = _kill_real_server_mid_stream(tmp_path, "panel", cfg, mesh=mesh,
                                                          after=1.0, amplitude=0.1)
    assert report.outcome in ("source_lost", "underrun"), report.events
    assert report.detect_delay <= 0.05            # the ramp starts within 50 ms of the underrun
    assert report.rejected_total == 0 and report.played > 500
    _assert_smooth(robot, cfg, report)
    rb = read_recording(tmp_path / "bridge.mcap")
    assert rb.complete and foxglove_errors(rb) == []
    _, P, _ = rb.poses("/setpoints")
    np.testing.assert_array_equal(P, robot.history()["commanded_position"])
    surface = SurfaceDistance(mesh.vertices, mesh.faces)
    dist = np.array([surface.distance(p, 1.0) for p in P])
    assert dist.max() <= cfg.surface_tolerance, (dist.max(), int((dist > cfg.surface_tolerance).sum()))
    assert report.extrapolated > 20, report.extrapolated  # the ramp did leave the buffered path


@pytest.mark.parametrize("case", ["completed", "refused"])
def test_bridge_state_reaches_the_operator_and_a_refused_stream_is_reported_failed(tmp_path, case):
    """The bridge publishes its state (~25 Hz, the followed pose, its limits; a final one with
    the outcome and counts) on meshdmp/v1/stream/{id}/bridge; an operator's StreamReceiver on
    another session shows it. A bridge whose speed limit the whole stream exceeds (0.1 m/s,
    the circle runs at 0.157 m/s) rejects every set-point: the robot does not move, the bridge
    says ``rejected`` at once after the end, and the operator's report is a failure with the
    bridge's counts although every set-point was delivered."""
    import threading

    from meshdmp.client.client import StreamReceiver
    from meshdmp.protocol import keys

    got: dict = {}
    cfg = BridgeConfig(prebuffer=0.2,  # a loaded 2-core machine: no underrun from jitter
                       **({"max_speed": 0.1} if case == "refused" else {}))

    def during(phase, pub):
        if phase != "before":
            return
        # a zenoh client of the publisher: the publisher's node forwards the bridge's state
        import zenoh

        from meshdmp.protocol.zconfig import make_config

        got["session"] = s = zenoh.open(make_config(mode="client", connect=[pub.endpoint],
                                                    listen=[], multicast=False))
        states = []
        s.declare_subscriber(keys.bridge_state_key("s1"), lambda smp: states.append(
            (time.monotonic(), smp.payload.to_bytes())))
        got["states"] = states
        got["rx"] = rx = StreamReceiver(s, "s1")
        th = got["thread"] = threading.Thread(
            target=lambda: got.setdefault("report", rx.run(timeout=5.0)))
        th.start()
        time.sleep(0.2)

    try:
        report, robot, _ = _run(tmp_path, n=1500, lead=0.05, server_id="pub-s", config=cfg,
                                during=during, linger=1.5)
        got["thread"].join(10)
    finally:
        if "rx" in got:
            got["rx"].close()
        if "session" in got:
            got["session"].close()
    rx_report = got["report"]
    assert rx_report.setpoints == 1500 and rx_report.end.reason == "completed"
    b = rx_report.bridge
    assert b is not None and b.final and b.stream_id == "s1"
    assert (b.outcome, b.received, b.accepted, b.played) == (report.outcome, 1500,
                                                             report.accepted, report.played)
    assert b.limits["max_speed"] == cfg.max_speed and b.limits["max_angular_speed"] == 6.0
    from meshdmp.protocol import setpoints

    states = [(t, setpoints.decode_bridge_state(p)) for t, p in got["states"]]
    playing = [s for _, s in states if s.state == "play"]
    span = states[-1][0] - states[0][0]
    assert len(states) / span > 15, (len(states), span)  # a few tens of Hz
    if case == "completed":
        assert report.outcome == "completed" and rx_report.complete
        assert rx_report.failure is None and b.rejected == {}
        assert len(playing) > 20
        r = np.array([np.linalg.norm(s.position[:2]) for s in playing])
        assert np.abs(r - 0.05).max() < 0.005  # the followed pose, on the circle
        assert [s.played for s in playing] == sorted(s.played for s in playing)
    else:
        assert report.outcome == "rejected" and report.commanded == 0 and not playing
        assert b.rejected == {"speed": 1500} and b.accepted == 0 and b.played == 0
        assert not rx_report.complete
        assert "rejected" in rx_report.failure and "speed 1500" in rx_report.failure
        assert rx_report.summary()["failure"] == rx_report.failure
        assert report.ticks < 2500  # ended right after the stream, not at start_timeout
    rb = read_recording(tmp_path / "bridge.mcap")
    logged = [m["message"] for _, m in rb.decoded("/log") if m["name"] == "bridge-state"]
    final = setpoints.decode_bridge_state(logged[-1].split(" ", 2)[2])
    assert final.final and final.outcome == report.outcome and len(logged) >= 3


def test_server_refuses_a_stream_over_its_bridges_announced_limits_and_cli_reports_a_refusing_robot(tmp_path):
    """``meshdmp serve`` on the plane. (1) A bridge limited to 0.1 m/s waits for stream
    b-limits: the built-in figure-8 peaks at ~0.15 m/s (within the default limits), so the
    stream start is refused before the first set-point, naming the bridge's limit and the
    sample, and the bridge gets nothing. (2) A bridge with the wrong part loaded (the sphere)
    refuses the stream by the header's mesh hash before anything moves (it rejected every
    set-point as off its surface before the header carried the hash): ``meshdmp stream``
    reports the stream as failed with the bridge's outcome and exits 1. (3) ``meshdmp fit --demo figure8`` takes
    ``--amplitude`` and ``--period``."""
    import os
    import signal as sig

    import zenoh

    from meshdmp import surfaces
    from meshdmp.client.client import Client
    from meshdmp.protocol.zconfig import make_config
    from meshdmp.errors import RequestRefusedError
    from meshdmp.server import process

    endpoint = f"tcp/127.0.0.1:{process.free_port()}"
    with open(tmp_path / "server.log", "w") as log:
        proc = process.start_server_process(endpoint, tmp_path / "skills.sqlite", "lim-srv",
                                            ["plane"], log=log)
    bridge_session = None
    try:
        with Client([endpoint], timeout=60.0) as c:
            process.wait_for_server(c, "lim-srv", proc)
            # a zenoh client of the server, as `meshdmp bridge` is: the server forwards its state
            bridge_session = zenoh.open(make_config(mode="client", connect=[endpoint], listen=[],
                                                    multicast=False))
            skill = c.fit("plane")["skill"]["id"]
            bridge = Bridge(bridge_session, "b-limits", SimulatedImpedanceRobot(),
                            config=BridgeConfig(start_timeout=30.0, max_speed=0.1)).start()
            time.sleep(0.3)  # its state (with its limits) has reached the server
            with pytest.raises(RequestRefusedError) as err:
                c.start_stream("plane", skill, stream_id="b-limits", duration=2.0)
            text = str(err.value)
            assert "max_speed = 0.1 m/s" in text and "at sample" in text, text
            assert "b-limits" in text and "announced" in text
            time.sleep(0.3)
            bridge.request_stop()
            assert bridge.wait(5)
            first = bridge.close()
            assert first.received == 0 and first.outcome == "interrupted"

            bridge = Bridge(bridge_session, "b-wrong-part", SimulatedImpedanceRobot(),
                            mesh=surfaces.builtin("sphere")).start()
            time.sleep(0.3)
            cli = subprocess.run(
                [sys.executable, "-m", "meshdmp.apps.cli", "stream", "--connect", endpoint, "--mesh",
                 "plane", "--skill", skill, "--stream-id", "b-wrong-part", "--duration", "1"],
                capture_output=True, text=True, timeout=60, cwd=ROOT)
            assert bridge.wait(10)
            second = bridge.close()
            fit = subprocess.run(
                [sys.executable, "-m", "meshdmp.apps.cli", "fit", "--connect", endpoint, "--mesh",
                 "plane", "--demo", "figure8", "--amplitude", "0.05", "--period", "3"],
                capture_output=True, text=True, timeout=60, cwd=ROOT)
            sk = fit.stdout.split()[2]
            demo_rep = c.plan("plane", sk, duration=3.0)
    finally:
        if bridge_session is not None:
            bridge_session.close()
        if proc.poll() is None:
            os.killpg(proc.pid, sig.SIGKILL)
            proc.wait(10)
    from meshdmp.protocol.binary_parts import mesh_hash

    sphere, plane = surfaces.builtin("sphere"), surfaces.builtin("plane")
    assert second.outcome == "refused" and second.commanded == 0, second.message
    assert mesh_hash(sphere.vertices, sphere.faces) in second.message
    assert mesh_hash(plane.vertices, plane.faces) in second.message
    assert cli.returncode == 1, cli.stdout + cli.stderr
    assert "1001 of 1001 set-points" in cli.stdout  # delivered ...
    assert "FAILED: the robot's bridge ended 'refused'" in cli.stdout, cli.stdout
    assert fit.returncode == 0 and "period 3.000" in fit.stdout, fit.stdout + fit.stderr
    radius = np.linalg.norm(demo_rep.positions - demo_rep.positions.mean(axis=0), axis=1)
    assert radius.max() == pytest.approx(0.05, rel=0.05)  # the figure-8's half-width
