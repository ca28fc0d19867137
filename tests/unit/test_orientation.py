"""Orientation set-points (paper §IV-B): z into the surface, minimal twist, SO(3) low-pass."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from meshdmp.orientation import (
    OrientationFilter,
    filter_alpha,
    orientation_setpoints,
    tool_orientation,
)
from meshdmp.rotations import quat_angle_many, quat_from_matrix_many, quat_to_matrix_many

DT = 1e-3


def _rot_normals(axis, angles, n0):
    return Rotation.from_rotvec(np.outer(angles, axis)).apply(n0)


def test_filter_alpha_matches_first_order_lag():
    fc = 5.0
    tau = 1 / (2 * math.pi * fc)
    assert filter_alpha(DT, fc) == pytest.approx(DT / (DT + tau))
    assert filter_alpha(DT, None) == 1.0
    with pytest.raises(ValueError, match="cutoff_hz"):
        filter_alpha(DT, 0.0)
    with pytest.raises(ValueError, match="dt"):
        filter_alpha(0.0, 5.0)


def test_constant_normal_gives_constant_quaternion_with_z_into_surface():
    n = np.tile([0.3, -0.2, 0.9], (200, 1))
    q = orientation_setpoints(np.zeros((200, 3)), n, DT)
    assert q.shape == (200, 4)
    np.testing.assert_allclose(q, np.tile(q[0], (200, 1)), atol=1e-12)
    R = quat_to_matrix_many(q[0])
    np.testing.assert_allclose(R[:, 2], -n[0] / np.linalg.norm(n[0]), atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)


def test_rotating_normal_about_fixed_axis_has_no_twist_about_tool_axis():
    # unfiltered, so the raw frames are observed directly
    axis = np.array([0.0, 1.0, 0.0])
    angles = np.linspace(0.0, 1.2, 400)
    n = _rot_normals(axis, angles, [0.0, 0.0, 1.0])
    q = orientation_setpoints(np.zeros_like(n), n, DT, cutoff_hz=None)
    R = quat_to_matrix_many(q)
    rel = Rotation.from_matrix(np.einsum("kji,kjl->kil", R[:-1], R[1:]))  # R_{k-1}^T R_k
    rv = rel.as_rotvec()  # in the body frame of k-1
    assert np.abs(rv[:, 2]).max() < 1e-12  # no rotation about the tool z axis
    # and the step angle equals the angle between consecutive normals: minimal
    np.testing.assert_allclose(np.linalg.norm(rv, axis=1), np.diff(angles), atol=1e-12)
    # the whole motion is the single rotation about the fixed axis
    total = Rotation.from_matrix(R[-1] @ R[0].T).as_rotvec()
    np.testing.assert_allclose(total, axis * angles[-1], atol=1e-9)


def test_precessing_normal_returns_with_no_net_twist():
    # a normal going round a cone about the reference axis: the paper's step-to-step
    # minimal twist would come back rotated by the enclosed solid angle 2 pi (1 - cos c)
    # (the holonomy); the reference frame turned minimally onto each normal comes back
    # exactly, twisting by (1 - cos c) dphi per step on the way
    phi = np.linspace(0, 2 * math.pi, 2000)
    c = math.radians(30)
    n = np.stack([np.sin(c) * np.cos(phi), np.sin(c) * np.sin(phi), np.full_like(phi, np.cos(c))], 1)
    q = orientation_setpoints(np.zeros_like(n), n, DT, cutoff_hz=None)
    R = quat_to_matrix_many(q)
    np.testing.assert_allclose(R[:, :, 2], -n, atol=1e-12)
    assert quat_angle_many(q[0], q[-1]) < 1e-9  # periodic: no net twist
    rv = Rotation.from_matrix(np.einsum("kji,kjl->kil", R[:-1], R[1:])).as_rotvec()
    dphi = phi[1] - phi[0]
    np.testing.assert_allclose(np.abs(rv[:, 2]), (1 - math.cos(c)) * dphi, rtol=2e-3)  # finite steps
    # the tool turns at most 1 / cos(c / 2) times faster than its axis
    axis_turn = np.arccos(np.clip(np.sum(n[1:] * n[:-1], axis=1), -1, 1))
    ratio = np.linalg.norm(rv, axis=1) / axis_turn
    assert ratio.max() == pytest.approx(1 / math.cos(c / 2), rel=1e-3)


def test_reference_frame_can_be_given_and_is_the_target_on_its_axis():
    ref = Rotation.from_euler("xyz", [0.2, -0.4, 1.0]).as_quat()
    z_ref = Rotation.from_quat(ref).as_matrix()[:, 2]
    n = np.tile(-z_ref, (10, 1))
    q = orientation_setpoints(np.zeros_like(n), n, DT, reference=ref)
    assert quat_angle_many(q, np.tile(ref, (10, 1))).max() < 1e-12


def test_turn_limiter_spreads_a_crease_over_the_travel_and_reports_it():
    # a 60 deg crease crossed at 0.1 m/s: with 50 rad/m the tool turns 0.1 * 50 = 5 rad/s
    v, kappa, theta = 0.1, 50.0, math.radians(60)
    n_s = 800
    P = np.column_stack([v * DT * np.arange(n_s), np.zeros(n_s), np.zeros(n_s)])
    n = np.tile([0.0, 0.0, 1.0], (n_s, 1))
    n[200:] = [math.sin(theta), 0.0, math.cos(theta)]
    res = tool_orientation(P, n, DT, cutoff_hz=None, max_curvature=kappa)
    step = quat_angle_many(res.quaternions[1:], res.quaternions[:-1])
    assert step.max() == pytest.approx(kappa * v * DT, rel=1e-6)  # rate-limited
    k_end = 200 + math.ceil(theta / (kappa * v * DT))
    assert res.limited[200:k_end - 1].all() and not res.limited[:200].any()
    assert not res.limited[k_end + 1:].any()
    assert res.lag[200] == pytest.approx(theta - kappa * v * DT, rel=1e-6)
    assert res.axis_error[-1] < 1e-9  # caught up
    rep = res.summary(np.arange(n_s) * DT)
    lim = rep["turn_limiter"]
    assert lim["first"] == {"index": 200, "t": pytest.approx(0.2)}
    assert lim["limited_samples"] == int(res.limited.sum())
    assert lim["max_lag"]["index"] == 200
    assert rep["max_axis_error"]["deg"] == pytest.approx(60 - math.degrees(kappa * v * DT), rel=1e-6)
    # the kernel and the reference agree with the limiter on
    f_fast = OrientationFilter(DT, 8.0, max_curvature=kappa)
    f_ref = OrientationFilter(DT, 8.0, max_curvature=kappa)
    np.testing.assert_allclose(f_fast.update(n, P), f_ref.update(n, P, reference=True),
                               atol=1e-9)
    np.testing.assert_array_equal(f_fast.limited_, f_ref.limited_)
    with pytest.raises(ValueError, match="positions are needed"):
        OrientationFilter(DT, max_curvature=kappa).update(n)
    with pytest.raises(ValueError, match="max_curvature must be > 0"):
        OrientationFilter(DT, max_curvature=0.0)


def test_step_in_normal_decays_with_the_filter_time_constant():
    fc = 5.0
    alpha = filter_alpha(DT, fc)
    tau = 1 / (2 * math.pi * fc)
    theta = 0.4
    k0 = 50
    n = np.tile([0.0, 0.0, 1.0], (600, 1))
    n[k0:] = [math.sin(theta), 0.0, math.cos(theta)]
    q = orientation_setpoints(np.zeros_like(n), n, DT, cutoff_hz=fc)
    target = orientation_setpoints(np.zeros_like(n), n, DT, cutoff_hz=None)
    err = quat_angle_many(q, target)
    assert err[:k0].max() < 1e-12
    k = np.arange(0, 400)
    expected = theta * (1 - alpha) ** (k + 1)  # the first filtered step already moves
    np.testing.assert_allclose(err[k0 + k], expected, rtol=1e-9, atol=1e-12)
    # one time constant later the error is ~ 1/e of the step
    i_tau = k0 + int(round(tau / DT)) - 1
    assert err[i_tau] / theta == pytest.approx(math.exp(-1), abs=0.02)


def test_unit_norm_and_sign_continuity_on_random_normals_and_flips():
    rng = np.random.default_rng(2235)
    n = np.cumsum(rng.normal(scale=0.2, size=(1000, 3)), axis=0) + [0, 0, 3]
    n[500:] *= -1.0  # antipodal flip: the half-turn branch
    q = orientation_setpoints(np.zeros_like(n), n, DT, cutoff_hz=20.0)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    assert (np.sum(q[1:] * q[:-1], axis=1) > 0).all()
    qr = orientation_setpoints(np.zeros_like(n), n, DT, cutoff_hz=None)
    R = quat_to_matrix_many(qr)
    unit = n / np.linalg.norm(n, axis=1, keepdims=True)
    np.testing.assert_allclose(R[:, :, 2], -unit, atol=1e-9)


def test_compiled_kernel_agrees_with_reference():
    rng = np.random.default_rng(7)
    n = np.cumsum(rng.normal(scale=0.05, size=(150, 3)), axis=0) + [0.1, 0.2, 1.0]
    fast = OrientationFilter(DT, 8.0).update(n)
    ref = OrientationFilter(DT, 8.0).update(n, reference=True)
    np.testing.assert_allclose(fast, ref, atol=1e-12)


def test_chunked_filter_equals_one_call_and_initial_is_respected():
    rng = np.random.default_rng(11)
    n = np.cumsum(rng.normal(scale=0.05, size=(300, 3)), axis=0) + [0.0, 0.0, 1.0]
    q0 = Rotation.from_euler("xyz", [3.0, 0.1, 0.5]).as_quat()
    whole = orientation_setpoints(np.zeros_like(n), n, DT, 5.0, initial=q0)
    f = OrientationFilter(DT, 5.0, initial=q0)
    parts = np.vstack([f.update(n[:7]), f.update(n[7:150]), f.update(n[150:])])
    np.testing.assert_allclose(parts, whole, atol=1e-14)
    # the first output is one filter step away from the initial orientation, not a jump
    assert quat_angle_many(whole[0], q0) < 0.1


def test_matrix_quaternion_round_trip():
    rng = np.random.default_rng(3)
    R = Rotation.random(50, random_state=rng).as_matrix()
    q = quat_from_matrix_many(R)
    np.testing.assert_allclose(quat_to_matrix_many(q), R, atol=1e-12)
    np.testing.assert_allclose(
        np.abs(np.sum(q * Rotation.from_matrix(R).as_quat(), axis=1)), 1.0, atol=1e-12
    )


@pytest.mark.parametrize(
    "positions, normals, match",
    [
        (np.zeros((3, 3)), np.zeros((2, 3)), "rows"),
        (np.zeros((3, 2)), np.zeros((3, 3)), r"shape \(n, 3\)"),
        (np.zeros((3, 3)), np.array([[0, 0, 1.0], [np.nan, 0, 1], [0, 0, 1]]), "non-finite"),
        (np.zeros((2, 3)), np.array([[0, 0, 1.0], [0, 0, 0]]), "zero-length"),
    ],
)
def test_bad_input_says_what_is_wrong(positions, normals, match):
    with pytest.raises(ValueError, match=match):
        orientation_setpoints(positions, normals, DT)
