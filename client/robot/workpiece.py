"""The workpiece in the simulation: where it sits (:func:`default_part_pose`), the patch of the
part the plan can reach, and the start check (:func:`arm_part_intersections`,
:class:`StartPoseCollisionError`).

Why a patch
-----------
pybullet collides a static concave triangle mesh (``GEOM_FORCE_CONCAVE_TRIMESH``) through a
BVH, so the tool tip's contact costs little whatever the face count; what does not scale is
the rest: building the BVH (seconds for a 100k-face part, at every start), pybullet's own cap on
one shape's indices (``createCollisionShape`` refuses more than ~174k faces: "Number of indices
exceeds the maximum"), and every arm link whose bounding box overlaps a dense part (the
midphase tests each triangle inside it, every step: a link resting near a 30k-face door put the
simulation 17 s behind).  So the simulated arm collides with :class:`PartPatch`: **the faces of
the part within a ball around the set-points it is following, exactly as the part has them**
(no decimation, no convex hull: the contact the tool feels is the part's own surface), at most
``max_faces`` of them.

Exactness: the patch holds every face within ``radius`` of its centre, and it is re-cropped
before a command comes closer than ``margin`` to its edge, so every face within ``margin`` of
the tool's commanded point is in the body.  The tool's colliding tip (a 10 mm sphere pressed
~8 mm) touches only faces within a few centimetres of that point: for the tool the contact is
the full part's.  Arm links are simulated against the patch only; a link meeting the part
anywhere is a collision the pre-flight (the link check on the whole part) refuses before
anything moves, and :func:`arm_part_intersections` checks the arm's start pose against the
whole part.

Re-cropping: the patch centre is the middle of the bounding box of the recent commands (one
every 50 ms over the last 5 s) and of the new one, its radius at least ``radius`` and enough to
hold them plus ``margin``: a rhythmic plan with a fixed centre ends in one patch that holds its
whole orbit (one or two re-crops after the start), a moving centre re-crops every
``radius - margin`` of travel.  Each re-crop costs a BVH build of the patch (milliseconds to a
few hundred ms: ``tests/benchmarks/bench_iiwa_patch.py``), counted in the report.
"""

from __future__ import annotations

import collections
import math
import time

import numpy as np

from meshdmp.errors import CollisionError

from .base import Pose

__all__ = ["PartPatch", "StartPoseCollisionError", "arm_part_intersections", "default_part_pose",
           "start_pose_error"]


