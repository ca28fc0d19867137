"""The simulated workpiece (client/robot/workpiece.py): the collision patch holds every face near
the commands, exactly; the arm's start pose is checked against the whole part (naming the link);
the home pose and the reach check use the part's faces, not its frame origin."""

from __future__ import annotations

import math

import numpy as np
import pybullet as pb
import pytest

from meshdmp import Mesh, surfaces
from meshdmp.client.robot import Iiwa14Robot, Pose
from meshdmp.client.robot.workpiece import PartPatch, StartPoseCollisionError
from meshdmp.errors import UnreachableError


def _dense_plane(size: float = 1.0, n: int = 101) -> Mesh:
    u = np.linspace(-size / 2, size / 2, n)
    X, Y = np.meshgrid(u, u, indexing="ij")
    V = np.column_stack([X.ravel(), Y.ravel(), np.zeros(X.size)])
    return Mesh(V, surfaces._grid_faces(n, n), name="dense_plane")


def test_the_patch_holds_every_face_near_the_command_and_recrops_before_its_edge():
    mesh = _dense_plane()  # 20,000 faces, 1 cm grid
    cid = pb.connect(pb.DIRECT)
    try:
        patch = PartPatch(pb, cid, mesh, [0.6, 0.0, 0.2], [0, 0, 0, 1.0], radius=0.1, margin=0.03)
        patch.crop_around([[0.1, 0.0, 0.0]])
        C = mesh.face_centroids
        inside = np.linalg.norm(C - [0.1, 0.0, 0.0], axis=1) <= 0.1
        got = set(patch.faces_within(patch.centre, patch.reach).tolist())
        assert set(np.flatnonzero(inside).tolist()) <= got  # exact: no face inside is missing
        assert patch.n_faces == len(got) < len(C) / 8  # ... and the body is that patch only
        assert not patch.needs_crop(np.array([0.16, 0.0, 0.0]))  # 0.06 from the centre
        assert patch.needs_crop(np.array([0.18, 0.0, 0.0]))      # within the margin of the edge
        # the recent commands stay inside the new patch: an orbit ends in one patch
        for k, x in enumerate(np.linspace(0.1, 0.25, 16)):
            patch.note(0.05 * k, np.array([x, 0.0, 0.0]))
        patch.crop_around([[0.25, 0.0, 0.0]])
        assert not patch.needs_crop(np.array([0.1, 0.0, 0.0]))
        assert not patch.needs_crop(np.array([0.25, 0.0, 0.0]))
        # the face budget: the nearest faces, and a reach that only claims what they fill
        small = PartPatch(pb, cid, mesh, [0.6, 0.0, 0.2], [0, 0, 0, 1.0], radius=0.1,
                          margin=0.01, max_faces=2000)
        small.crop([0.0, 0.0, 0.0], 0.3)
        assert small.n_faces == 2000 and 0.0 < small.reach < 0.3
        d = np.linalg.norm(C - [0.0, 0.0, 0.0], axis=1)
        assert np.count_nonzero(d + mesh.face_circumradii <= small.reach) <= 2000
        # the body collides where the part is: a ray down onto the patch's middle hits it
        hit = pb.rayTest([0.6, 0.0, 0.5], [0.6, 0.0, 0.0], physicsClientId=cid)[0]
        assert hit[0] == small.body and abs(hit[3][2] - 0.2) < 1e-6
    finally:
        pb.disconnect(cid)


def test_a_part_through_the_arm_is_refused_before_the_first_step_naming_the_link():
    # a 2 m x 2 m sheet 0.25 m above the base: the arm's base and first links pass through it
    sheet = _dense_plane(size=2.0, n=41)
    with pytest.raises(StartPoseCollisionError, match=r"lbr_iiwa_link_[0-2] penetrates it by "):
        Iiwa14Robot(sheet, part_pose=Pose.of([0.0, 0.0, 0.25]))


def test_home_and_reach_use_the_parts_faces_not_its_frame_origin():
    """A CAD export keeps the car's coordinates: the fender 2.5 m from its file's origin, placed
    with its working area in front of the arm, parks and checks reach there."""
    fender = surfaces.builtin("fender")
    far = Mesh(fender.vertices + [2.5, -1.0, 0.4], fender.faces, name="fender_in_car_coordinates")
    pose = Pose.of(np.array([0.6, 0.0, 0.2]) - [2.5, -1.0, 0.4])  # the part 0.6 m in front
    robot = Iiwa14Robot(far, part_pose=pose)
    try:
        home = robot.pose_to_base(robot.state().pose).position
        assert np.linalg.norm(home - [0.6, 0.0, 0.25]) < 0.3  # above the part, not its origin
        # prepare() waits 5 cm above the plan's first set-point and checks the plan's reach
        C = far.face_centroids
        P = C[np.argsort(np.linalg.norm(C[:, :2] - [2.5, -1.0], axis=1))[[0, 40, 80]]]
        q = robot.tool_orientation_at([0.0, 0.0, 1.0])
        held = robot.prepare(P, np.tile(q, (3, 1)))
        np.testing.assert_allclose(held.position, P[0] + [0.0, 0.0, 0.05], atol=2e-5)
        with pytest.raises(UnreachableError, match="plan sample 2 at"):
            robot.prepare(np.vstack([P[:2], P[1] + [0.0, 0.0, 1.5]]), np.tile(q, (3, 1)))
    finally:
        robot.close()
    with pytest.raises(UnreachableError, match=r"out of the arm's reach: its nearest face is 2\.\d+ m"):
        Iiwa14Robot(far, part_pose=Pose.of([0.0, 0.0, 0.0], [0, 0, math.sin(0.1), math.cos(0.1)]))
