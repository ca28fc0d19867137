"""Picking a point on a mesh with a ray (a click in a 3-D view).

The operator's page (:mod:`meshdmp.client.gui`) turns a click into a ray from the
camera; :func:`first_hit` finds where that ray first meets the surface.
"""

from __future__ import annotations

import numpy as np

from .mesh import Mesh
from .surface_point import SurfacePoint

__all__ = ["first_hit"]


def first_hit(mesh: Mesh, origin, direction, *, eps: float = 1e-12) -> SurfacePoint | None:
    """The first point where the ray ``origin + s * direction`` (s >= 0) meets ``mesh``.

    Möller–Trumbore over every face at once (both sides of each face count: an open
    part is clicked from either side).

    Parameters
    ----------
    mesh : Mesh
    origin, direction : array, shape (3,)
        Ray in the mesh's coordinates; ``direction`` need not be unit length.
    eps : float
        Parallel-ray tolerance, relative to ``|direction|`` and the face's size.

    Returns
    -------
    SurfacePoint or None
        The hit (face, barycentric coordinates, position), or None when the ray misses.
    """
    o = np.asarray(origin, dtype=np.float64).reshape(3)
    d = np.asarray(direction, dtype=np.float64).reshape(3)
    if not (np.isfinite(o).all() and np.isfinite(d).all()) or not d.any():
        return None
    V, F = mesh.vertices, mesh.faces
    a = V[F[:, 0]]
    e1 = V[F[:, 1]] - a
    e2 = V[F[:, 2]] - a
    p = np.cross(d, e2)
    det = np.einsum("ij,ij->i", e1, p)
    scale = np.linalg.norm(d) * np.linalg.norm(e1, axis=1) * np.linalg.norm(e2, axis=1)
    ok = np.abs(det) > eps * np.maximum(scale, 1e-300)
    inv = np.zeros_like(det)
    inv[ok] = 1.0 / det[ok]
    s = o - a
    u = np.einsum("ij,ij->i", s, p) * inv
    q = np.cross(s, e1)
    v = (q @ d) * inv
    t = np.einsum("ij,ij->i", e2, q) * inv
    hit = ok & (u >= 0.0) & (v >= 0.0) & (u + v <= 1.0) & (t >= 0.0)
    if not hit.any():
        return None
    idx = np.flatnonzero(hit)
    k = int(idx[np.argmin(t[idx])])
    return mesh.point(k, np.array([1.0 - u[k] - v[k], u[k], v[k]]))
