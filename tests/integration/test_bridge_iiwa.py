"""The bridge's 1 kHz loop (threads, no network) driving the simulated iiwa14 on the fender: a stream
plays out to the end; an arm that reaches a joint limit stops the stream (outcome ``robot_fault``)
and the recording carries the arm."""

from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np
import pytest

from meshdmp import surfaces
from meshdmp.client.bridge import Bridge, BridgeConfig
from meshdmp.apps.bridge_cmd import make_robot, parse_part_pose
from meshdmp.client.robot import IIWA14_LIMITS, Iiwa14Robot
from meshdmp.experiment import face_centre_near, plane_skill, start_at_distance, tool_orientations
from meshdmp.protocol import setpoints
from meshdmp.protocol.recording import Recorder, read_recording
from meshdmp.client.robot import Pose, SimulatedImpedanceRobot
from meshdmp.protocol.recording_check import foxglove_errors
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
    rec = setpoints.setpoint_records(0, np.round(traj.t * 1e9).astype(np.int64), traj.positions, Q,
                              traj.normals, traj.velocities, last=True)
    return [setpoints.encode_chunk(rec[i:i + 10]) for i in range(0, len(rec), 10)]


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
    assert tr["violations"] == 0 and tr["tangential_rms"] < 2e-3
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
    assert abs(d - 0.05) < 2e-4 and ang < 1e-3  # prepare() put it 5 cm above the first set-point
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


def _cell(tmp_path, pose) -> "object":
    from meshdmp.cell import load_cell

    f = tmp_path / "cell.toml"
    f.write_text("[robot]\nmodel = \"iiwa14\"\n[tool]\nlength = 0.11\n[parts.fender]\npose = ["
                 + ", ".join(f"{v:.9g}" for v in pose) + "]\n")
    return load_cell(f)


def _run_checked(robot, chunks, fender, check, prebuffer):
    """The whole stream fed at once to a bridge with the cell ``check``; its report."""
    b = Bridge(None, "robot1", robot, config=BridgeConfig(max_lateness=30.0, prebuffer=prebuffer),
               mesh=fender)
    b.add_check(check)
    b.start()
    for c in chunks:
        b.feed_chunk(c)
    assert b.wait(120.0)
    return b.close()


def test_a_bridge_with_its_cell_checks_the_buffered_setpoints_before_the_arm_moves(fender,
                                                                                   tmp_path):
    """Defence in depth: the bridge's own cell file, the buffered set-points checked (reach as
    one joint path, limits, speeds, links) before the approach; in reach it plays."""
    from meshdmp.client.bridge.cell_check import CellCheck

    cell = _cell(tmp_path, [0.6, 0.0, 0.3, 0.0, 0.0, -math.pi / 2])
    placed = cell.part("fender")
    robot = Iiwa14Robot(fender, part_pose=Pose.of(placed.position, placed.orientation))
    check = CellCheck(cell, "fender", fender, "robot1")
    try:
        chunks = _stream(fender, robot, seconds=1.5, start_there=False)
        r = _run_checked(robot, chunks, fender, check, prebuffer=0.5)
    finally:
        robot.close()
    assert r.outcome == "completed", r.message
    (msg,) = [m for _, kind, m in r.events if kind == "preflight"]
    n = int(msg.split()[0])
    assert 400 <= n <= 1501  # the jitter buffer's worth, at least
    rep = check.report
    assert rep is not None and rep.spin == 0.0 and rep.position_margin.min() > math.radians(5)
    assert "joint margins" in check.summary()


def test_a_bridge_whose_cell_puts_the_part_out_of_reach_refuses_and_never_moves(fender, tmp_path):
    from meshdmp.client.bridge.cell_check import CellCheck

    robot = Iiwa14Robot(fender)  # the arm and the stream as above ...
    try:
        chunks = _stream(fender, robot, seconds=1.5, start_there=False)
        # ... but the bridge's own cell says the part is 1.3 m out
        cell = _cell(tmp_path, [1.3, 0.0, 0.3, 0.0, 0.0, -math.pi / 2])
        r = _run_checked(robot, chunks, fender, CellCheck(cell, "fender", fender, "robot1"),
                         prebuffer=0.3)
    finally:
        robot.close()
    assert r.outcome == "refused"
    assert "plan sample" in r.message and "reach" in r.message and "joint A" in r.message
    assert "did not move" in r.message
    assert r.played == 0 and r.max_step == 0.0 and r.stop_duration is None


def test_meshdmp_bridge_cell_and_units_say_what_is_wrong(capsys, tmp_path):
    from meshdmp.apps.cli import main

    assert main(["bridge", "robot1", "--units", "mm"]) == 1
    assert "--units is the unit of the --mesh file" in capsys.readouterr().err
    assert main(["bridge", "robot1", "--mesh", "fender", "--units", "mm"]) == 1
    assert "applies to a mesh file, not the built-in 'fender'" in capsys.readouterr().err
    two = tmp_path / "two.toml"
    two.write_text("[parts.door]\npose = [0.7, 0, 0.1, 0, 0, 0]\n"
                   "[parts.hood]\npose = [0.7, 0, 0.1, 0, 0, 0]\n")
    assert main(["bridge", "robot1", "--cell", str(two), "--mesh", "fender"]) == 1
    err = capsys.readouterr().err
    assert "no [parts.fender] for the mesh 'fender'" in err and "door, hood" in err
    one = tmp_path / "one.toml"
    one.write_text("[parts.fender]\npose = [0.6, 0, 0.3, 0, 0, -1.5708]\n")
    assert main(["bridge", "robot1", "--cell", str(one), "--mesh", "fender",
                 "--part-pose", "0.6,0,0.3"]) == 1
    assert "--part-pose and --cell both place the part" in capsys.readouterr().err
    assert main(["bridge", "robot1", "--cell", str(tmp_path / "nothere.toml"),
                 "--mesh", "fender"]) == 1
    assert "nothere.toml" in capsys.readouterr().err
