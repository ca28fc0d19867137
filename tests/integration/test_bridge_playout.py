"""Bridge play-out, watchdog, stop ramp and rejection, driven tick by tick (no network, no sleeping).

The :class:`Bridge` is built without a session; chunks are fed through its ingest
with simulated arrival times and the play-out is ticked at exact 1 ms steps, so
every number here is deterministic.
"""

from __future__ import annotations

import math

import msgspec
import numpy as np
import pytest

from meshdmp.client.bridge import Bridge, BridgeConfig
from meshdmp.protocol import setpoints
from meshdmp.client.robot import Pose, SimulatedImpedanceRobot

DT = 1e-3
DOWN = np.array([1.0, 0.0, 0.0, 0.0])  # tool z axis = -world z: into a surface z = 0


def circle(n, rate=1000.0, radius=0.05, freq=0.5, z=0.0):
    """Set-point records on a circle in the plane z = `z` (speed 2 pi r f = 0.157 m/s)."""
    t = np.arange(n) / rate
    w = 2 * math.pi * freq
    P = np.stack([radius * np.cos(w * t), radius * np.sin(w * t), np.full(n, z)], 1)
    V = np.stack([-radius * w * np.sin(w * t), radius * w * np.cos(w * t), np.zeros(n)], 1)
    return setpoints.setpoint_records(0, np.round(t * 1e9).astype(np.int64), P, np.tile(DOWN, (n, 1)),
                               np.tile([0, 0, 1.0], (n, 1)), V, last=True)


def drive(records, *, chunk=10, lead=0.0, stop_after=None, robot=None, config=None, mesh=None,
          events=(), max_ticks=20000, duplicate_chunks=(), drop_chunks=(), raw_chunks=None,
          pause=None, stalls=(), catch_up=3e-4):
    """Feed ``records`` as chunks arriving ``lead`` s before their play-out time; tick at 1 kHz.

    ``stalls=[(T0, T1), ...]``: the loop itself stalls (starved of CPU, the GIL held): the ticks
    due from T0 run only at T1, then back to back ``catch_up`` s apart until on time again;
    each tick gets its lateness as the 1 kHz loop passes it.

    ``pause=(T0, T1)``: chunks due between bridge times T0 and T1 arrive together at T1
    (a sender or network hiccup).
    ``stop_after``: no chunk whose first record is at or after this stream time is sent
    (a killed server). ``events``: (T, callable(bridge)) run at bridge time T.
    Returns (bridge, robot, commanded positions (k, 3), commanded quaternions (k, 4), times).
    """
    robot = robot or SimulatedImpedanceRobot()
    b = Bridge(None, "test", robot, config=config or BridgeConfig(), mesh=mesh)
    chunks = raw_chunks if raw_chunks is not None else [
        setpoints.encode_chunk(records[i:i + chunk]) for i in range(0, len(records), chunk)]
    firsts = [setpoints.CHUNK_HEADER.unpack_from(c, 0)[3] for c in chunks]
    t_first = [float(records["t_ns"][f]) / 1e9 for f in firsts]
    ci = 0
    P, Q, T_out = [], [], []
    pending = sorted(events, key=lambda e: e[0])
    wall = -math.inf  # when the loop ran the previous tick (bridge seconds)
    for k in range(max_ticks):
        T = k * DT
        wall = max(T, wall + catch_up, *(t1 for t0, t1 in stalls if t0 <= T + 1e-12 < t1))
        while ci < len(chunks) and t_first[ci] - lead <= T + 1e-12:
            if pause is not None and pause[0] <= T < pause[1]:
                break
            if stop_after is None or t_first[ci] < stop_after:
                if ci not in drop_chunks:
                    b.ingest.chunk(chunks[ci], T)
                    if ci in duplicate_chunks:
                        b.ingest.chunk(chunks[ci], T)
            ci += 1
        while pending and pending[0][0] <= T + 1e-12:
            pending.pop(0)[1](b)
        pose = b.playout.tick(T, wall - T)
        if pose is not None:
            robot.command(T, pose)
            P.append(pose.position)
            Q.append(pose.orientation)
            T_out.append(T)
        if b.playout.state == "done":
            break
    b._fill_report()
    return b, robot, np.array(P), np.array(Q), np.array(T_out)


def speeds(P):
    return np.linalg.norm(np.diff(P, axis=0), axis=1) / DT


