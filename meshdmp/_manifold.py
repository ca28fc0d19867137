"""What keeps a face array from being a manifold surface, found and repaired: degenerate and
duplicate faces, edges in more than two faces, and pinched vertices (the faces around a vertex
forming several fans).

Used by the cleaning's steps ``degenerate``, ``edge-manifold`` and ``vertex-manifold``
(:mod:`meshdmp._cleaning`).
"""

from __future__ import annotations

import numpy as np

from ._mesh_topology import Edges, face_geometry, group_rows, half_edge_ends, label_components

__all__ = [
    "DEGENERATE_HEIGHT",
    "SPLIT_OFFSET",
    "degenerate_faces",
    "duplicate_faces",
    "nonmanifold_drop",
    "split_pinched",
    "vertex_fans",
]

#: a face whose height is below this fraction of its longest edge has zero area
DEGENERATE_HEIGHT = 1e-12
#: a copy made by splitting a pinched vertex moves this fraction of the diagonal into its fan
SPLIT_OFFSET = 1e-6


def degenerate_faces(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Masks of faces with a repeated vertex index, and of faces with zero area."""
    repeated = (F[:, 0] == F[:, 1]) | (F[:, 1] == F[:, 2]) | (F[:, 2] == F[:, 0])
    cross, longest2 = face_geometry(V, F)
    flat = np.linalg.norm(cross, axis=1) <= DEGENERATE_HEIGHT * longest2
    return repeated, flat & ~repeated


def duplicate_faces(F: np.ndarray) -> np.ndarray:
    """Mask of faces whose vertex set already appeared in an earlier face."""
    _, first = group_rows(np.sort(F, axis=1))
    dup = np.ones(len(F), dtype=bool)
    dup[first] = False
    return dup


def nonmanifold_drop(V: np.ndarray, F: np.ndarray, E: Edges) -> tuple[np.ndarray, int]:
    """Faces to drop so no edge has more than two faces, and how many edges that fixes.

    On each edge with ``c > 2`` faces, keep the pair that agrees best: among the
    pairs that run the edge in opposite directions (consistent winding, if any),
    the one whose half-planes about the edge are closest to opposite (the
    smoothest continuation); drop the rest.
    """
    bad = np.flatnonzero(E.counts > 2)
    drop = []
    Fr = F.ravel()
    for c in np.unique(E.counts[bad]):
        sel = bad[E.counts[bad] == c]
        H = E.order[E.starts[sel][:, None] + np.arange(c)]  # (g, c) half-edges
        faces = H // 3
        opposite = Fr[3 * faces + (H % 3 + 2) % 3]
        lo, hi = E.edges[sel, 0], E.edges[sel, 1]
        d = V[hi] - V[lo]
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        w = V[opposite] - V[lo][:, None, :]
        u = w - np.einsum("gcd,gd->gc", w, d)[:, :, None] * d[:, None, :]
        u /= np.maximum(np.linalg.norm(u, axis=2, keepdims=True), 1e-300)
        dots = np.einsum("gid,gjd->gij", u, u)
        start = Fr[H]  # a pair agrees in winding when it runs the edge both ways
        dots += 2.0 * (start[:, :, None] == start[:, None, :])
        dots[:, np.arange(c), np.arange(c)] = np.inf
        best = np.argmin(dots.reshape(len(sel), -1), axis=1)
        keep = np.zeros((len(sel), c), dtype=bool)
        keep[np.arange(len(sel)), best // c] = True
        keep[np.arange(len(sel)), best % c] = True
        drop.append(faces[~keep])
    return np.unique(np.concatenate(drop)), len(bad)


def vertex_fans(F: np.ndarray, E: Edges, n: int):
    """Fans of faces around each vertex (needs every edge in at most two faces).

    Corners ``3 f + k`` of one vertex are joined when their faces share an edge
    at that vertex; each connected group of corners is a fan.

    Returns ``(n_fans (n,), fan_key (n_fan_total,) sorted, corner_fan (3m,))``
    where ``fan_key = vertex * n_groups + group`` and ``corner_fan`` indexes it.
    """
    Fr = F.ravel()
    s1, e1 = half_edge_ends(F, E.h1)
    s2, e2 = half_edge_ends(F, E.h2)
    opposite = Fr[s1] == Fr[e2]  # consistently wound pair
    a = np.concatenate([s1, e1])
    b = np.concatenate([np.where(opposite, e2, s2), np.where(opposite, s2, e2)])
    n_groups, group = label_components(len(Fr), a, b)
    key = Fr * np.int64(n_groups) + group
    fan_key, corner_fan = np.unique(key, return_inverse=True)
    n_fans = np.bincount(fan_key // n_groups, minlength=n)
    return n_fans, fan_key // n_groups, corner_fan.ravel()


def split_pinched(V, F, vsrc, fan_vertex, corner_fan, step: float):
    """One vertex per fan: the first fan keeps the index, the others get new ones.

    Each new copy is moved by ``step`` (at most 1 % of its shortest edge) towards
    the mean of its fan's other vertices, so that welding the result again (when
    it is saved and re-loaded) does not pinch it back together.
    """
    first_of_vertex = np.r_[True, fan_vertex[1:] != fan_vertex[:-1]]
    extra = ~first_of_vertex
    new_id = fan_vertex.copy()
    new_id[extra] = len(V) + np.arange(extra.sum())
    corners = np.arange(F.size)
    Fr = F.ravel()
    k = len(fan_vertex)
    moved = V[fan_vertex[extra]]
    target = np.zeros((k, 3))
    shortest = np.full(k, np.inf)
    for off in (1, 2):  # the two other vertices of each corner's face
        other = V[Fr[3 * (corners // 3) + (corners % 3 + off) % 3]]
        for axis in range(3):
            target[:, axis] += np.bincount(corner_fan, weights=other[:, axis], minlength=k)
        np.minimum.at(shortest, corner_fan, np.linalg.norm(other - V[Fr], axis=1))
    direction = target[extra] / (2 * np.bincount(corner_fan, minlength=k)[extra, None]) - moved
    length = np.linalg.norm(direction, axis=1, keepdims=True)
    shift = np.minimum(step, 0.01 * shortest[extra])[:, None]
    moved = moved + np.where(length > 0, direction / np.maximum(length, 1e-300) * shift, 0.0)
    F = new_id[corner_fan].reshape(-1, 3)
    V = np.vstack([V, moved])
    vsrc = np.r_[vsrc, vsrc[fan_vertex[extra]]]
    return V, F, vsrc, int(extra.sum())
