"""Small meshes with known answers for the cleaning tests (tests/unit/test_cleaning*.py,
test_weld.py, test_manifold.py, test_winding.py, test_hole_filling.py, test_mesh_report.py):
a tetrahedron, an icosphere, a band (a Moebius strip when twisted), a strip of squares
touching at a point, a sphere with holes; and two checks of a result's winding."""

from __future__ import annotations

import numpy as np
import trimesh



def tetrahedron(scale: float = 1.0, offset=(0.0, 0.0, 0.0)):
    V = scale * np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float) + offset
    F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])  # outward
    return V, F


def icosphere(subdivisions: int = 2):
    s = trimesh.creation.icosphere(subdivisions=subdivisions)
    return np.array(s.vertices), np.array(s.faces)


def band(n: int = 24, twist: bool = False, R: float = 2.0, w: float = 0.4):
    """A band of ``2n`` triangles around a circle: a Moebius strip if ``twist``, else a cylinder."""
    theta = 2 * np.pi * np.arange(n) / n
    half = theta / 2 if twist else np.zeros(n)

    def point(s):
        r = R + s * np.cos(half)
        return np.stack([r * np.cos(theta), r * np.sin(theta), s * np.sin(half)], axis=1)

    V = np.vstack([point(+w), point(-w)])  # a_k = k, b_k = n + k
    a, b = np.arange(n), n + np.arange(n)
    a1, b1 = np.roll(a, -1), np.roll(b, -1)
    if twist:  # after a half turn, a_n is b_0 and b_n is a_0
        a1[-1], b1[-1] = b[0], a[0]
    F = np.vstack([np.stack([a, b, a1], 1), np.stack([b, b1, a1], 1)])
    return V, F


def assert_consistent(F: np.ndarray) -> None:
    """Every edge with two faces is traversed once in each direction."""
    he = F[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    assert len(np.unique(he, axis=0)) == len(he), "a directed edge twice: inconsistent winding"


def signed_volume(V, F) -> float:
    return float(np.einsum("ij,ij->i", V[F[:, 0]], np.cross(V[F[:, 1]], V[F[:, 2]])).sum() / 6)


#: a strip of seven unit squares around a missing centre square whose two ends, squares (1, 0)
#: and (0, 1), touch at the point (1, 1) only
STRIP = [(1, 0), (2, 0), (2, 1), (2, 2), (1, 2), (0, 2), (0, 1)]


def square_strip(squares=STRIP, apart=((1, 1), 0), soup: bool = False):
    """Unit squares (two triangles each) on an integer grid, sharing the vertices of common grid
    points, except that the squares listed from index ``apart[1]`` on get their own vertex at the
    grid point ``apart[0]``; ``soup``: every triangle its own three vertices.

    Returns V (n, 3), F (m, 3).
    """
    ids: dict = {}
    V, F = [], []

    def vertex(x, y, k):
        key = (x, y, k >= apart[1] if (x, y) == apart[0] else False)
        if soup or key not in ids:
            ids[key] = len(V)
            V.append((x, y, 0.0))
        return ids[key] if not soup else len(V) - 1

    for k, (i, j) in enumerate(squares):
        for tri in (((i, j), (i + 1, j), (i + 1, j + 1)), ((i, j), (i + 1, j + 1), (i, j + 1))):
            F.append([vertex(x, y, k) for x, y in tri])
    return np.array(V, float), np.array(F)


def sphere_with_holes(subdivisions: int = 5):
    """An icosphere with a small hole (the faces around vertex 0: a ring of 5 edges, perimeter
    about 4.4 mean edges) and a large one (a polar cap: a real opening)."""
    V, F = icosphere(subdivisions)
    ring = (F == 0).any(axis=1)
    c = V[F].mean(axis=1)
    cap = c[:, 2] > 0.8
    assert not (ring & cap).any()
    return V, F[~(ring | cap)], V, F, ring, cap