def header(n, rate=1000.0, lead=0.0):
    return setpoints.StreamHeader(stream_id="test", rate_hz=rate, chunk_size=10, n_setpoints=n,
                           start_time_ns=0, mesh="plane", skill="s", lead_ns=int(lead * 1e9))


@pytest.mark.parametrize("lead", [0.0, 0.15])
def test_the_streams_lead_is_the_jitter_buffer(lead):
    # chunks sent `lead` ahead: the play-out starts max(prebuffer, lead) after the first one
    # arrives, so a 100 ms delivery pause mid-stream is absorbed by a 150 ms lead and is an
    # underrun with none (the prebuffer alone, 20 ms)
    rec = circle(1500)
    ev = [(0.0, lambda b: b.ingest.control(header(1500, lead=lead).encode(), 0.0))]
    b, robot, P, Q, T = drive(rec, lead=lead, events=ev, pause=(0.6, 0.7))
    cfg = b.config
    assert T[0] == pytest.approx(max(cfg.prebuffer, lead))
    if lead > 0.1 + cfg.prebuffer:
        assert b.report.outcome == "completed", b.report.message
        assert b.report.accepted == 1500 and b.report.gaps == 0
    else:
        assert b.report.outcome == "underrun"


@pytest.mark.parametrize("lead, with_header", [(0.0, True), (0.06, False)])
def test_full_stream_plays_every_setpoint_and_ends_at_rest_on_the_last_one(lead, with_header):
    # the planned stop needs the end T_stop/2 ahead: from the header, or from data sent ahead
    rec = circle(1500)
    ev = [(0.0, lambda b: b.ingest.control(header(1500).encode(), 0.0))] if with_header else []
    b, robot, P, Q, T = drive(rec, lead=lead, events=ev)
    r = b.report
    assert r.outcome == "completed", r.message
    assert r.accepted == 1500 and r.rejected_total == 0 and r.gaps == 0
    cfg = b.config
    # play-out starts after the prebuffer and plays the records at their own times
    k0 = int(round(cfg.prebuffer / DT))
    np.testing.assert_allclose(P[:1000], rec["position"][:1000], atol=1e-12)
    assert T[0] == pytest.approx(cfg.prebuffer)
    # planned stop: ends at rest within a few micrometres of the last set-point
    v = speeds(P)
    assert v[-5:].max() < 1e-9
    assert np.linalg.norm(P[-1] - rec["position"][-1]) < 2e-4
    assert r.max_step <= cfg.max_speed * DT + 1e-12
    assert k0 > 0 and r.tracking["n"] == len(P) == r.commanded or r.tracking["n"] == len(P)


def test_slower_stream_is_upsampled_by_interpolation():
    rec = circle(150, rate=100.0)  # 10 ms between set-points
    cfg = BridgeConfig(max_gap=0.02)
    b, _, P, _, _ = drive(rec, chunk=2, config=cfg, lead=0.03)
    assert b.report.outcome == "completed"
    v = speeds(P)
    assert len(P) > 1400  # ~1.5 s at 1 kHz
    assert v.max() < 0.16 and np.abs(np.diff(v[:1000])).max() < 0.01  # no 10 ms staircase


def test_killed_stream_underrun_is_noticed_at_once_and_the_stop_is_a_smooth_ramp():
    rec = circle(3000)
    cfg = BridgeConfig(stop_time=0.1, max_decel=2.0)
    b, robot, P, _, T = drive(rec, stop_after=1.0, config=cfg)
    r = b.report
    assert r.outcome == "underrun"
    assert r.detect_delay is not None and 0 <= r.detect_delay <= 0.002  # the tick it ran dry
    v = speeds(P)
    i0 = int(np.searchsorted(T, r.fault_at))
    v_stop = v[i0 - 2:]  # from the last playing step on
    assert v_stop[0] == pytest.approx(2 * math.pi * 0.05 * 0.5, rel=0.002)
    assert (np.diff(v_stop) <= 1e-9).all() and v_stop[-1] < 1e-9  # monotone to zero
    decel = -np.diff(v_stop) / DT
    assert decel.max() <= max(cfg.max_decel, v_stop[0] / cfg.stop_time) * 1.02
    v0 = v_stop[0]
    assert r.stop_distance == pytest.approx(v0 * r.stop_duration / 2, rel=0.03)
    assert r.max_step <= cfg.max_speed * DT
    # the robot was held after the ramp and the run ended
    assert b.playout.state == "done"
    assert np.linalg.norm(robot.state().commanded.position - P[-1]) == 0


