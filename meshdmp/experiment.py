"""The set-ups and the measurements of the paper's experiments, on any mesh.

Used by ``meshdmp paper`` (:mod:`meshdmp.apps.paper`), the tests and the benchmarks, so that
all of them run the same cases and measure them the same way.

Conventions of the measurements:

* a *cycle* is one period of samples of a rollout whose period is a whole number of steps;
  cycle ``i`` (1-based) is ``positions[(i-1) n : i n]``;
* the *orbit radius* of a cycle is the largest geodesic distance ``||Log_y(g)||`` from the
  centre over (a subsample of) the cycle; the orbit's *extents* are the half-widths of
  ``Log_g(y)`` along the pattern's axis ``e1`` (centre -> start) and across it;
* centres are put at a face's centroid, not on a vertex (:func:`face_centre_near`): at a cone
  vertex (angle deficit) the centre frame transported to ``y`` depends on which side of the
  vertex the geodesic passes, and the orbit then wanders by about 0.5-1 % of its size from
  cycle to cycle (measured on the bunny: ``meshdmp paper --only fig2`` shows both).

The set-ups: a skill taught on the built-in plane (:func:`plane_skill`), starts at a geodesic
distance from a centre (:func:`start_at_distance`), the places on the scanned car panel and on
the built-in fender where the paper's §IV-B runs happen, and the tool's orientation set-points
as the server plans them (:func:`tool_orientations`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from meshdmp.mesh import Mesh
from meshdmp.surface_point import SurfacePoint

__all__ = [
    "FENDER_CLEAN",
    "FENDER_FIXED",
    "FENDER_MOVE",
    "IIWA_CIRCLE",
    "IIWA_MOVE",
    "cycle_rms",
    "cycles",
    "face_centre_near",
    "fender_point",
    "logs_between",
    "orbit_extents",
    "orbit_radius",
    "plane_skill",
    "start_at_distance",
    "stuck_steps",
    "surface_offset",
    "tool_orientations",
]


# ------------------------------------------------------------------ measurements
def cycles(positions: np.ndarray, period: float, dt: float) -> np.ndarray:
    """Whole cycles of a rollout, shape ``(n_cycles, steps_per_cycle, 3)``.

    Raises
    ------
    ValueError
        ``period`` is not a whole number of steps ``dt``.
    """
    n = period / dt
    if abs(n - round(n)) > 1e-6 * n:
        raise ValueError(f"period {period} s is not a whole number of steps of {dt} s")
    n = int(round(n))
    P = np.asarray(positions, dtype=float)
    k = len(P) // n
    return P[: k * n].reshape(k, n, P.shape[1])


def cycle_rms(positions: np.ndarray, period: float, dt: float, i: int, j: int) -> float:
    """RMS distance between cycle ``i`` and cycle ``j`` (1-based), sample by sample (same phase)."""
    C = cycles(positions, period, dt)
    if max(i, j) > len(C):
        raise ValueError(f"cycle {max(i, j)} asked for, the rollout holds {len(C)} whole cycles")
    return float(np.sqrt(np.mean(np.sum((C[i - 1] - C[j - 1]) ** 2, axis=1))))


def logs_between(mesh: Mesh, y, g: SurfacePoint) -> tuple[np.ndarray, np.ndarray]:
    """``Log_y(g)`` (tangent at y) and ``Log_g(y)`` (tangent at g) for a surface point y."""
    y = mesh.surface_point(y)
    v = mesh.log(y, g)
    # Log_g(y) is minus the geodesic's (parallel) tangent carried from y to g
    return v, -mesh.transport(y, g, v)


def orbit_radius(mesh: Mesh, positions: np.ndarray, centre, n_samples: int = 120) -> float:
    """Largest geodesic distance from ``centre`` over ``positions`` (subsampled to ``n_samples``)."""
    g = mesh.surface_point(centre)
    P = np.asarray(positions, dtype=float)
    idx = np.unique(np.linspace(0, len(P) - 1, min(n_samples, len(P))).round().astype(int))
    return float(max(np.linalg.norm(mesh.log(mesh.surface_point(p), g)) for p in P[idx]))


def orbit_extents(mesh: Mesh, positions: np.ndarray, centre, axis, n_samples: int = 120,
                  centres: np.ndarray | None = None) -> tuple[float, float]:
    """Half-extents of ``Log_g(y)`` along ``axis`` (projected into ``T_g``) and across it.

    ``centres`` (same length as ``positions``): a moving centre; its own motion
    ``Log_g(c_k)`` is subtracted sample by sample (first order in the travel).

    Returns
    -------
    along, across : float
        For a figure-8 ``(a cos wt, a/2 sin 2wt)``: ``(a, a/2)``; for an ellipse
        of semi-axes ``a, b`` started on its major axis: ``(a, b)``.
    """
    g = mesh.surface_point(centre)
    n = mesh.normal(g)
    e1 = np.asarray(axis, dtype=float) - (np.asarray(axis, dtype=float) @ n) * n
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)
    P = np.asarray(positions, dtype=float)
    idx = np.unique(np.linspace(0, len(P) - 1, min(n_samples, len(P))).round().astype(int))
    U = np.array([logs_between(mesh, P[k], g)[1] for k in idx])
    if centres is not None:
        U -= np.array([logs_between(mesh, centres[k], g)[1] for k in idx])
    u, w = U @ e1, U @ e2
    return float((u.max() - u.min()) / 2), float((w.max() - w.min()) / 2)


def surface_offset(mesh: Mesh, positions: np.ndarray) -> float:
    """Largest distance from ``positions`` (k, 3) to the mesh surface."""
    return float(mesh.project_many(np.asarray(positions, dtype=float))[3].max())


def face_centre_near(mesh: Mesh, point) -> SurfacePoint:
    """The centroid of the face nearest ``point``: a centre inside a face, never on a vertex."""
    p = mesh.project(point)
    return mesh.point(p.face, np.full(3, 1.0 / 3.0))


def start_at_distance(mesh: Mesh, centre, distance: float, direction) -> SurfacePoint:
    """The point at geodesic ``distance`` from ``centre`` along ``direction``
    (projected into the tangent plane at the centre): ``Exp_g(distance * d)``."""
    g = mesh.surface_point(centre)
    n = mesh.normal(g)
    d = np.asarray(direction, dtype=float)
    d = d - (d @ n) * n
    if np.linalg.norm(d) < 1e-12:
        raise ValueError("direction is normal to the surface at the centre: choose a tangent one")
    return mesh.exp(g, distance * d / np.linalg.norm(d))


def stuck_steps(traj) -> int:
    """Steps flagged on the boundary that did not move at all (the point is trapped)."""
    step = np.linalg.norm(np.diff(traj.positions, axis=0), axis=1)
    return int(np.count_nonzero(traj.hit_boundary[:-1] & (step == 0.0)))


# ------------------------------------------------------------------ set-ups
def plane_skill(shape: str = "figure8", alpha: float = 22.0, frame: str = "centre", dt: float = 0.001,
                period: float = 2.0, amplitude: float = 1.0, ratio: float = 4.0):
    """A skill learned on the built-in plane: a figure-8 of ``amplitude`` or an ellipse
    of semi-axes ``amplitude`` and ``amplitude / ratio``, centred at the origin.

    Returns
    -------
    skill : MeshDMP
    plane : Mesh
    t : (n,) s, X : (n, 3) the demonstration
    """
    from meshdmp import surfaces
    from meshdmp.dmp import MeshDMP

    plane = surfaces.plane()
    t = np.arange(0.0, period, dt)
    if shape == "figure8":
        uv = surfaces.figure8(t, period, amplitude)
    elif shape == "ellipse":
        uv = surfaces.ellipse(t, period, amplitude, ratio)
    else:
        raise ValueError(f"shape must be 'figure8' or 'ellipse', got {shape!r}")
    X = np.column_stack([uv, np.zeros(len(t))])
    skill = MeshDMP(n_basis=20, alpha=alpha, frame=frame).fit(plane, t, X, centre=np.zeros(3))
    return skill, plane, t, X


# the scanned car panel (../shared/meshes/bench/noether_raw_mesh.ply; meshdmp paper --only fender)
#: centre of the fixed-centre run (next to the panel's crest), and the moving centre's ends, xy in metres
FENDER_FIXED = (0.0, 1.0)
FENDER_CLEAN = (0.2, 0.9)
FENDER_MOVE = ((0.3, 0.85), (-0.4, 0.85))


def fender_point(mesh: Mesh, xy) -> SurfacePoint:
    """The centroid of the face whose centroid is nearest ``xy`` seen from above (+z)."""
    C = mesh.face_centroids
    return mesh.point(int(np.argmin(np.linalg.norm(C[:, :2] - np.asarray(xy), axis=1))), np.full(3, 1.0 / 3.0))


# the built-in fender in front of the iiwa14 (meshdmp paper --only iiwa_fender)
#: the moving-centre run's circle (radius m, period s) and centre ends on the built-in fender (m)
IIWA_CIRCLE = (0.03, 2.0)
IIWA_MOVE = ((-0.12, -0.05), (0.12, 0.05))


def tool_orientations(mesh: Mesh, traj: Any, robot: Any, dt: float = 0.001) -> np.ndarray:
    """Orientation set-points (n, 4) of ``traj`` as the server plans them (the smooth normal
    field, :func:`~meshdmp.orientation.orientation_setpoints`), started at the arm's tool
    orientation carried onto the first normal (no turn at the start)."""
    from meshdmp.orientation import orientation_setpoints

    normals = mesh.smooth_normals(traj.faces, traj.bary)
    return orientation_setpoints(traj.positions, normals, dt,
                                 initial=robot.tool_orientation_at(normals[0]))
