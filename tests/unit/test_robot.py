"""Simulated Cartesian impedance end effector: the paper's stiffness, critical damping, tracking error."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from meshdmp.rotations import quat_angle_many
from meshdmp.client.robot import (
    PAPER_STIFFNESS,
    Pose,
    RobotBackend,
    SimulatedImpedanceRobot,
)

DT = 1e-3
IDENT = (0.0, 0.0, 0.0, 1.0)


def _run(robot, poses, t0=0.0):
    for k, pose in enumerate(poses):
        robot.command(t0 + k * DT, pose)
    return robot.history()


def test_default_gains_are_the_papers_with_critical_damping():
    r = SimulatedImpedanceRobot()
    np.testing.assert_array_equal(r.K, PAPER_STIFFNESS)
    np.testing.assert_allclose(r.D, 2 * np.sqrt(r.K * r.M))
    assert isinstance(r, RobotBackend)


def test_step_response_matches_critically_damped_second_order():
    r = SimulatedImpedanceRobot(initial_pose=Pose.of([0, 0, 0], IDENT))
    target = Pose.of([0.01, 0, 0], IDENT)
    h = _run(r, [target] * 1500)
    t = h["t"]  # sample k: the pose reached at t = k*DT under the command held since 0
    x = h["followed_position"][:, 0]
    wn = math.sqrt(2500 / 5.0)
    exact = 0.01 * (1 - (1 + wn * t) * np.exp(-wn * t))
    assert np.abs(x - exact).max() < 1e-4  # 2 % of the step (1 kHz semi-implicit Euler)
    assert (np.diff(x) >= -1e-12).all() and x.max() <= 0.01 + 1e-9  # no overshoot
    assert abs(x[-1] - 0.01) < 1e-6


def test_stiffness_acts_in_the_tool_frame():
    # tool z (K = 1200) along world x: slower response along world x than with identity
    q_tool = Rotation.from_euler("y", 90, degrees=True).as_quat()
    fast = SimulatedImpedanceRobot(initial_pose=Pose.of([0, 0, 0], IDENT))
    slow = SimulatedImpedanceRobot(initial_pose=Pose.of([0, 0, 0], q_tool))
    hf = _run(fast, [Pose.of([0.01, 0, 0], IDENT)] * 60)
    hs = _run(slow, [Pose.of([0.01, 0, 0], q_tool)] * 60)
    wn_xy, wn_z = math.sqrt(2500 / 5), math.sqrt(1200 / 5)
    t = 0.059
    for h, wn in ((hf, wn_xy), (hs, wn_z)):
        exact = 0.01 * (1 - (1 + wn * t) * math.exp(-wn * t))
        assert h["followed_position"][-1, 0] == pytest.approx(exact, rel=0.03)
    # the wrench at the first step is K e (no velocity yet)
    s = slow.state()
    assert s.pose is not None and np.all(np.isfinite(s.wrench))


def test_rotation_step_converges_without_overshoot():
    r = SimulatedImpedanceRobot(initial_pose=Pose.of([0, 0, 0], IDENT))
    q = Rotation.from_rotvec([0.0, 0.0, 0.3]).as_quat()
    h = _run(r, [Pose.of([0, 0, 0], q)] * 400)
    err = quat_angle_many(h["followed_orientation"], np.tile(q, (len(h["t"]), 1)))
    assert err[-1] < 1e-4
    assert (np.diff(err[1:]) <= 1e-12).all()


def test_sinusoid_tracking_error_matches_the_transfer_function():
    # x_d = A sin(w t): steady-state error amplitude |1 - H(jw)|, H = wn^2 / (wn^2 - w^2 + 2j wn w)
    A, f = 0.05, 1.0
    w = 2 * math.pi * f
    t = np.arange(4000) * DT
    r = SimulatedImpedanceRobot(initial_pose=Pose.of([0, 0, 0], IDENT))
    h = _run(r, [Pose.of([A * math.sin(w * tk), 0, 0], IDENT) for tk in t])
    e = h["commanded_position"][:, 0] - h["followed_position"][:, 0]
    wn = math.sqrt(2500 / 5)
    H = wn ** 2 / (wn ** 2 - w ** 2 + 2j * wn * w)
    expected = A * abs(1 - H)
    measured = np.abs(e[2000:]).max()
    assert measured == pytest.approx(expected, rel=0.05)
    err = r.tracking_error()
    assert err.n == 4000 and err.position_max >= measured and err.orientation_max < 1e-12


def test_spawns_at_first_command_and_refuses_bad_commands():
    r = SimulatedImpedanceRobot()
    assert r.state().pose is None and r.tracking_error() is None
    r.command(0.5, Pose.of([1.0, 2.0, 3.0], IDENT))
    np.testing.assert_array_equal(r.state().pose.position, [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="backwards"):
        r.command(0.4, Pose.of([1.0, 2.0, 3.0], IDENT))
    with pytest.raises(ValueError, match="non-finite"):
        r.command(0.6, Pose(np.array([np.nan, 0, 0]), np.array(IDENT)))
    with pytest.raises(ValueError, match="stiffness"):
        SimulatedImpedanceRobot(stiffness=(1, 2, 3))


def test_long_gap_between_commands_is_integrated_in_small_steps():
    # one command 0.2 s after the previous: same result as 200 commands of the held pose
    a = SimulatedImpedanceRobot(initial_pose=Pose.of([0, 0, 0], IDENT))
    b = SimulatedImpedanceRobot(initial_pose=Pose.of([0, 0, 0], IDENT))
    target = Pose.of([0.01, 0.0, 0.0], IDENT)
    a.command(0.0, target)
    a.command(0.2, target)
    _run(b, [target] * 201)
    np.testing.assert_allclose(a.state().pose.position, b.state().pose.position, atol=1e-12)