class PartPatch:
    """The part's collision body in one pybullet client: the faces near the followed set-points.

    Parameters
    ----------
    pb : module
        ``pybullet``.
    cid : int
        The physics client.
    mesh : Mesh
        The whole part (mesh frame).
    position, orientation : array, shape (3,), (4,)
        The part's pose in the robot's base frame.
    friction : float
    radius : float
        Smallest patch radius (m).
    margin : float
        Re-crop before a command is closer than this to the patch's edge (m).
    max_faces : int
        Most faces in the body (the nearest to the centre; the radius shrinks to fit).

    Attributes
    ----------
    body : int or None
        The pybullet body (None before :meth:`crop`).
    n_faces : int
        Faces in the current body.
    crops : int
        Bodies built so far; ``crop_seconds`` their total build time.
    """

    #: sampling of the recent commands the patch must keep holding (s, s)
    HISTORY_EVERY, HISTORY_SPAN = 0.05, 5.0

    def __init__(self, pb, cid: int, mesh, position, orientation, *, friction: float = 0.3,
                 radius: float = 0.2, margin: float = 0.05, max_faces: int = 60_000):
        from scipy.spatial import cKDTree

        if not (radius > margin > 0 and max_faces >= 1):
            raise ValueError(f"patch radius {radius!r} must exceed its margin {margin!r} > 0, "
                             f"max_faces {max_faces!r} >= 1")
        self.pb, self.cid, self.mesh = pb, cid, mesh
        self.position = np.asarray(position, float)
        self.orientation = np.asarray(orientation, float)
        self.friction = float(friction)
        self.radius, self.margin, self.max_faces = float(radius), float(margin), int(max_faces)
        self._C = np.asarray(mesh.face_centroids)
        self._r_face = float(np.max(mesh.face_circumradii)) if len(self._C) else 0.0
        self._tree = cKDTree(self._C)
        self.body: int | None = None
        self.centre: np.ndarray | None = None
        self.reach = 0.0  # radius that holds every face within it (m)
        self.n_faces = 0
        self.crops = 0
        self.crop_seconds = 0.0
        self._recent: collections.deque = collections.deque()

    def faces_within(self, centre, radius: float) -> np.ndarray:
        """Indices of the faces whose bounding sphere meets the ball (``centre``, ``radius``)."""
        idx = np.asarray(self._tree.query_ball_point(np.asarray(centre, float),
                                                     radius + self._r_face), dtype=np.int64)
        if len(idx) == 0:
            return idx
        d = np.linalg.norm(self._C[idx] - centre, axis=1)
        return idx[d <= radius + np.asarray(self.mesh.face_circumradii)[idx]]

    def needs_crop(self, p: np.ndarray) -> bool:
        """True when the commanded point ``p`` (mesh frame) is within ``margin`` of the edge."""
        return self.centre is None or float(np.linalg.norm(p - self.centre)) > self.reach - self.margin

    def note(self, t: float, p: np.ndarray) -> None:
        """Remember the commanded point ``p`` at time ``t`` (one every ``HISTORY_EVERY`` s)."""
        r = self._recent
        if not r or t - r[-1][0] >= self.HISTORY_EVERY:
            r.append((t, np.array(p, float)))
            while r and t - r[0][0] > self.HISTORY_SPAN:
                r.popleft()

    def crop_around(self, points) -> None:
        """Rebuild the body around ``points`` (mesh frame, (k, 3)) and the recent commands."""
        P = np.asarray(points, float).reshape(-1, 3)
        if self._recent:
            P = np.vstack([P, np.array([p for _, p in self._recent])])
        lo, hi = P.min(axis=0), P.max(axis=0)
        centre = 0.5 * (lo + hi)
        radius = max(self.radius, 0.5 * float(np.linalg.norm(hi - lo)) + 2.0 * self.margin)
        self.crop(centre, radius)

    def crop(self, centre, radius: float) -> None:
        """Replace the body by the faces within ``radius`` of ``centre`` (mesh frame)."""
        t0 = time.perf_counter()
        pb, cid = self.pb, self.cid
        centre = np.asarray(centre, float)
        idx = self.faces_within(centre, radius)
        reach = radius
        if len(idx) > self.max_faces:  # keep the nearest; the ball they fill is the reach
            d = np.linalg.norm(self._C[idx] - centre, axis=1)
            order = np.argsort(d)
            idx = idx[order[:self.max_faces]]
            reach = float(d[order[self.max_faces]]) - self._r_face
        if self.body is not None:
            pb.removeBody(self.body, physicsClientId=cid)
            self.body = None
        self.centre, self.reach, self.n_faces = centre, reach, int(len(idx))
        if len(idx):
            F = np.asarray(self.mesh.faces)[idx]
            used, inv = np.unique(F, return_inverse=True)
            V = np.asarray(self.mesh.vertices, float)[used]
            shape = pb.createCollisionShape(
                pb.GEOM_MESH, vertices=V.tolist(), indices=inv.astype(np.int32).ravel().tolist(),
                flags=pb.GEOM_FORCE_CONCAVE_TRIMESH, physicsClientId=cid)
            self.body = pb.createMultiBody(0.0, shape, basePosition=self.position.tolist(),
                                           baseOrientation=self.orientation.tolist(),
                                           physicsClientId=cid)
            pb.changeDynamics(self.body, -1, lateralFriction=self.friction, physicsClientId=cid)
        self.crops += 1
        self.crop_seconds += time.perf_counter() - t0

    def remove(self) -> None:
        if self.body is not None:
            try:
                self.pb.removeBody(self.body, physicsClientId=self.cid)
            except Exception:  # the client is gone
                pass
            self.body = None


