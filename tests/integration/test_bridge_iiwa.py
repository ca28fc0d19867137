"""The bridge's 1 kHz loop (threads, no network) driving the simulated iiwa14 on the fender: a stream
plays out to the end; an arm that reaches a joint limit stops the stream (outcome ``robot_fault``)
and the recording carries the arm."""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
import pytest

from meshdmp import surfaces
from meshdmp.client.bridge import Bridge, BridgeConfig
from meshdmp.apps.bridge_cmd import make_robot, parse_part_pose
from meshdmp.client.robot import IIWA14_LIMITS, Iiwa14Robot
from meshdmp.apps.paper import face_centre_near, plane_skill, start_at_distance, tool_orientations
from meshdmp.protocol import setpoints as sp
from meshdmp.protocol.recording import Recorder, read_recording
from meshdmp.client.robot import Pose, SimulatedImpedanceRobot
from meshdmp.apps.recording_check import foxglove_errors
from robot_checks import contact_force_within, margins_from_history


@pytest.fixture(scope="module")
def fender():
    return surfaces.builtin("fender")


def _stream(fender, robot, seconds=1.5, start_there=True):
    el = surfaces.FENDER_ELLIPSE
    skill, *_ = plane_skill("ellipse", alpha=10.0, period=el["period"], ratio=el["ratio"])
    g = face_centre_near(fender, [0.0, 0.0, 0.0])
    start = start_at_distance(fender, g, el["semi_major"], np.array([0.0, 1.0, 0.0]))
    traj = skill.rollout(fender, start=start, centre=g, duration=seconds, dt=0.001)
    Q = tool_orientations(fender, traj, robot)
    if start_there:
        robot.start_at(Pose(traj.positions[0], Q[0]))
    rec = sp.setpoint_records(0, np.round(traj.t * 1e9).astype(np.int64), traj.positions, Q,
                              traj.normals, traj.velocities, last=True)
    return [sp.encode_chunk(rec[i:i + 10]) for i in range(0, len(rec), 10)]


def _run(robot, chunks, fender, recorder=None, pace=0.0):
    cfg = BridgeConfig(max_lateness=30.0)
    b = Bridge(None, "test", robot, recorder, config=cfg, mesh=fender).start()
    try:
        for c in chunks:  # the whole stream sent ahead, or one chunk every `pace` s
            b.feed_chunk(c)
            time.sleep(pace)
        assert b.wait(120.0), "the bridge did not finish"
    finally:
        report = b.close()
    return report


def test_the_bridge_plays_a_stream_to_the_arm_and_records_it(fender, tmp_path):
    robot = Iiwa14Robot(fender)
    try:
        chunks = _stream(fender, robot)
        with Recorder(tmp_path / "bridge.mcap", mesh=fender, salvage=False) as rec:
            r = _run(robot, chunks, fender, rec)
    finally:
        robot.close()
    assert r.outcome == "completed", r.message
    assert r.accepted == 1501 and r.rejected_total == 0
    tr = r.tracking
    assert tr["violations"] == 0 and tr["position_rms"] < 2e-3
    # the 20 ms mean force in 10 N +- 30 % over the contact time; the margins are the run's
    h = robot.history()
    assert contact_force_within(h) >= 0.95
    speed, torque = margins_from_history(h, robot.limits)
    assert tr["speed_margin"] == pytest.approx(speed, abs=1e-9)
    assert tr["torque_margin"] == pytest.approx(torque, abs=1e-9)
    rb = read_recording(tmp_path / "bridge.mcap")
    assert foxglove_errors(rb) == []
    assert rb.topics()["/robot/joint_states"].count >= 1500 // 20


def test_from_its_home_above_the_part_the_arm_approaches_then_presses_and_plays(fender):
    """What ``meshdmp bridge --robot iiwa14`` does: the arm starts 5 cm above the part's centre
    with the planner's tool frame, the bridge's approach brings it to the first set-point."""
    robot = Iiwa14Robot(fender)
    try:
        home = robot.state().pose.position.copy()
        chunks = _stream(fender, robot, seconds=1.0, start_there=False)
        r = _run(robot, chunks, fender, pace=0.01)  # 100 chunks/s, as the server sends them
    finally:
        robot.close()
    assert r.outcome == "completed", r.message
    (T, _, msg), = [e for e in r.events if e[1] == "approach"]
    d, ang = (float(x) for x in msg.split("moving ")[1].split(" rad")[0].split(" m / "))
    assert 0.05 < d < 0.1 and ang < 0.3  # hardly a turn: the home tool frame is the planner's
    assert home[2] > 0.04 and r.played >= 900
    tr = r.tracking
    assert tr["violations"] == 0
    # pressing after the approach: 10 N +- 30 % over the contact time
    h = robot.history()
    assert contact_force_within(h) >= 0.95
    speed, torque = margins_from_history(h, robot.limits)
    assert tr["speed_margin"] == pytest.approx(speed, abs=1e-9)
    assert tr["torque_margin"] == pytest.approx(torque, abs=1e-9)


def test_a_joint_limit_stops_the_stream_with_outcome_robot_fault(fender):
    slow = replace(IIWA14_LIMITS, speed=IIWA14_LIMITS.speed * 0.1)
    robot = Iiwa14Robot(fender, limits=slow)
    try:
        chunks = _stream(fender, robot)
        r = _run(robot, chunks, fender)
    finally:
        robot.close()
    assert r.outcome == "robot_fault"
    assert r.message.startswith("joint limit: A") and "speed" in r.message
    assert r.played < 1500 and r.stop_duration is not None
    assert r.tracking["violations"] >= 1
    assert any(kind == "fault" and "robot_fault" in msg for _, kind, msg in r.events)


def test_bridge_cli_robot_choices_and_part_pose():
    p = parse_part_pose("0.7,0.1,0.2,0,0,90")
    np.testing.assert_allclose(p.position, [0.7, 0.1, 0.2])
    np.testing.assert_allclose(p.orientation, [0, 0, np.sqrt(0.5), np.sqrt(0.5)], atol=1e-12)
    np.testing.assert_allclose(parse_part_pose("1,2,3").orientation, [0, 0, 0, 1.0])
    for bad in ("1,2", "a,b,c", "1,2,3,4"):
        with pytest.raises(ValueError, match="--part-pose wants"):
            parse_part_pose(bad)
    assert isinstance(make_robot("point-mass"), SimulatedImpedanceRobot)
    with pytest.raises(ValueError, match="unknown robot"):
        make_robot("ur5")


def test_meshdmp_bridge_robot_iiwa14_needs_its_workpiece(capsys):
    from meshdmp.apps.cli import main

    assert main(["bridge", "robot1", "--robot", "iiwa14"]) == 1
    assert "--robot iiwa14 needs --mesh" in capsys.readouterr().err
    assert main(["bridge", "robot1", "--robot", "iiwa14", "--mesh", "fender",
                 "--part-pose", "3,0,0.3"]) == 1  # 3 m away: out of reach, said before anything runs
    assert "out of the arm's reach" in capsys.readouterr().err