def test_a_server_gone_after_the_whole_stream_is_in_is_no_fault():
    # the publisher ends a complete stream and leaves at once (its token goes 1 ms after the
    # end record): everything is buffered, so the play-out finishes on its last set-point
    rec = circle(1500)
    end = setpoints.StreamEnd(last_seq=1499, reason="completed").encode()
    tok = "meshdmp/v1/servers/s"
    b, _, P, _, T = drive(rec, lead=0.3, events=[
        (0.0, lambda b: b.ingest.liveliness(tok, True, 0.0)),
        (1.21, lambda b: b.ingest.control(end, 1.21)),
        (1.211, lambda b: b.ingest.liveliness(tok, False, 1.211))])
    r = b.report
    assert r.outcome == "completed", r.message
    assert np.linalg.norm(P[-1] - rec["position"][-1]) < 2e-4
    assert any(e[1] == "lost" for e in r.events)


def test_lost_liveliness_stops_along_the_buffered_path():
    rec = circle(3000)
    b, _, P, _, T = drive(rec, lead=0.3, stop_after=1.3,
                          events=[(1.0, lambda b: b.ingest.liveliness("meshdmp/v1/servers/s", True, 0.0)),
                                  (1.005, lambda b: b.ingest.liveliness("meshdmp/v1/servers/s", False, 1.005))])
    r = b.report
    assert r.outcome == "source_lost"
    assert r.fault_at == pytest.approx(1.005, abs=1.5e-3)
    assert r.detect_delay < 0  # acted before the buffer could run dry
    # every commanded point lies on the planned circle (the stop follows the path)
    radius = np.linalg.norm(P[:, :2], axis=1)
    assert np.abs(radius - 0.05).max() < 1e-5
    assert speeds(P)[-3:].max() < 1e-9


def test_unrelated_server_leaving_is_ignored_when_the_stream_names_its_server():
    rec = circle(600)
    header = setpoints.StreamHeader(stream_id="test", rate_hz=1000.0, chunk_size=10, n_setpoints=600,
                             start_time_ns=0, mesh="plane", skill="s", server="mine")
    live = "meshdmp/v1/servers/"
    b, _, _, _, _ = drive(rec, events=[
        (0.0, lambda b: b.ingest.control(header.encode(), 0.0)),
        (0.1, lambda b: b.ingest.liveliness(live + "mine", True, 0.1)),
        (0.1, lambda b: b.ingest.liveliness(live + "other", True, 0.1)),
        (0.2, lambda b: b.ingest.liveliness(live + "other", False, 0.2))])
    assert b.report.outcome == "completed"


def test_stall_is_noticed_before_a_long_buffer_runs_dry():
    rec = circle(3000)
    cfg = BridgeConfig(stall_timeout=0.25)
    b, _, _, _, _ = drive(rec, lead=0.6, stop_after=1.6, config=cfg)
    r = b.report
    assert r.outcome == "stall"
    assert r.detect_delay < -0.2


def test_bad_setpoints_are_rejected_counted_and_never_commanded(tmp_path):
    from meshdmp import surfaces

    mesh = surfaces.builtin("plane")
    rec = circle(1200).copy()
    bad = {100: "non_finite", 250: "jump", 400: "speed", 550: "bad_quaternion", 700: "off_surface",
           701: "off_surface"}
    rec["position"][100] = [np.nan, 0, 0]
    rec["position"][250] += [0.05, 0, 0]
    rec["position"][400] += [0.0, 0.010, 0.0]     # 10 mm in 1 ms: 10 m/s
    rec["orientation"][550] = [0.6, 0.0, 0.0, 0.6]
    rec["position"][700:702, 2] = 0.0035          # 3.5 mm off the plane
    rec["velocity"][700:702] = 0.0
    # limits loose enough that the off-surface steps pass the jump and speed checks
    cfg = BridgeConfig(max_jump=0.02, max_speed=5.0, surface_tolerance=0.002)
    b, robot, P, Q, _ = drive(rec, config=cfg, mesh=mesh)
    r = b.report
    expected = {}
    for reason in bad.values():
        expected[reason] = expected.get(reason, 0) + 1
    assert r.rejected == expected
    assert r.accepted == 1200 - len(bad)
    assert r.outcome == "completed"
    h = robot.history()
    cp = h["commanded_position"]
    assert np.isfinite(cp).all() and np.isfinite(h["commanded_orientation"]).all()
    assert np.abs(cp[:, 2]).max() < 1e-12                         # never off the surface
    assert np.abs(np.linalg.norm(cp[:, :2], axis=1) - 0.05).max() < 1e-3  # never the jump
    np.testing.assert_allclose(np.abs(h["commanded_orientation"] @ DOWN), 1.0, atol=1e-9)


