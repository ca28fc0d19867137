"""A point on a triangle mesh: a face and barycentric coordinates in it (paper §III-A).

The value every operator of :class:`meshdmp.mesh.Mesh` takes and returns, and the key of the
geodesic structures of :mod:`meshdmp.geodesic`; a module of its own so that both can use it
without importing each other.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["SurfacePoint"]


@dataclass(frozen=True)
class SurfacePoint:
    """A point on the mesh: ``face`` index and barycentric coordinates ``bary`` (3,).

    Attributes
    ----------
    position : array, shape (3,)
        Cartesian position.
    distance : float
        For a projected point, the distance from the query point to the surface.
    hit_boundary : bool
        For the result of :meth:`Mesh.exp`, whether the walk was stopped by the
        mesh boundary (the point then lies on the boundary edge).
    """

    face: int
    bary: np.ndarray
    position: np.ndarray
    distance: float = 0.0
    hit_boundary: bool = False
    travelled: float = field(default=np.nan, compare=False)

    def __repr__(self) -> str:
        p = np.array2string(np.asarray(self.position), precision=5)
        return f"SurfacePoint(face={self.face}, position={p}{', hit_boundary' if self.hit_boundary else ''})"