def arm_part_intersections(pb, cid: int, body: int, links, mesh, position, orientation, *,
                           clearance: float = 0.0) -> list[tuple[int, float, np.ndarray]]:
    """Where the arm, as posed now in client ``cid``, meets the whole part.

    Exact on the whole part without loading it: only faces whose bounding sphere meets a
    link's bounding box (grown by ``clearance``) can touch that link; those faces are loaded as
    one temporary body and ``getClosestPoints`` measures each link against it.

    Parameters
    ----------
    links : sequence of int
        The arm's links to check (-1 is the base).
    mesh : Mesh
        The part, mesh frame.
    position, orientation : array
        The part's pose in the arm's base frame.
    clearance : float
        Report links closer than this (m); 0: only links that penetrate or touch.

    Returns
    -------
    list of (link, distance, point)
        Per offending link its signed distance to the part (m, negative: penetration) and the
        deepest point on the part (base frame), deepest first.
    """
    from meshdmp.rotations import quat_to_matrix_many

    R = quat_to_matrix_many(np.asarray(orientation, float))
    p = np.asarray(position, float)
    C = np.asarray(mesh.face_centroids) @ R.T + p
    rf = np.asarray(mesh.face_circumradii)
    near = np.zeros(len(C), bool)
    for j in links:
        lo, hi = (np.asarray(a) for a in pb.getAABB(body, j, physicsClientId=cid))
        lo, hi = lo - clearance, hi + clearance
        gap = np.maximum(0.0, np.maximum(lo - C, C - hi))
        near |= np.einsum("ij,ij->i", gap, gap) <= rf ** 2
    idx = np.flatnonzero(near)
    if len(idx) == 0:
        return []
    F = np.asarray(mesh.faces)[idx]
    used, inv = np.unique(F, return_inverse=True)
    shape = pb.createCollisionShape(
        pb.GEOM_MESH, vertices=np.asarray(mesh.vertices, float)[used].tolist(),
        indices=inv.astype(np.int32).ravel().tolist(), flags=pb.GEOM_FORCE_CONCAVE_TRIMESH,
        physicsClientId=cid)
    part = pb.createMultiBody(0.0, shape, basePosition=p.tolist(),
                              baseOrientation=np.asarray(orientation, float).tolist(),
                              physicsClientId=cid)
    try:
        pb.performCollisionDetection(physicsClientId=cid)
        out = []
        for j in links:
            pts = pb.getClosestPoints(body, part, clearance + 1e-4, linkIndexA=j,
                                      physicsClientId=cid)
            if pts:
                c = min(pts, key=lambda c: c[8])
                if c[8] <= clearance:
                    out.append((int(j), float(c[8]), np.asarray(c[6])))
        return sorted(out, key=lambda x: x[1])
    finally:
        pb.removeBody(part, physicsClientId=cid)


class StartPoseCollisionError(CollisionError):
    """The part meets the arm where it rests before moving; names the link."""


def start_pose_error(hits: list[tuple[str, float, np.ndarray]], q: np.ndarray) -> StartPoseCollisionError:
    """The error for an arm at rest at joint angles ``q`` (7,) (rad) that the part meets:
    ``hits`` from :func:`arm_part_intersections` as ``(link name, signed distance (m), point
    (base frame))``, deepest first (not empty)."""
    name, d, pt = hits[0]
    return StartPoseCollisionError(
        f"the part intersects the arm in its start pose: {name} "
        + (f"penetrates it by {-d * 1e3:.1f} mm" if d < 0 else "touches it")
        + f" near {np.round(pt, 3).tolist()} m (base frame)"
        + (f"; also {', '.join(h[0] for h in hits[1:])}" if len(hits) > 1 else "")
        + f"; joints {np.round(np.degrees(q), 1).tolist()} deg. The "
        "first physics step would explode: move the part (part_pose, or the cell's "
        "[parts] pose) or the plan's start")


def default_part_pose(mesh, front: float = 0.6, height: float = 0.3, yaw: float = -90.0) -> Pose:
    """Where to put ``mesh`` in front of the robot: its bounding box's centre ``front`` m along
    the base x axis, its top ``height`` m above the base, turned ``yaw`` degrees about z.

    The default turn lays the mesh's x axis (the long side of the built-in ``fender``) across
    in front of the robot (along the base's +y), so that a path along the part keeps its
    distance from the base (the elbow A4 nears its 120 deg limit closer than ~0.45 m, the arm
    stretches out beyond ~0.78 m), and so that the planner's first tool x axis (the world axis
    least aligned with the normal: mesh x on a part facing up) leaves A7 mid-range.
    """
    lo, hi = mesh.vertices.min(axis=0), mesh.vertices.max(axis=0)
    c = 0.5 * (lo + hi)
    a = math.radians(yaw)
    Rz = np.array([[math.cos(a), -math.sin(a), 0.0], [math.sin(a), math.cos(a), 0.0], [0.0, 0.0, 1.0]])
    p = np.array([front, 0.0, height - hi[2]]) - Rz @ np.array([c[0], c[1], 0.0])
    return Pose.of(p, [0.0, 0.0, math.sin(a / 2), math.cos(a / 2)])