def test_one_nan_record_does_not_take_its_chunk_down():
    rec = circle(400).copy()
    rec["position"][55] = [np.nan, np.nan, np.nan]
    with pytest.raises(Exception):
        setpoints.decode_chunk(setpoints.encode_chunk(rec[50:60]))  # the strict decoder refuses the chunk
    b, _, _, _, _ = drive(rec)
    assert b.report.rejected == {"non_finite": 1}
    assert b.report.accepted == 399 and b.report.bad_chunks == 0


def test_garbage_chunks_are_counted_and_ignored():
    rec = circle(300)
    good = [setpoints.encode_chunk(rec[i:i + 10]) for i in range(0, 300, 10)]
    raw = good[:5] + [good[5][:40]] + good[6:]  # a truncated chunk: its 10 set-points are lost
    b, _, _, _, _ = drive(rec, raw_chunks=[c for c in raw])
    r = b.report
    assert r.bad_chunks == 1
    assert r.gaps == 1 and r.missing == 10  # bridged: 10 ms < max_gap 20 ms
    assert r.outcome == "completed"


def test_duplicates_dropped_small_gap_bridged_long_gap_stops():
    rec = circle(1000)
    b, _, P, _, _ = drive(rec, duplicate_chunks={3, 4}, drop_chunks={20})
    r = b.report
    assert r.duplicates == 20 and r.gaps == 1 and r.missing == 10
    assert r.outcome == "completed"
    assert speeds(P).max() <= 0.158
    b, _, P, _, _ = drive(rec, drop_chunks={20, 21, 22}, lead=0.1)  # 30 ms > max_gap
    assert b.report.outcome == "underrun" and "gap" in b.report.message
    assert b.report.max_step <= BridgeConfig().max_speed * DT


def test_approach_from_the_robot_pose_and_refusal_when_too_far():
    rec = circle(1000)
    start = Pose.of(rec["position"][0] + [0.0, 0.0, 0.04], DOWN)
    cfg = BridgeConfig(approach_speed=0.05)
    robot = SimulatedImpedanceRobot(initial_pose=start)
    b, _, P, _, T = drive(rec, robot=robot, config=cfg, lead=2.0)
    r = b.report
    assert r.outcome == "completed"
    assert any(kind == "approach" for _, kind, _ in r.events)
    T_a = 1.875 * 0.04 / 0.05
    assert r.play_started_at == pytest.approx(T_a, abs=2e-3)
    v = speeds(P[: int(T_a / DT)])
    assert v.max() <= 0.05 * 1.001 and v[0] < 1e-3  # min-jerk: starts at rest, peak bounded
    far = SimulatedImpedanceRobot(initial_pose=Pose.of(rec["position"][0] + [0.5, 0, 0], DOWN))
    b, far, P, _, _ = drive(rec, robot=far)
    assert b.report.outcome == "refused" and "move the robot" in b.report.message
    np.testing.assert_allclose(P, np.tile(far.state().pose.position, (len(P), 1)), atol=1e-12)


def test_server_stop_and_no_stream():
    rec = circle(2000)
    end = setpoints.StreamEnd(last_seq=499, reason="stopped", message="stop request").encode()
    b, _, P, _, _ = drive(rec, lead=0.2, events=[(0.5, lambda b: b.ingest.control(end, 0.5))])
    assert b.report.outcome == "server_stopped"
    assert speeds(P)[-3:].max() < 1e-9
    b, _, P, _, _ = drive(rec[:0], raw_chunks=[], config=BridgeConfig(start_timeout=0.2))
    assert b.report.outcome == "no_stream" and len(P) == 0


