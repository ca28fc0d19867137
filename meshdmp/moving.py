"""The centre of a rollout: fixed, or moving every step (paper §IV-B/C).

A moving centre ``g(t)`` is served by *anchors*: centres every ``spacing`` along
the centre's path, each with its geodesic structure from the mesh's cache.  At a
step whose centre ``g_k`` lies near anchor ``a``::

    Log_y(g_k)  ~=  Log_y(a) + P_{a->y}( Log_a(g_k) )

a first-order correction that is exact on developable surfaces and whose error
on curved ones grows with ``|Log_a(g_k)| * |Log_y(a)| * curvature`` (measured in
``tests/benchmarks/bench_moving_centre.py`` against the log map computed from
scratch).  The forcing frame ``E`` is parallel-transported from anchor to anchor
along the centre's path, so the pattern does not spin as the centre travels.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from . import _exp_map
from . import _rollout_fast
from .errors import GeodesicError, SkillError
from .geodesic import pack
from .mesh import Mesh
from .surface_point import SurfacePoint


#: barycentric share by which a centre on a vertex or an edge is moved into its face
INTO_FACE = 1e-4
#: default anchor spacing of a moving centre, as a fraction of the pattern radius as run
ANCHOR_SPACING = 0.25

__all__ = ["ANCHOR_SPACING", "INTO_FACE", "CentreTrack", "FittedPattern", "into_face", "pattern_radius"]


class FittedPattern(Protocol):
    """What the centre of a rollout reads of a fitted skill (a :class:`meshdmp.dmp.MeshDMP`)."""

    centre_: np.ndarray  # (3,) the demonstration's centre
    start_: np.ndarray  # (3,) the demonstration's first sample
    extent_: float  # largest centre distance of the demonstration / its reference radius
    reference_radius_: float
    reference_phase_: float



def pattern_radius(skill: FittedPattern, centre, start=None, scale: float | None = None) -> float:
    """The pattern radius ``r`` a rollout will run at (mesh units), before it starts.

    ``scale x`` the skill's reference radius when ``scale`` is given; else the
    start's straight-line distance from ``centre`` (a lower bound of the
    geodesic amplitude ``||Log_start(g)||`` the rollout uses, close to it at the
    scale of a pattern); without a ``start``, the demonstration's start (or,
    for a demonstration that starts at its centre, the reference radius: the
    rollout then keeps the learned size).  The size the skill was *taught* at
    never enters otherwise: a skill taught at 1 m and run at 4.5 cm plans
    for 4.5 cm.

    Parameters
    ----------
    skill : FittedPattern
        A fitted skill (:class:`meshdmp.dmp.MeshDMP`).
    centre : array, shape (3,)
        The (first) centre's position.
    start : point or SurfacePoint, optional
    scale : float, optional
        The rollout's amplitude override.
    """
    if scale is not None:
        return float(scale) * float(skill.reference_radius_)
    if start is None:
        if skill.reference_phase_ != 0.0:
            return float(skill.reference_radius_)
        start = skill.start_
    sp = np.asarray(getattr(start, "position", start), dtype=float)
    return float(np.linalg.norm(sp - np.asarray(centre, dtype=float)))


def into_face(mesh: Mesh, p: SurfacePoint) -> SurfacePoint:
    """``p`` if it lies inside its face or where the faces around it are coplanar,
    else moved ``INTO_FACE`` towards its face's centroid.

    At a cone vertex (angle deficit) the centre frame carried to ``y`` depends on
    which side of the vertex the geodesic passes, and an orbit through its centre
    then wanders by up to ~1 % of its size per cycle (measured on the bunny;
    less on a folded edge); a hair inside the face it is periodic to round-off
    (``tests/unit/test_dmp_generalisation.py``).  On a flat neighbourhood nothing
    changes, so a plane keeps the exact Euclidean DMP.
    """
    b = np.asarray(p.bary)
    on = b <= INTO_FACE / 3
    if not on.any():
        return p
    F = mesh.faces
    if on.sum() >= 2:  # a vertex: every face of its fan
        around = np.flatnonzero((F == F[p.face, int(np.argmax(b))]).any(axis=1))
    else:  # an edge: the face across it
        across = mesh.adjacency[p.face, int(np.argmax(on))]
        around = np.array([p.face] + ([int(across)] if across >= 0 else []))
    N = mesh.face_normals[around]
    if np.all(N @ mesh.face_normals[p.face] >= 1.0 - 1e-12):
        return p
    return mesh.point(p.face, (1.0 - INTO_FACE) * b + INTO_FACE / 3)


@dataclass
class CentreTrack:
    """The centre ``g`` of a rollout: one anchor for a fixed centre, anchors along the path of
    a moving one (module docstring), with the geodesic structures they need in the mesh's
    cache.  Made by :meth:`create`; ``point(k)``, ``log(k, y)`` and ``frame(k, E0)`` answer
    step ``k``.
    """

    mesh: Mesh
    centres: list  # SurfacePoint per anchor
    anchor_of_step: np.ndarray | None  # (n_steps,) anchor index, None for a fixed centre
    offsets: np.ndarray | None  # (n_steps, 3): Log_anchor(g_k) in T_anchor
    step_points: tuple | None  # (faces, bary, positions) of g_k
    frames_R: list  # (3,3) transport from anchor 0's plane to anchor i's plane
    radius: float
    spacing: float | None = None  # anchor spacing along the path (None for a fixed centre)

    @classmethod
    def create(cls, mesh: Mesh, skill: FittedPattern, centre, n_steps: int, dt: float,
               spacing: float | None = None, start=None, scale: float | None = None) -> "CentreTrack":
        """The centre of a rollout and the geodesic structures it needs.

        ``centre``: a point or :class:`SurfacePoint` (fixed; default the skill's), or a
        callable ``g(t)`` (seconds -> (3,), or an array of times (n,) -> (n, 3)): moving.

        The working radius (``1.5 x`` the pattern's extent plus four mean edges; a
        query farther out grows the structure) and the anchor ``spacing`` (default
        a quarter of the pattern radius, at least two mean edges) come from the
        pattern radius *as run* (:func:`pattern_radius`), never the taught size.
        """
        if centre is None:
            centre = skill.centre_
        c0 = np.asarray(centre(0.0) if callable(centre) else getattr(centre, "position", centre), dtype=float)
        rho = pattern_radius(skill, c0, start, scale)
        radius = 1.5 * skill.extent_ * rho + 4 * mesh.mean_edge_length
        if not callable(centre):
            g = into_face(mesh, mesh.surface_point(centre))
            mesh.cache.get(g, radius)
            return cls(mesh, [g], None, None, None, [np.eye(3)], radius)
        t = np.arange(n_steps) * dt
        G = _evaluate_centre(centre, t)
        faces, bary, P, dist = mesh.project_many(G)
        if dist.max() > mesh.offset_tolerance:
            k = int(np.argmax(dist))
            raise SkillError(f"the moving centre leaves the surface at t = {t[k]:.3f} s ({dist[k]:.3g} away)")
        if spacing is None:
            spacing = max(ANCHOR_SPACING * rho, 2 * mesh.mean_edge_length)
        # anchors every `spacing` of arc length along the centre's path
        seg = np.linalg.norm(np.diff(P, axis=0), axis=1)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        anchor_idx = [0]
        for k in range(1, n_steps):
            if s[k] - s[anchor_idx[-1]] >= spacing:
                anchor_idx.append(k)
        anchors = [into_face(mesh, SurfacePoint(int(faces[i]), bary[i], P[i])) for i in anchor_idx]
        # each step uses the anchor nearest along the path
        ai = np.asarray(anchor_idx)
        mid = (s[ai[:-1]] + s[ai[1:]]) / 2 if len(ai) > 1 else np.array([])
        anchor_of_step = np.searchsorted(mid, s, side="right")
        structs = [mesh.cache.get(a, radius) for a in anchors]
        offsets = np.zeros((n_steps, 3))
        missed = _rollout_fast.centre_offsets(
            _rollout_fast.mesh_arrays(mesh), pack(structs), np.array([a.face for a in anchors], dtype=np.int64),
            np.array([a.position for a in anchors]), np.asarray(anchor_of_step, dtype=np.int64),
            np.asarray(faces, dtype=np.int64), bary, P, offsets,
        )
        if missed:
            raise GeodesicError(f"{missed} steps of the moving centre lie beyond their anchor's geodesic structure")
        frames_R = [np.eye(3)]
        for i in range(1, len(anchors)):
            p, q = anchors[i - 1], anchors[i]
            frames_R.append(mesh.log_and_transport(p, q, path="chord")[1] @ frames_R[-1])
        return cls(mesh, anchors, anchor_of_step, offsets, (faces, bary, P), frames_R, radius, spacing)

    # ---------------------------------------------------------------- queries
    def point(self, k: int) -> SurfacePoint:
        if self.anchor_of_step is None:
            return self.centres[0]
        assert self.step_points is not None  # a moving centre has them
        f, b, P = self.step_points
        return SurfacePoint(int(f[k]), b[k], P[k])

    def log(self, k: int, y: SurfacePoint) -> tuple[np.ndarray, np.ndarray]:
        """``Log_y(g_k)`` and the transport ``T_y -> T_anchor`` (3, 3)."""
        i = 0 if self.anchor_of_step is None else int(self.anchor_of_step[k])
        a = self.centres[i]
        L, R = self.mesh.log_and_transport(y, a)
        if self.offsets is not None:  # a moving centre: the step's offset from its anchor
            L = L + _exp_map.mtv3(R, self.offsets[k])
        return L, R

    def frame(self, k: int, E0: np.ndarray) -> np.ndarray:
        """The forcing frame at the anchor of step ``k``, (3, 2)."""
        if self.anchor_of_step is None:
            return E0
        i = int(self.anchor_of_step[k])
        n = self.mesh.face_normals[self.centres[i].face]
        E = self.frames_R[i] @ E0
        E = E - np.outer(n, n @ E)
        return E / np.linalg.norm(E, axis=0, keepdims=True)


def _evaluate_centre(centre, t: np.ndarray) -> np.ndarray:
    """``centre(t)`` for every step, (n, 3): one vectorised call when the callable
    accepts an array of times and returns (n, 3), else one call per step."""
    try:
        with np.errstate(all="ignore"):
            G = np.asarray(centre(t), dtype=float)
        if G.shape == (len(t), 3):
            return G
    except Exception:  # not vectorised: fall back to scalar calls below
        pass
    try:
        return np.array([np.asarray(centre(float(tk)), dtype=float).reshape(3) for tk in t])
    except Exception as exc:  # a user's callable: say what went wrong
        raise SkillError(f"the centre callable failed: {exc!r}") from None
