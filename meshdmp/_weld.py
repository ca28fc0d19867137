"""Welding: merge the vertices a file keeps apart that are one point of the surface (exact
duplicates, STL soups, OBJ UV seams), and undo the pinches only the weld made.

:func:`weld` merges vertices closer than a tolerance; :func:`weld_pinches` finds the welded
vertices whose faces form separate fans each of which was one vertex of the file (two sheets
of a shell touching at a point), so that the cleaning (:mod:`meshdmp._cleaning`, its steps
``weld`` and ``vertex-manifold``) keeps them apart.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from ._mesh_topology import group_rows, label_components

__all__ = ["WELD_CELL_CAP", "WELD_TOLERANCE", "weld", "weld_pinches"]

#: welding distance, as a fraction of the bounding-box diagonal
WELD_TOLERANCE = 1e-9
#: welding bins vertices into cubes of the welding distance; fuller cubes are collapsed
WELD_CELL_CAP = 64


def weld(V: np.ndarray, F: np.ndarray, vsrc: np.ndarray, tol: float):
    """Merge vertices closer than ``tol`` (transitively); the first of each group survives.

    Exact duplicates are merged by sorting; pairs of the remaining distinct
    vertices within ``tol`` are found with a k-d tree.  To keep that linear, the
    vertices are binned into cubes of side ``tol`` first: a cube holding more
    than ``WELD_CELL_CAP`` distinct vertices (a pathological cluster) is
    collapsed onto its first vertex before the search,
    so each vertex has a bounded number of neighbours within ``tol``.
    """
    n = len(V)
    exact, first = group_rows(V)  # exact duplicates first: a soup has many
    if tol > 0 and len(first) > 1:
        U = V[first]
        cells = np.floor((U - U.min(axis=0)) / tol).astype(np.int64)
        cell, first_in_cell = group_rows(cells)
        crowded = np.bincount(cell)[cell] > WELD_CELL_CAP
        node = np.where(crowded, first_in_cell[cell], np.arange(len(U)))
        active = np.flatnonzero(node == np.arange(len(U)))
        pairs = cKDTree(U[active]).query_pairs(r=tol, output_type="ndarray")
        if len(pairs) or crowded.any():
            _, joined = label_components(len(active), pairs[:, 0], pairs[:, 1])
            position = np.empty(len(U), dtype=np.int64)
            position[active] = np.arange(len(active))
            merged, keep = group_rows(joined[position[node]][:, None])
            exact, first = merged[exact], first[keep]
    if len(first) == n:
        return V, F, vsrc
    return V[first], exact[F], vsrc[first]


def weld_pinches(F: np.ndarray, F_file: np.ndarray, n: int, n_fans, fan_vertex, corner_fan):
    """Pinched vertices that only the weld made, and a vertex for each of their fans.

    A pinched vertex qualifies when each of its fans is exactly one vertex of the
    file: the file held the fans apart, each on its own vertex (two sheets of a
    shell touching at a point), and only the weld joined them.  Where a fan is
    itself put together from several file vertices (a polygon soup, a seam
    through the point) the file does not say which fans belong together, and
    the pinch stays (it is reported, or split by ``repair=True``).

    Parameters
    ----------
    F : (m, 3) faces after welding; F_file : (m, 3) the same faces in the file's vertex numbering
    n : number of vertices after welding
    n_fans, fan_vertex, corner_fan : from :func:`~meshdmp._manifold.vertex_fans`

    Returns
    -------
    corner_vertex : array of int64, shape (3m,) or None
        Vertex of each corner (``n + j`` for the j-th new vertex), None when no
        pinched vertex qualifies.
    copied : array of int64, shape (k,)
        The welded vertex each new vertex comes from.
    file_vertex : array of int64, shape (k,)
        The file vertex of each new vertex.
    """
    none = np.empty(0, dtype=np.int64)
    # distinct (fan, file vertex) pairs at pinched vertices
    corners = np.flatnonzero((n_fans[fan_vertex] > 1)[corner_fan])
    if not len(corners):
        return None, none, none
    pairs = np.unique(np.stack([corner_fan[corners], F_file.ravel()[corners]], axis=1), axis=0)
    fan_files = np.bincount(pairs[:, 0], minlength=len(fan_vertex))  # file vertices per fan
    one = fan_files == 1
    # a file vertex in two fans is a pinch of the file itself: its welded vertex never qualifies
    pinched_in_file = np.zeros(n, dtype=bool)
    _, first, file_fans = np.unique(pairs[:, 1], return_index=True, return_counts=True)
    pinched_in_file[fan_vertex[pairs[first[file_fans > 1], 0]]] = True
    fans_of = np.bincount(fan_vertex[one], minlength=n)
    ok = (fans_of == n_fans) & (n_fans > 1) & ~pinched_in_file
    if not ok.any():
        return None, none, none
    fans = np.flatnonzero(ok[fan_vertex])  # fan_vertex is sorted: a vertex's fans are consecutive
    extra = fans[np.r_[False, fan_vertex[fans[1:]] == fan_vertex[fans[:-1]]]]
    new_id = fan_vertex.copy()
    new_id[extra] = n + np.arange(len(extra))
    corner_vertex = new_id[corner_fan]
    file_of_fan = np.zeros(len(fan_vertex), dtype=np.int64)
    file_of_fan[pairs[:, 0]] = pairs[:, 1]
    return corner_vertex, fan_vertex[extra], file_of_fan[extra]