def test_stop_past_the_last_setpoint_is_kept_short():
    # 0.5 m/s: the bounded-deceleration ramp would coast 6 cm off the path; it is cut to 1 cm
    rec = circle(3000, radius=0.1, freq=0.8)
    cfg = BridgeConfig(max_decel=2.0, max_extrapolation=0.01)
    b, _, P, _, _ = drive(rec, stop_after=1.0, config=cfg)
    r = b.report
    assert r.outcome == "underrun"
    assert any("shortened" in m for _, _, m in r.events)
    assert r.stop_distance == pytest.approx(0.01, rel=0.05)
    v = speeds(P)
    assert (np.diff(v[-60:]) <= 1e-9).all() and v[-1] < 1e-9
    assert r.max_step <= cfg.max_speed * DT


def test_stop_past_the_last_setpoint_walks_on_the_mesh():
    # the equator of a 10 cm sphere at 0.3 m/s, cut off at 1 s: the 0.3 s ramp runs 4.5 cm past
    # the last set-point; a straight line would leave the sphere by d^2 / 2R ~ 10 mm there
    from meshdmp.clearance import SurfaceDistance
    from meshdmp.surfaces import sphere

    mesh = sphere(subdivisions=4, radius=0.1)
    n, w = 3000, 3.0
    t = np.arange(n) * DT
    _, _, P, _ = mesh.project_many(np.stack([0.1 * np.cos(w * t), 0.1 * np.sin(w * t),
                                             np.zeros(n)], 1))
    V = np.stack([-0.3 * np.sin(w * t), 0.3 * np.cos(w * t), np.zeros(n)], 1)
    rec = setpoints.setpoint_records(0, np.round(t * 1e9).astype(np.int64), P, np.tile(DOWN, (n, 1)),
                              P / np.linalg.norm(P, axis=1, keepdims=True), V, last=True)
    cfg = BridgeConfig(stop_time=0.3, max_extrapolation=0.05)
    b, _, C, _, _ = drive(rec, stop_after=1.0, config=cfg, mesh=mesh)
    r = b.report
    assert r.outcome == "underrun" and r.rejected_total == 0
    surface = SurfaceDistance(mesh.vertices, mesh.faces)
    assert max(surface.distance(p, 1.0) for p in C) < 1e-6
    assert r.extrapolated > 250 and r.stop_distance > 0.04
    v = speeds(C)
    assert (np.diff(v[-r.extrapolated:]) <= 1e-6).all() and v[-1] < 1e-9
    assert r.max_step <= cfg.max_speed * DT


def test_rejections_change_no_stream_state_and_the_stream_resynchronises():
    # 0.8 m/s: 15 corrupt records in a row (15 ms, under max_gap) put the next good one 12 mm
    # from the last accepted, beyond max_jump 5 mm; it continues the accepted path, so it is
    # accepted. A plausible-looking record 150 seqs ahead (beyond seq_window) moves nothing.
    rec = circle(1500, radius=0.1, freq=0.8 / (2 * math.pi * 0.1)).copy()
    rec["position"][500:515, 0] = np.nan
    ahead = rec[450:451].copy()
    ahead["seq"] = 450 + 150
    cfg = BridgeConfig(seq_window=100)
    b, _, P, _, _ = drive(rec, config=cfg, events=[
        (0.3005, lambda b: b.ingest.chunk(setpoints.encode_chunk(ahead), 0.3005))])
    r = b.report
    assert r.outcome == "completed", (r.message, r.events)
    assert r.rejected == {"non_finite": 15, "seq_window": 1}
    assert r.duplicates == 0 and r.gap_ranges == [(500, 514)] and r.missing == 15
    assert r.accepted == 1500 - 15
    # on the circle; across the hole (499 -> 515) on its chord: sagitta 0.1 (1 - cos 0.064)
    dev = np.abs(np.linalg.norm(P[:1200, :2], axis=1) - 0.1)
    assert dev.max() == pytest.approx(0.1 * (1 - math.cos(0.064)), rel=0.01)
    assert r.max_step <= cfg.max_speed * DT + 1e-12


