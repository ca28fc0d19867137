"""meshdmp.rotations against scipy.spatial.transform.Rotation (scalar-last, like ours)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation, Slerp

from meshdmp import rotations as rot

N = 200


@pytest.fixture(scope="module")
def rng():
    return np.random.default_rng(2235)


def _random(rng, n=N) -> Rotation:
    return Rotation.random(n, random_state=rng)


def _same_rotation(q, q_ref, atol=1e-12):
    """Quaternions equal up to the sign (the double cover)."""
    q, q_ref = np.atleast_2d(q), np.atleast_2d(q_ref)
    s = np.where(np.sum(q * q_ref, axis=-1) < 0, -1.0, 1.0)[:, None]
    np.testing.assert_allclose(q * s, q_ref, atol=atol)


def test_convention_is_scalar_last_and_hamilton():
    # a quarter turn about z takes x to y; (x, y, z, w) = (0, 0, sin 45, cos 45)
    qz = np.array([0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4)])
    np.testing.assert_allclose(rot.quat_rotate(qz, np.array([1.0, 0, 0])), [0, 1, 0], atol=1e-15)
    qx = np.array([math.sin(math.pi / 4), 0.0, 0.0, math.cos(math.pi / 4)])
    # R(a b) = R(a) R(b): first b then a
    ab = rot.quat_multiply(qz, qx)
    np.testing.assert_allclose(rot.quat_to_matrix(ab),
                               rot.quat_to_matrix(qz) @ rot.quat_to_matrix(qx), atol=1e-15)
    np.testing.assert_allclose(rot.quat_to_rotvec(qz), [0, 0, math.pi / 2], atol=1e-15)


def test_product_conjugate_and_rotate_match_scipy(rng):
    a, b = _random(rng), _random(rng)
    qa, qb = a.as_quat(), b.as_quat()
    _same_rotation(rot.quat_multiply_many(qa, qb), (a * b).as_quat())
    _same_rotation(rot.quat_conjugate_many(qa), a.inv().as_quat())
    v = rng.normal(size=(N, 3))
    np.testing.assert_allclose(rot.quat_rotate_many(qa, v), a.apply(v), atol=1e-12)
    # the kernels give what the array functions give, row by row
    for i in range(5):
        np.testing.assert_array_equal(rot.quat_multiply(qa[i], qb[i]),
                                      rot.quat_multiply_many(qa[i], qb[i]))
        np.testing.assert_array_equal(rot.quat_rotate(qa[i], v[i]), rot.quat_rotate_many(qa, v)[i])
    # broadcasting: one quaternion times many, leading axes kept
    out = rot.quat_multiply_many(qa[0], qb.reshape(20, 10, 4))
    assert out.shape == (20, 10, 4)
    _same_rotation(out.reshape(-1, 4), (a[0] * b).as_quat())


def test_matrix_round_trips_match_scipy(rng):
    r = _random(rng)
    q = r.as_quat()
    np.testing.assert_allclose(rot.quat_to_matrix_many(q), r.as_matrix(), atol=1e-12)
    assert rot.quat_to_matrix_many(q[0]).shape == (3, 3)
    # not normalised on input: normalised here
    np.testing.assert_allclose(rot.quat_to_matrix_many(3.0 * q), r.as_matrix(), atol=1e-12)
    back = rot.quat_from_matrix_many(r.as_matrix())
    assert (back[:, 3] >= 0).all()
    _same_rotation(back, q)
    # Shepperd's branches: near-half turns about each axis (trace <= 0)
    for axis in np.eye(3):
        rr = Rotation.from_rotvec(axis * (math.pi - 1e-3))
        _same_rotation(rot.quat_from_matrix_many(rr.as_matrix()), rr.as_quat())
        np.testing.assert_allclose(rot.matrix_to_rotvec(rr.as_matrix()), rr.as_rotvec(),
                                   atol=1e-12)


def test_exp_and_log_match_scipy(rng):
    r = _random(rng)
    rv = r.as_rotvec()  # scipy: angle in [0, pi]
    _same_rotation(rot.quat_from_rotvec_many(rv), r.as_quat())
    np.testing.assert_allclose(rot.quat_to_rotvec_many(r.as_quat()), rv, atol=1e-12)
    # either sign of the quaternion: the same rotation vector
    np.testing.assert_allclose(rot.quat_to_rotvec_many(-r.as_quat()), rv, atol=1e-12)
    np.testing.assert_allclose(np.array([rot.matrix_to_rotvec(m) for m in r.as_matrix()]), rv,
                               atol=1e-10)
    # tiny angles: no cancellation (series branch of exp, 2 / w branch of log)
    for th in (1e-3, 1e-7, 1e-13, 0.0):
        v = np.array([th, -2 * th, 0.5 * th])
        q = rot.quat_from_rotvec(v)
        _same_rotation(q, Rotation.from_rotvec(v).as_quat(), atol=1e-17)
        np.testing.assert_allclose(rot.quat_to_rotvec(q), v, rtol=1e-12, atol=1e-300)


def test_angle_and_relative_rotvec_match_scipy(rng):
    a, b = _random(rng), _random(rng)
    ref = (b * a.inv()).magnitude()
    qa, qb = a.as_quat(), b.as_quat()
    np.testing.assert_allclose(rot.quat_angle_many(qa, qb), ref, atol=1e-12)
    np.testing.assert_allclose(rot.quat_angle_many(qa, -qb), ref, atol=1e-12)  # double cover
    np.testing.assert_allclose(rot.quat_relative_rotvec_many(qa, qb), (b * a.inv()).as_rotvec(), atol=1e-12)
    assert rot.quat_angle(qa[0], qb[0]) == pytest.approx(ref[0], abs=1e-12)
    # small angles to full precision (2 acos(q1.q2) would be off by ~1e-8 here)
    small = Rotation.from_rotvec([1e-9, 0, 0])
    assert rot.quat_angle(qa[0], (small * a[0]).as_quat()) == pytest.approx(1e-9, rel=1e-6)
    # the angular velocity is the relative rotation vector per second, world frame
    dt = 0.001
    w = rot.angular_velocity(qa[0], qb[0], dt)
    np.testing.assert_allclose(w * dt, (b[0] * a[0].inv()).as_rotvec(), atol=1e-12)
    np.testing.assert_allclose(rot.quat_multiply(rot.quat_from_rotvec(w * dt), qa[0]) *
                               np.sign(qb[0] @ rot.quat_multiply(rot.quat_from_rotvec(w * dt),
                                                                 qa[0])), qb[0], atol=1e-12)


def test_relative_rotvec_either_sign_and_tiny_angles():
    rng = np.random.default_rng(5)
    q1 = Rotation.random(200, random_state=rng).as_quat()
    q2 = Rotation.random(200, random_state=rng).as_quat()
    q2[::3] *= -1  # either sign
    expect = (Rotation.from_quat(q2) * Rotation.from_quat(q1).inv()).as_rotvec()
    np.testing.assert_allclose(rot.quat_relative_rotvec_many(q1, q2), expect, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(rot.quat_relative_rotvec_many(q1, q2), axis=1),
                               rot.quat_angle_many(q1, q2), atol=1e-12)
    tiny = Rotation.from_rotvec([1e-9, -2e-9, 3e-10]).as_quat()
    np.testing.assert_allclose(rot.quat_relative_rotvec_many(np.array([0, 0, 0, 1.0]), tiny),
                               [1e-9, -2e-9, 3e-10], rtol=1e-6)
    assert rot.quat_relative_rotvec_many(q1[0], q1[0]) == pytest.approx(np.zeros(3), abs=1e-15)


def test_angular_speed_is_the_relative_angle_over_the_time_step(rng):
    # the finite-difference angular speed the bridge, motion_peaks and the operator page share
    a, b = _random(rng), _random(rng)
    qa, qb = a.as_quat(), b.as_quat()
    dt = rng.uniform(1e-4, 1e-1, size=N)
    ref = (b * a.inv()).magnitude() / dt
    np.testing.assert_allclose(rot.angular_speed_many(qa, qb, dt), ref, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(rot.angular_speed_many(qa, -qb, dt), ref, rtol=1e-12, atol=1e-9)
    assert rot.angular_speed(qa[3], qb[3], dt[3]) == rot.angular_speed_many(qa, qb, dt)[3]
    # a timed sequence: one rad/s about z, sampled unevenly
    t = np.cumsum(rng.uniform(1e-3, 2e-3, size=50))
    Q = Rotation.from_rotvec(np.outer(t, [0.0, 0.0, 1.0])).as_quat()
    np.testing.assert_allclose(rot.angular_speed_many(Q[:-1], Q[1:], np.diff(t)), 1.0, rtol=1e-9)
    # the kernel of the relative rotation vector is the array function's row
    np.testing.assert_array_equal(rot.quat_relative_rotvec(qa[0], qb[0]),
                                  rot.quat_relative_rotvec_many(qa, qb)[0])


def test_slerp_matches_scipy_on_the_shorter_arc(rng):
    a, b = _random(rng), _random(rng)
    qa, qb = a.as_quat(), b.as_quat()
    t = rng.uniform(0, 1, N)
    ref = np.array([Slerp([0.0, 1.0], Rotation.concatenate([a[i], b[i]]))(t[i]).as_quat()
                    for i in range(N)])
    out = rot.quat_slerp_many(qa, qb, t)
    _same_rotation(out, ref, atol=1e-10)
    # the other sign of the end gives the same path (shorter arc), in q0's hemisphere
    np.testing.assert_allclose(rot.quat_slerp_many(qa, -qb, t), out, atol=1e-12)
    assert (np.sum(out * qa, axis=1) >= 0).all()
    # end points
    np.testing.assert_allclose(rot.quat_slerp_many(qa, qb, 0.0), qa, atol=1e-12)
    _same_rotation(rot.quat_slerp_many(qa, qb, 1.0), qb, atol=1e-12)
    # constant angular rate: the angle from q0 grows linearly with the fraction
    ang = rot.quat_angle_many(qa, qb)
    np.testing.assert_allclose(rot.quat_angle_many(qa, out), t * ang, atol=1e-9)
    # nearly equal rotations: linear branch, still unit and between them
    q1 = (Rotation.from_rotvec([1e-8, 0, 0]) * a[0]).as_quat()
    mid = rot.quat_slerp(qa[0], q1, 0.5)
    assert np.linalg.norm(mid) == pytest.approx(1.0, abs=1e-15)
    assert rot.quat_angle(qa[0], mid) == pytest.approx(0.5e-8, rel=1e-6)


def test_bad_shapes_are_refused():
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 4\)"):
        rot.quat_to_matrix_many(np.zeros((5, 3)))
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 3, 3\)"):
        rot.quat_from_matrix_many(np.zeros(3))


_component = st.floats(-1.0, 1.0, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(st.tuples(_component, _component, _component, _component).filter(
    lambda c: sum(x * x for x in c) > 1e-6), st.tuples(_component, _component, _component))
def test_any_quaternion_round_trips(components, vector):
    q = np.array(components) / np.linalg.norm(components)
    v = np.array(vector)
    R = rot.quat_to_matrix(q)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(rot.quat_rotate(q, v), R @ v, atol=1e-12)
    np.testing.assert_allclose(R, Rotation.from_quat(q).as_matrix(), atol=1e-12)
    _same_rotation(rot.quat_from_matrix(R), q, atol=1e-12)
    _same_rotation(rot.quat_from_rotvec(rot.quat_to_rotvec(q)), q, atol=1e-12)
    assert rot.quat_angle(q, -q) == 0.0


def test_array_forms_compile_one_kernel_whatever_the_inputs_flags(rng):
    """A read-only input (a set-point decoded from the wire, a broadcast view) and a writable
    one reach the same compiled row kernel: numba types read-only arrays apart, and a second
    type compiles a second kernel, once, in whatever loop first passes one (the bridge's 1 kHz
    loop, on a fresh installation)."""
    # the writable inputs in Fortran order: not C-contiguous, so the array form copies them
    R = np.asfortranarray(_random(rng, 5).as_matrix())
    Q = np.asfortranarray(_random(rng, 5).as_quat())
    P = np.asfortranarray(_random(rng, 5).as_quat())
    frozen_R, frozen_Q, frozen_P = (np.ascontiguousarray(a) for a in (R, Q, P))
    for a in (frozen_R, frozen_Q, frozen_P):
        a.setflags(write=False)
    cases = [(rot.quat_from_matrix_many, rot._from_matrix_rows, (R,), (frozen_R,)),
             (rot.quat_to_matrix_many, rot._to_matrix_rows, (Q,), (frozen_Q,)),
             (rot.quat_multiply_many, rot._multiply_rows, (Q, P), (frozen_Q, frozen_P)),
             (rot.quat_multiply_many, rot._multiply_rows, (np.tile(Q[0], (5, 1)), P), (Q[0], P)),
             (rot.quat_conjugate_many, rot._conjugate_rows, (Q,), (frozen_Q,)),
             (rot.quat_angle_many, rot._angle_rows, (Q, P), (frozen_Q, frozen_P))]
    for many, kernel, writable, read_only in cases:
        np.testing.assert_array_equal(many(*read_only), many(*writable))
        # every call in this process so far (this test's and the others') reached one type
        assert len(kernel.signatures) == 1, (
            f"{many.__name__} compiled {kernel.__name__} for {len(kernel.signatures)} types: "
            f"{kernel.signatures}")
        assert all(a.layout == "C" and a.mutable for a in kernel.signatures[0]
                   if hasattr(a, "layout"))
