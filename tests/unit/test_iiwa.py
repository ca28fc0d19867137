"""The simulated KUKA LBR iiwa 14 (client/robot/iiwa.py and its parts): model facts, the impedance
kernel, tracking in free space and on the fender, the limit monitor's smooth stop, the reach check,
the recording.

Short runs (1-3 s of simulated time); the 15 s / 65 s fender runs are in
tests/benchmarks/bench_iiwa.py and ``meshdmp paper --only iiwa_fender``.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from meshdmp import surfaces
from meshdmp.client.robot import (IIWA14_LIMITS, Iiwa14Robot, UnreachableError, default_part_pose,
                                  follow_plan)
from meshdmp.client.robot.iiwa_tracking import moving_mean
from meshdmp.client.robot.impedance import impedance_torque
from meshdmp.rotations import quat_to_matrix_many
from meshdmp.experiment import face_centre_near, plane_skill, start_at_distance, tool_orientations
from meshdmp.protocol.recording import Recorder, read_recording
from meshdmp.client.robot import Pose
from meshdmp.protocol.recording_check import foxglove_errors
from robot_checks import contact_force_within, margins_from_history, position_errors_from_history


@pytest.fixture(scope="module")
def fender():
    return surfaces.builtin("fender")


@pytest.fixture(scope="module")
def ellipse_plan(fender):
    """3 s of the fender ellipse (learned on the plane) across the crest, 1 kHz."""
    el = surfaces.FENDER_ELLIPSE
    skill, *_ = plane_skill("ellipse", alpha=10.0, period=el["period"], ratio=el["ratio"])
    g = face_centre_near(fender, [0.0, 0.0, 0.0])
    start = start_at_distance(fender, g, el["semi_major"], np.array([0.0, 1.0, 0.0]))
    return skill.rollout(fender, start=start, centre=g, duration=3.0, dt=0.001)


def test_the_model_has_the_urdf_position_limits_and_a_tool_with_a_tip(fender):
    robot = Iiwa14Robot(fender)
    try:
        pb = robot._pb
        info = [pb.getJointInfo(robot._body, j, physicsClientId=robot._cid) for j in range(7)]
        np.testing.assert_allclose([i[8] for i in info], IIWA14_LIMITS.lower, atol=1e-6)
        np.testing.assert_allclose([i[9] for i in info], IIWA14_LIMITS.upper, atol=1e-6)
        # the URDF says 300 Nm / 10 rad/s everywhere; the monitor uses KUKA's values
        assert {i[10] for i in info} == {300.0} and {i[11] for i in info} == {10.0}
        np.testing.assert_allclose(IIWA14_LIMITS.torque, [320, 320, 176, 176, 110, 40, 40])
        np.testing.assert_allclose(np.degrees(IIWA14_LIMITS.speed), [85, 85, 100, 75, 130, 135, 135])
        # the TCP is the tip sphere's front point: flange (z = 0.045 in link 7) + 0.1 + 0.01 m
        ls = pb.getLinkState(robot._body, 6, computeForwardKinematics=1, physicsClientId=robot._cid)
        R7 = quat_to_matrix_many(np.asarray(ls[1]))
        com7 = pb.getDynamicsInfo(robot._body, 6, physicsClientId=robot._cid)[3]
        frame7 = np.asarray(ls[0]) - R7 @ np.asarray(com7)
        x, R = robot._arm.tcp()
        np.testing.assert_allclose(x, frame7 + R7 @ [0.0, 0.0, 0.045 + 0.11], atol=1e-9)
        # the part sits in front of the robot, its top 0.3 m up; at home the tool waits 5 cm
        # off a face of the part (not its frame origin), pointing into it, its x axis in the
        # plane of the part's x and the tool axis (the planner's first tool frame on an upward part)
        top = max((robot.part_pose.matrix() @ np.r_[v, 1.0])[2] for v in fender.vertices)
        assert abs(top - 0.3) < 1e-9
        home = robot.state().pose  # mesh frame
        Rh = quat_to_matrix_many(home.orientation)
        face, _, _, dist = fender.project_many(home.position)
        assert abs(dist[0] - 0.05) < 2e-5  # the inverse kinematics stops within 1e-5 m
        np.testing.assert_allclose(Rh[:, 2], -fender.face_normals[face[0]], atol=1e-3)
        assert abs(Rh[:, 1] @ [1.0, 0.0, 0.0]) < 1e-3 and Rh[0, 0] > 0.99
        margin = np.minimum(robot.q_home - IIWA14_LIMITS.lower, IIWA14_LIMITS.upper - robot.q_home)
        assert margin.min() > math.radians(30)
    finally:
        robot.close()


def test_impedance_kernel_follows_the_law_as_defined():
    """Each term of the law against its definition, written here with numpy/scipy:
    ``F = K_w e + D (v_d - J qd) + Lam (a_d - Jdot qd)`` with ``Lam = (J M^-1 J^T)^-1``,
    ``D = Lam^1/2 K_w^1/2 + K_w^1/2 Lam^1/2``, and the posture torque in the dynamically
    consistent nullspace: ``tau - J^T F - n = N^T tau0`` with ``N^T = I - J^T Lam J M^-1``,
    so that ``J M^-1 N^T tau0 = 0`` (it accelerates no task coordinate)."""
    from scipy.linalg import sqrtm

    from meshdmp.rotations import matrix_to_rotvec

    rng = np.random.default_rng(2235)
    A = rng.normal(size=(7, 7))
    M = A @ A.T + 7 * np.eye(7)
    J, Jp = rng.normal(size=(6, 7)), rng.normal(size=(6, 7))
    R = quat_to_matrix_many(rng.normal(size=4))
    Rd = quat_to_matrix_many(rng.normal(size=4))
    n, q, qd, x, xd = (rng.normal(size=k) for k in (7, 7, 7, 3, 3))
    vd, ad, q0 = rng.normal(size=6), rng.normal(size=6), rng.normal(size=7)
    K, k0, dt = np.array([2500.0, 2500, 1200, 180, 180, 180]), 10.0, 0.001
    args = (J, Jp, M, n, q, qd, x, R, xd, Rd, vd, ad, K, k0, q0, dt)
    tau, F = impedance_torque(*args, True)
    tau_nf, F_nf = impedance_torque(*args, False)
    Minv = np.linalg.inv(M)
    Lam = np.linalg.inv(J @ Minv @ J.T)
    B = np.zeros((6, 6))
    B[:3, :3] = B[3:, 3:] = Rd  # the stiffness is diagonal in the reference's tool frame
    Kw, Kw_half = B @ np.diag(K) @ B.T, B @ np.diag(np.sqrt(K)) @ B.T
    D = np.real(sqrtm(Lam)) @ Kw_half + Kw_half @ np.real(sqrtm(Lam))
    e = np.r_[xd - x, matrix_to_rotvec(Rd @ R.T)]
    feedforward = Lam @ (ad - (J - Jp) @ qd / dt)
    F_law = Kw @ e + D @ (vd - J @ qd)
    # measured (relative to the term's largest entry): F 9.7e-16, the feed-forward 1.5e-15, the
    # posture torque 1.5e-14 (2.7e-13 beside the feed-forward's 1e4 N), J M^-1 N^T tau0 5.4e-13
    np.testing.assert_allclose(F_nf, F_law, rtol=0, atol=4e-15 * np.abs(F_law).max())
    np.testing.assert_allclose(F - F_nf, feedforward, rtol=0, atol=5e-15 * np.abs(feedforward).max())
    tau0 = k0 * (q0 - q) - 2.0 * math.sqrt(k0) * qd
    want = tau0 - J.T @ Lam @ J @ Minv @ tau0
    np.testing.assert_allclose(tau_nf - J.T @ F_nf - n, want, rtol=0, atol=5e-14 * np.abs(want).max())
    null = tau - J.T @ F - n
    np.testing.assert_allclose(null, want, rtol=0, atol=1e-12 * np.abs(want).max())
    assert np.abs(J @ Minv @ null).max() <= 2e-12 * np.abs(Minv @ null).max()
    # the compiled kernel and its Python reference agree (the fast path beside the readable one)
    for ff in (True, False):
        tau_r, F_r = impedance_torque.py_func(*args, ff)
        np.testing.assert_allclose(impedance_torque(*args, ff)[0], tau_r, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(impedance_torque(*args, ff)[1], F_r, rtol=1e-12, atol=1e-12)
    # the damping is critical: D = L^1/2 K^1/2 + K^1/2 L^1/2 reduces to 2 sqrt(K m) for L = m I
    J6 = np.hstack([np.eye(6), np.zeros((6, 1))])
    m = 4.0
    M6 = m * np.eye(7)
    v = np.array([0.1, 0, 0, 0, 0, 0])
    qd = np.r_[-v, 0.0]  # J qd = -v; reference at rest: F = D v
    _, F6 = impedance_torque(J6, J6, M6, np.zeros(7), np.zeros(7), qd, np.zeros(3), np.eye(3),
                             np.zeros(3), np.eye(3), np.zeros(6), np.zeros(6), K, 10.0,
                             np.zeros(7), 0.001, False)
    assert F6[0] == pytest.approx(2 * math.sqrt(2500 * m) * 0.1, rel=1e-9)


def test_free_space_tracking_with_the_acceleration_feedforward_is_sub_millimetre():
    robot = Iiwa14Robot(None, part_pose=Pose.of([0.6, 0.0, 0.3]), press_depth=0.0)
    try:
        q0 = robot.state().pose.orientation
        c = robot.state().pose.position
        t = np.arange(0.0, 1.5, 0.001)
        w = 2 * np.pi / 1.5
        P = c + np.column_stack([0.04 * (np.cos(w * t) - 1), 0.04 * np.sin(w * t), 0 * t])
        run = follow_plan(robot, t, P, np.tile(q0, (len(t), 1)))
        assert run.completed and run.tracking.violations == 0
        # 0.17 m/s in the air (from rest: a start transient of ~2 mm), then measured 0.1 mm
        # RMS with the feed-forward (~0.9 mm without)
        h = run.history
        e = np.linalg.norm(h["followed_position"] - h["commanded_position"], axis=1)[400:]
        assert np.sqrt(np.mean(e ** 2)) < 0.3e-3
    finally:
        robot.close()


@pytest.fixture(scope="module")
def fender_run(fender, ellipse_plan):
    traj = ellipse_plan
    robot = Iiwa14Robot(fender)
    try:
        Q = tool_orientations(fender, traj, robot)
        run = follow_plan(robot, traj.t, traj.positions, Q)
    finally:
        robot.close()
    return robot, run


def test_on_the_fender_the_arm_presses_10_newton_and_tracks_within_the_acceptance(fender_run):
    robot, run = fender_run
    tr = run.tracking
    assert run.completed and tr.violations == 0
    assert tr.tangential_rms <= 2e-3 and math.degrees(tr.orientation_rms) <= 0.5
    # one meaning per key: position_* the whole error (as on every backend), tangential_* its
    # part in the tool's x-y plane, each recomputed from the history
    whole, tangential = position_errors_from_history(run.history)
    assert tr.position_rms == pytest.approx(whole, rel=1e-9)
    assert tr.tangential_rms == pytest.approx(tangential, rel=1e-9)
    assert tr.tangential_rms <= tr.position_rms and tr.tangential_max <= tr.position_max
    # after the 0.2 s press-in ramp the 20 ms mean stays in 10 N +- 30 % (measured: all of the time)
    assert contact_force_within(run.history) >= 0.95
    assert abs(tr.force_mean - 10.0) < 1.5
    # the followed TCP stays on the part: the set-point is pressed 8.3 mm in, the tip is not
    assert abs(tr.normal_mean) < 1e-3 and robot.press_depth == pytest.approx(10.0 / 1200.0)
    # speed and torque stayed under KUKA's limits, and the reported margins are the run's own
    speed, torque = margins_from_history(run.history, robot.limits)
    print(f"margins: speed {tr.speed_margin:.6g} (history {speed:.6g}), torque {tr.torque_margin:.6g} "
          f"(history {torque:.6g}); force within 10 N +- 30 %: {contact_force_within(run.history):.4f}")
    assert 0 < tr.speed_margin < 1 and 0 < tr.torque_margin < 1
    assert tr.speed_margin == pytest.approx(speed, abs=1e-9)
    assert tr.torque_margin == pytest.approx(torque, abs=1e-9)


def test_a_limit_violation_stops_the_arm_smoothly_and_is_recorded(fender, ellipse_plan):
    traj = ellipse_plan
    slow = replace(IIWA14_LIMITS, speed=IIWA14_LIMITS.speed * 0.1)  # 7.5-13.5 deg/s
    robot = Iiwa14Robot(fender, limits=slow)
    try:
        Q = tool_orientations(fender, traj, robot)
        run = follow_plan(robot, traj.t, traj.positions, Q)
        assert not run.completed and run.fault.startswith("joint limit: A")
        v = robot.violations
        assert v and v[0].kind == "speed" and abs(v[0].value) > abs(v[0].limit)
        assert str(v[0]) in run.fault
        # commands after the fault are ignored (here: the plan's far end, 5 cm away): the arm
        # settles where its braking ramp ended and stays there
        for _ in range(700):
            robot.command(robot._t + 0.001, Pose(traj.positions[-1], Q[-1]))
        h = robot.history()
        tail = h["followed_position"][-100:]
        assert np.ptp(tail, axis=0).max() < 1e-4
        assert np.linalg.norm(tail[-1] - traj.positions[-1]) > 0.01
        steps = np.linalg.norm(np.diff(h["followed_position"], axis=0), axis=1)
        assert steps.max() < 0.5e-3  # never more than 0.5 mm per ms, stop included
        assert robot.fault() == run.fault  # the first violation stays the reason
    finally:
        robot.close()


def test_an_unreachable_plan_is_refused_naming_the_first_sample(fender):
    robot = Iiwa14Robot(fender)
    try:
        q = robot.tool_orientation_at([0, 0, 1.0])
        P = np.array([[0.0, 0.0, 0.0]] * 30, dtype=float)
        P[:, 1] = np.linspace(0, 0.1, 30)
        P[17:] += [0.0, 0.0, 1.5]  # 1.5 m above the part: out of reach from sample 17 on
        with pytest.raises(UnreachableError, match=r"plan sample 17 at \[0\.0, 0\.0586"):
            robot.check_reach(P, np.tile(q, (30, 1)), every=1)
        ok = robot.check_reach(P[:17], np.tile(q, (17, 1)), every=4)
        assert ok.shape == (5, 7)  # samples 0, 4, 8, 12, 16
    finally:
        robot.close()
    with pytest.raises(UnreachableError, match="out of the arm's reach"):
        Iiwa14Robot(fender, part_pose=Pose.of([2.0, 0.0, 0.3]))


def test_the_recording_carries_joint_states_links_and_the_arm(fender, ellipse_plan, tmp_path):
    traj = ellipse_plan
    n = 500
    robot = Iiwa14Robot(fender)
    try:
        Q = tool_orientations(fender, traj, robot)[:n]
        with Recorder(tmp_path / "arm.mcap", mesh=fender, salvage=False) as rec:
            run = follow_plan(robot, traj.t[:n], traj.positions[:n], Q, recorder=rec)
    finally:
        robot.close()
    r = read_recording(tmp_path / "arm.mcap")
    assert r.complete and foxglove_errors(r) == []
    topics = r.topics()
    assert {"/robot/joint_states", "/robot/links", "/robot/arm", "/setpoints", "/robot/pose"} <= set(topics)
    assert topics["/robot/links"].schema == "foxglove.FrameTransforms"
    assert topics["/robot/joint_states"].count == 25  # every 20 ms over 0.5 s
    (_, js), *_ = r.decoded("/robot/joint_states")
    assert js["name"] == ["A1", "A2", "A3", "A4", "A5", "A6", "A7"] and len(js["position"]) == 7
    (_, links), *_ = r.decoded("/robot/links")
    chain = [(f["parent_frame_id"], f["child_frame_id"]) for f in links["transforms"]]
    assert chain[0] == ("world", "iiwa_base") and chain[-1] == ("iiwa_base", "iiwa_tool")
    assert len(chain) == 9
    # the arm's last point is the TCP: on the part, where /robot/pose says it is
    (_, arm), *_ = r.decoded("/robot/arm")
    pts = arm["entities"][0]["lines"][0]["points"]
    tip = np.array([pts[-1]["x"], pts[-1]["y"], pts[-1]["z"]])
    np.testing.assert_allclose(tip, run.arm[0, -1], atol=1e-9)
    base = np.array([pts[0]["x"], pts[0]["y"], pts[0]["z"]])
    np.testing.assert_allclose(base, default_part_pose(fender).matrix()[:3, :3].T
                               @ -default_part_pose(fender).position, atol=1e-9)


def test_the_paper_pictures_of_a_run(fender, ellipse_plan, fender_run, tmp_path):
    """``meshdmp paper --only iiwa_fender``'s figures and table row, on the short run."""
    from meshdmp.apps.paper_iiwa import iiwa_row
    from meshdmp.apps.plots import plot_crest_poses, plot_iiwa_tracking_and_limits

    _, run = fender_run
    row = iiwa_row("ellipse", ellipse_plan, run, fender)
    assert row["limit violations"] == 0 and row["completed"]
    assert row["peak speed m/s"] == pytest.approx(0.126, abs=0.005)
    # the crest is crossed: the TCP changes sides of the crest line y = 0.4 x^2
    tcp = run.arm[:, -1]
    d = tcp[:, 1] - 0.4 * tcp[:, 0] ** 2
    assert (d > 0.02).any() and (d < -0.02).any()
    figures = [*plot_iiwa_tracking_and_limits(run, tmp_path, "ellipse", tracking_title="t",
                                              limits_title="t"),
               plot_crest_poses(fender, run, tmp_path / "crest.png", title="t")]
    assert [f.name for f in figures] == ["ellipse_tracking.png", "ellipse_force_limits.png",
                                         "crest.png"]
    for fig in figures:
        data = fig.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000