def test_seq_and_time_must_agree_with_the_header():
    rec = circle(600).copy()
    late = rec[200:201].copy()
    late["t_ns"] += 50_000_000   # seq 200 claiming 50 ms later: its time does not match its seq
    beyond = rec[599:600].copy()
    beyond["seq"] = 600           # the header says 600 set-points: seq 0 .. 599
    b, _, _, _, _ = drive(rec, events=[
        (0.0, lambda b: b.ingest.control(header(600).encode(), 0.0)),
        (0.195, lambda b: b.ingest.chunk(setpoints.encode_chunk(late), 0.195)),
        (0.3, lambda b: b.ingest.chunk(setpoints.encode_chunk(beyond), 0.3))])
    r = b.report
    assert r.rejected == {"time_order": 1, "seq_window": 1}
    assert r.outcome == "completed" and r.accepted == 600 and r.missing == 0


def test_control_messages_that_do_not_match_the_stream_are_refused():
    rec = circle(600)
    h = setpoints.StreamHeader(stream_id="test", rate_hz=1000.0, chunk_size=10, n_setpoints=600,
                        start_time_ns=0, mesh="plane", skill="s", server="mine")
    bad = [msgspec.structs.replace(h, stream_id="intruder"),               # another stream
           msgspec.structs.replace(h, server="other"),                      # another server
           msgspec.structs.replace(h, n_setpoints=3600),                    # a second header
           setpoints.StreamEnd(last_seq=100, reason="stopped", stream_id="test", server="other"),
           setpoints.StreamEnd(last_seq=100, reason="stopped"),                    # names no server
           setpoints.StreamEnd(last_seq=700, reason="completed", stream_id="test", server="mine"),
           setpoints.StreamEnd(last_seq=300, reason="completed", stream_id="test", server="mine")]
    ev = [(0.0, lambda b: b.ingest.control(h.encode(), 0.0)),
          (0.0, lambda b: b.ingest.control(h.encode(), 0.0))]  # the same header again: ignored
    ev += [(0.1 + 0.01 * i, lambda b, m=m: b.ingest.control(m.encode(), 0.1))
           for i, m in enumerate(bad)]
    b, _, _, _, _ = drive(rec, events=ev)
    r = b.report
    assert r.control_refused == len(bad), r.refusals
    assert r.outcome == "completed" and b.ingest.header == h and b.ingest.end is None
    assert [kind for _, kind, _ in r.events] == ["header", "stop"]


# -------------------------------------------------------------------- dwell (issue 18)
def test_a_stalled_loop_is_reported_as_dwell_and_a_delivery_pause_is_not():
    """The loop stalls 120 ms mid-stream (the ticks due from 0.600 s run at 0.720 s): the robot
    keeps the pose of the tick at 0.599 s while the deadlines 0.600 ... 0.719 pass, 120 ticks,
    one hold of 120 ms beyond its own period; then the loop catches up. A stall before the
    play-out starts is no dwell, and neither is a delivery pause that the buffer absorbs."""
    rec = circle(1500)
    ev = [(0.0, lambda b: b.ingest.control(header(1500, lead=0.15).encode(), 0.0))]
    b0, _, P0, _, _ = drive(rec, lead=0.15, events=ev, pause=(0.6, 0.7))
    assert b0.report.outcome == "completed" and b0.report.held_ticks == 0
    # more ticks played than set-points, and no dwell: the 0.1 s stop ramp plays the last 50 ms
    assert b0.report.played == 1500 + 50
    assert b0.report.dwell() == "no tick held mid-stream (no dwell)"
    b, _, P, _, _ = drive(rec, lead=0.15, events=ev, stalls=[(0.005, 0.1), (0.6, 0.72), (1.0, 1.03)])
    r = b.report
    assert r.outcome == "completed", r.message
    np.testing.assert_array_equal(P, P0)  # the same poses, only later
    assert r.play_started_at == pytest.approx(0.15)  # the first stall was before it: not counted
    assert (r.held_ticks, r.holds) == (120 + 30, 2)
    assert r.longest_hold == pytest.approx(0.120, abs=1e-9)
    assert r.longest_hold_at == pytest.approx(0.599, abs=1e-9)
    assert r.dwell() == ("150 ticks held mid-stream (the commanded pose still while the loop ran "
                         "late) in 2 hold(s), longest 120.0 ms at 0.449 s into the play-out")


def test_ticks_on_time_or_a_little_late_are_no_dwell():
    # lateness that grows by less than half a period per tick misses no deadline
    rec = circle(600)
    b, *_ = drive(rec, stalls=[(0.3 + 1e-3 * i, 0.3 + 1.4e-3 * i) for i in range(1, 50)])
    assert b.report.outcome == "completed" and b.report.held_ticks == 0
