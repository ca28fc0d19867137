"""Array topology of a triangle mesh, shared by the cleaning steps (:mod:`meshdmp._cleaning`).

Face geometry (scaled normals, areas), grouping of equal rows, the undirected edges of a face
array with its half-edges (:class:`Edges`), connected components of a graph given as index
pairs, dropping unreferenced vertices, and the boundary loops of a manifold mesh.  Half-edge
``h = 3 f + k`` runs from ``F[f, k]`` to ``F[f, (k + 1) % 3]``; corner ``3 f + k`` is vertex
``F[f, k]`` of face ``f``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

__all__ = [
    "Edges",
    "boundary_loops",
    "drop_unreferenced",
    "edge_topology",
    "face_areas",
    "face_geometry",
    "group_rows",
    "half_edge_ends",
    "label_components",
]


def face_geometry(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Face normals scaled by twice the area, shape (m, 3), and longest squared edge (m,)."""
    p0, p1, p2 = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    cross = np.cross(p1 - p0, p2 - p0)
    e2 = np.stack(
        [((p1 - p0) ** 2).sum(1), ((p2 - p1) ** 2).sum(1), ((p0 - p2) ** 2).sum(1)], axis=1
    )
    return cross, e2.max(axis=1)


def face_areas(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    return 0.5 * np.linalg.norm(face_geometry(V, F)[0], axis=1)


def group_rows(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Group equal rows, numbering groups in order of first occurrence.

    Parameters
    ----------
    rows : array, shape (n, k)

    Returns
    -------
    group : array of int64, shape (n,)
        Group of each row, ``0..g-1`` in order of first occurrence.
    first : array of int64, shape (g,)
        Index of the first row of each group (increasing).
    """
    order = np.lexsort(rows.T[::-1])
    srt = rows[order]
    new = np.r_[True, (srt[1:] != srt[:-1]).any(axis=1)]
    first = order[new]  # lexsort is stable: the lowest index of each group
    rank = np.empty(len(first), dtype=np.int64)
    by_first = np.argsort(first)
    rank[by_first] = np.arange(len(first))
    group = np.empty(len(rows), dtype=np.int64)
    group[order] = rank[np.cumsum(new) - 1]
    return group, first[by_first]


class Edges(NamedTuple):
    """Undirected edges of a face array and how its half-edges map onto them.

    Half-edge ``h = 3 f + k`` runs from ``F[f, k]`` to ``F[f, (k + 1) % 3]``.
    """

    edges: np.ndarray  # (E, 2) vertex pairs, lo < hi
    counts: np.ndarray  # (E,) faces per edge
    order: np.ndarray  # (3m,) half-edges sorted by edge
    starts: np.ndarray  # (E,) first position of each edge in ``order``
    h1: np.ndarray  # (I,) first half-edge of each edge with exactly two faces
    h2: np.ndarray  # (I,) second half-edge of it


def edge_topology(F: np.ndarray, n: int) -> Edges:
    he = F[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    lo = np.minimum(he[:, 0], he[:, 1])
    hi = np.maximum(he[:, 0], he[:, 1])
    key = lo * np.int64(n) + hi
    order = np.argsort(key)
    ks = key[order]
    starts = np.flatnonzero(np.r_[True, ks[1:] != ks[:-1]])
    counts = np.diff(np.r_[starts, len(ks)])
    first = order[starts]
    edges = np.stack([lo[first], hi[first]], axis=1)
    two = starts[counts == 2]
    return Edges(edges, counts, order, starts, order[two], order[two + 1])


def half_edge_ends(F: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Corner ids (``3 f + k``) at the start and the end of half-edges ``h``."""
    return h, 3 * (h // 3) + (h % 3 + 1) % 3


def drop_unreferenced(V: np.ndarray, F: np.ndarray, vsrc: np.ndarray):
    """Drop unreferenced vertices; returns V, F, vsrc and how many were dropped."""
    used = np.zeros(len(V), dtype=bool)
    used[F.ravel()] = True
    if used.all():
        return V, F, vsrc, 0
    new = np.cumsum(used) - 1
    return V[used], new[F], vsrc[used], int(len(V) - used.sum())


def label_components(m: int, a: np.ndarray, b: np.ndarray) -> tuple[int, np.ndarray]:
    """Connected components of the graph on ``m`` nodes with edges ``a[i] - b[i]``: their
    number and each node's label."""
    graph = sparse.coo_matrix((np.ones(len(a), dtype=np.int8), (a, b)), shape=(m, m)).tocsr()
    return csgraph.connected_components(graph, directed=False)


def boundary_loops(F: np.ndarray, E: Edges) -> list[np.ndarray]:
    """The boundary loops of a vertex-manifold, consistently oriented mesh.

    Each loop lists its vertices in the direction of the boundary half-edges
    (``loop[i] -> loop[i + 1]`` is a half-edge of an existing face).
    """
    h = E.order[E.starts[E.counts == 1]]
    s, e = half_edge_ends(F, h)
    Fr = F.ravel()
    nxt = dict(zip(Fr[s].tolist(), Fr[e].tolist()))  # one outgoing boundary half-edge per vertex
    loops, seen = [], set()
    for v in Fr[s].tolist():
        if v in seen:
            continue
        loop = [v]
        seen.add(v)
        w = nxt[v]
        while w != v:
            loop.append(w)
            seen.add(w)
            w = nxt[w]
        loops.append(np.array(loop, dtype=np.int64))
    return loops
