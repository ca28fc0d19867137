"""meshdmp.kinematics: pinocchio's iiwa14 against pybullet's (an independent implementation
of the same URDF), inverse kinematics, continuous joint paths and the link capsules."""

from __future__ import annotations

import numpy as np
import pytest

from meshdmp.errors import CellError
from meshdmp.kinematics import IIWA14_FLANGE, ArmModel, builtin_urdf, fit_capsule

TOOL = 0.12


@pytest.fixture(scope="module")
def arm():
    return ArmModel.load("iiwa14", tool_length=TOOL)


def test_forward_kinematics_matches_pybullet(arm):
    pb = pytest.importorskip("pybullet")
    cid = pb.connect(pb.DIRECT)
    try:
        body = pb.loadURDF(str(builtin_urdf("iiwa14")), useFixedBase=True, physicsClientId=cid)
        rng = np.random.default_rng(2235)
        for _ in range(20):
            q = rng.uniform(arm.lower, arm.upper)
            for j in range(7):
                pb.resetJointState(body, j, q[j], physicsClientId=cid)
            state = pb.getLinkState(body, 6, computeForwardKinematics=True, physicsClientId=cid)
            R7 = np.array(pb.getMatrixFromQuaternion(state[5])).reshape(3, 3)
            p_expected = np.array(state[4]) + R7[:, 2] * (IIWA14_FLANGE + TOOL)
            p, R = arm.tcp(q)
            np.testing.assert_allclose(p, p_expected, atol=2e-6)  # pybullet: float32 frames
            np.testing.assert_allclose(R, R7, atol=2e-6)
    finally:
        pb.disconnect(cid)


def test_jacobian_is_the_derivative_of_the_tcp(arm):
    rng = np.random.default_rng(1)
    q = rng.uniform(0.8 * arm.lower, 0.8 * arm.upper)
    dq = rng.normal(0, 1e-6, 7)
    p0, R0 = arm.tcp(q)
    p1, R1 = arm.tcp(q + dq)
    from meshdmp.rotations import matrix_to_rotvec

    J = arm.jacobian(q)
    np.testing.assert_allclose(J[:3] @ dq, p1 - p0, atol=1e-11)
    np.testing.assert_allclose(J[3:] @ dq, matrix_to_rotvec(R1 @ R0.T), atol=1e-11)


def test_limits_are_the_urdf_positions_and_kukas_speeds(arm):
    np.testing.assert_allclose(np.degrees(arm.upper), [170, 120, 170, 120, 170, 120, 175])
    np.testing.assert_allclose(np.degrees(arm.speed), [85, 85, 100, 75, 130, 135, 135])


def test_inverse_kinematics_reaches_poses_of_the_arm(arm):
    rng = np.random.default_rng(7)
    for _ in range(30):
        q = rng.uniform(0.8 * arm.lower, 0.8 * arm.upper)
        p, R = arm.tcp(q)
        qs, e_p, e_r = arm.solve(p, R, q + rng.normal(0, 0.05, 7))
        p1, R1 = arm.tcp(qs)
        assert e_p < 1e-4 and e_r < 1e-3
        assert np.linalg.norm(p1 - p) < 1e-4
        assert (qs >= arm.lower).all() and (qs <= arm.upper).all()


def test_solve_path_is_continuous(arm):
    """A circle of TCP positions: each sample seeded from the previous gives a smooth joint
    path (no jump between elbow branches), and the TCP is on the circle."""
    home = np.radians([0, 30, 0, -90, 0, 60, 0])
    p0, R0 = arm.tcp(home)
    a = np.linspace(0, 2 * np.pi, 400)
    P = p0 + 0.1 * np.column_stack([0 * a, np.sin(a), np.cos(a) - 1])
    Q, E_p, E_r = arm.solve_path(P, np.broadcast_to(R0, (len(a), 3, 3)), home)
    assert E_p.max() < 1e-4 and E_r.max() < 1e-3
    assert np.abs(np.diff(Q, axis=0)).max() < 0.05   # 1.6 mm of TCP per step


def test_capsules_contain_the_link_meshes(arm):
    """Every vertex of every link's collision mesh lies inside that link's capsule."""
    from meshdmp.io import read_mesh_arrays

    urdf = builtin_urdf("iiwa14")
    assert len(arm.capsule_links) == 8
    for name, a, b, r in zip(arm.capsule_links, arm.capsule_a, arm.capsule_b,
                             arm.capsule_radii):
        V, _ = read_mesh_arrays(urdf.parent / "meshes" / f"link_{name[-1]}.stl")
        ab = b - a
        s = np.clip((V - a) @ ab / max(ab @ ab, 1e-18), 0, 1)
        d = np.linalg.norm(V - (a + s[:, None] * ab), axis=1)
        assert d.max() <= r * (1 + 1e-6)
        assert 0.03 < r < 0.2


def test_fit_capsule_of_a_cylinder_is_tight():
    a = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    ring = np.column_stack([0.05 * np.cos(a), 0.05 * np.sin(a)])
    pts = np.vstack([np.column_stack([ring, np.full(64, z)]) for z in (0.0, 0.3)])
    A, B, r = fit_capsule(pts)
    assert abs(r - 0.05) < 1e-6
    assert abs(abs(B[2] - A[2]) - 0.3) < 1e-5   # rim points sit on the end circles


def test_unknown_models_and_links():
    with pytest.raises(CellError, match="neither|does not exist"):
        ArmModel.load("/nonexistent/arm.urdf")
    with pytest.raises(CellError, match="no link 'flange'"):
        ArmModel.load("iiwa14", tip_link="flange")
