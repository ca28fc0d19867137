"""Hole filling (``repair=True``): zip the slits of the boundary, then fill every small
boundary loop with its least-area triangulation; larger loops (real openings, outer rims) and
holes with no acceptable triangulation stay open.

Used by the cleaning's step ``fill-holes`` (:mod:`meshdmp._cleaning`), which picks the
perimeter bound (``HOLE_EDGES`` mean edge lengths, at most ``HOLE_DIAGONAL`` of the diagonal,
or the caller's ``hole_perimeter``).
"""

from __future__ import annotations

import numpy as np

from ._mesh_report import counted
from ._mesh_topology import Edges, boundary_loops, edge_topology, face_geometry

__all__ = [
    "FILL_HEIGHT",
    "FILL_MIN_COS",
    "HOLE_DIAGONAL",
    "HOLE_EDGES",
    "MAX_HOLE_EDGES",
    "SLIT_GAP",
    "fill_holes",
    "min_area_fill",
    "zip_slits",
]

#: with ``repair=True``, holes whose perimeter is below this many mean edge lengths...
HOLE_EDGES = 16.0
#: ...and below this fraction of the bounding-box diagonal are filled
HOLE_DIAGONAL = 0.1
#: a hole with more edges than this is never filled (the triangulation is O(k^3))
MAX_HOLE_EDGES = 400
#: a fill triangle must be at least this high, as a fraction of its longest edge...
FILL_HEIGHT = 1e-9
#: ...and its normal within 60 degrees of the mean normal of the faces around the hole
FILL_MIN_COS = 0.5
#: a boundary loop whose two neighbours of a vertex lie closer than this fraction of the
#: shorter of the two edges is a slit (two copies of one edge chain the weld did not join):
#: with ``repair=True`` it is zipped by merging the two neighbours
SLIT_GAP = 1e-3


def min_area_fill(V: np.ndarray, loop: np.ndarray, normal: np.ndarray, is_edge) -> np.ndarray | None:
    """The triangulation of a hole of least total area, wound like the faces around it.

    Dynamic programming over the loop's polygon (``W[i, j]`` = least area of
    the polygon ``loop[i..j]``, split at the ``m`` that minimises
    ``W[i, m] + W[m, j] + area(i, m, j)``); a triangle is not allowed when it
    is degenerate (height below ``FILL_HEIGHT`` of its longest edge), folded
    (its normal more than 60 degrees from ``normal``, the mean normal of the
    faces around the hole: ``FILL_MIN_COS``), or when one of its diagonals is
    already an edge of the mesh (that would put it in three faces).  Returns
    the faces (k - 2, 3) or None when no such triangulation exists.
    """
    k = len(loop)
    P = V[loop]
    i, j = np.triu_indices(k, 2)
    blocked = np.zeros((k, k), dtype=bool)
    blocked[i, j] = is_edge(loop[i], loop[j])
    blocked[0, k - 1] = False  # the loop's own closing edge
    W = np.full((k, k), np.inf)
    W[np.arange(k - 1), np.arange(1, k)] = 0.0
    split = np.zeros((k, k), dtype=np.int64)
    for span in range(2, k):
        ii = np.arange(k - span)[:, None]
        jj = ii + span
        ms = ii + np.arange(1, span)[None, :]
        a, b, c = P[ii], P[ms], P[jj]  # (n, 1, 3), (n, span - 1, 3), (n, 1, 3)
        cross = np.cross(b - c, a - c)  # the normal of the face (c, b, a) as it is wound
        twice = np.linalg.norm(cross, axis=2)
        longest = np.maximum(np.maximum(np.sum((b - a) ** 2, axis=2), np.sum((c - b) ** 2, axis=2)),
                             np.sum((c - a) ** 2, axis=2))
        ok = (twice > FILL_HEIGHT * longest) & (cross @ normal > FILL_MIN_COS * twice)
        area = np.where(ok, 0.5 * twice, np.inf)
        cost = W[ii, ms] + W[ms, jj] + area
        best = np.argmin(cost, axis=1)
        rows = np.arange(len(ii))
        W[ii[:, 0], jj[:, 0]] = np.where(blocked[ii[:, 0], jj[:, 0]], np.inf, cost[rows, best])
        split[ii[:, 0], jj[:, 0]] = ms[rows, best]
    if not np.isfinite(W[0, k - 1]):
        return None
    faces, todo = [], [(0, k - 1)]
    while todo:
        a, b = todo.pop()
        if b - a < 2:
            continue
        m = int(split[a, b])
        faces.append([loop[b], loop[m], loop[a]])  # reversed: loop[a] -> loop[a + 1] is taken
        todo += [(a, m), (m, b)]
    return np.array(faces, dtype=np.int64)


def zip_slits(V: np.ndarray, F: np.ndarray, E: Edges) -> tuple[np.ndarray, int]:
    """Close the slits of the boundary: where a boundary loop turns back on itself at a vertex
    ``v`` (its neighbours ``p`` and ``n`` closer than ``SLIT_GAP`` of the shorter edge ``v-p``,
    ``v-n``), ``n`` is merged into ``p`` so that the two copies of the edge become one interior
    edge; repeated from the new tip until the slit is closed.  A slit has no area: no
    triangulation fills it (:func:`min_area_fill` refuses degenerate triangles), and a geodesic
    goes round it.  A merge that would put ``p`` and ``n`` in one face or join an existing edge
    is not made.  Returns the faces (same rows, the merged vertices renumbered; vertices left
    unused are dropped later) and how many vertex pairs were merged."""
    F = F.copy()
    merged = 0
    while True:
        loops = boundary_loops(F, E)
        alias: dict[int, int] = {}
        for loop in loops:
            k = len(loop)
            if k < 3:
                continue
            P = V[loop]
            prev_, next_ = np.roll(np.arange(k), 1), np.roll(np.arange(k), -1)
            gap = np.linalg.norm(P[prev_] - P[next_], axis=1)
            arm = np.minimum(np.linalg.norm(P - P[prev_], axis=1), np.linalg.norm(P - P[next_], axis=1))
            for i in np.flatnonzero(gap < SLIT_GAP * arm):
                p, n = int(loop[prev_[i]]), int(loop[next_[i]])
                if p in alias or n in alias or p in alias.values() or n in alias.values():
                    continue
                alias[n] = p
                break  # one merge per loop and pass: the next tip is found on the new loop
        ok: dict[int, int] = {}
        for n, p in alias.items():
            faces_p = np.flatnonzero((F == p).any(axis=1))
            faces_n = np.flatnonzero((F == n).any(axis=1))
            around_p = set(F[faces_p].ravel().tolist()) - {p}
            around_n = set(F[faces_n].ravel().tolist()) - {n}
            # the tip v and the slit's far side are the only vertices both may see
            if n not in around_p and len(around_p & around_n) <= 2:
                ok[n] = p
        if not ok:
            return F, merged
        before = F.copy()
        for n, p in ok.items():
            F[F == n] = p
        E = edge_topology(F, len(V))
        if (E.counts > 2).any():  # not a slit after all: leave this pass's loops open
            return before, merged
        merged += len(ok)


def fill_holes(V: np.ndarray, F: np.ndarray, E: Edges, bound: float) -> tuple[np.ndarray, str]:
    """Faces that fill every boundary loop with a perimeter below ``bound``, and a report line
    (with ``{bound}`` to be filled in by the caller; empty when there is no hole to fill)."""
    loops = boundary_loops(F, E)
    if not loops:
        return np.empty((0, 3), dtype=np.int64), ""
    h = E.order[E.starts[E.counts == 1]]  # the face on each boundary half-edge, by its start vertex
    owner = np.zeros(len(V), dtype=np.int64)
    owner[F.ravel()[h]] = h // 3
    scaled = face_geometry(V, F)[0]  # normals scaled by twice the area
    key = np.sort(E.edges[:, 0] * np.int64(len(V)) + E.edges[:, 1])

    def is_edge(a, b):
        q = np.minimum(a, b) * np.int64(len(V)) + np.maximum(a, b)
        at = np.minimum(np.searchsorted(key, q), len(key) - 1)
        return key[at] == q

    added, sizes, unfilled = [], [], 0
    for loop in loops:
        perimeter = float(np.linalg.norm(V[loop] - V[np.roll(loop, -1)], axis=1).sum())
        if perimeter >= bound:
            continue
        n = scaled[owner[loop]].sum(axis=0)
        n /= max(float(np.linalg.norm(n)), 1e-300)
        faces = min_area_fill(V, loop, n, is_edge) if len(loop) <= MAX_HOLE_EDGES else None
        if faces is None:
            unfilled += 1
            continue
        added.append(faces)
        sizes.append((perimeter, len(loop)))
    if not sizes and not unfilled:
        return np.empty((0, 3), dtype=np.int64), ""
    kept = len(loops) - len(sizes) - unfilled
    line = f"filled {counted(len(sizes), 'hole', 'holes')} (perimeter below {{bound}})"
    if sizes:
        p, k = max(sizes)
        line += (f" with {sum(len(a) for a in added)} faces, the largest of perimeter {p:.3g} "
                 f"({k} edges); median perimeter {float(np.median([s[0] for s in sizes])):.3g}")
    if unfilled:
        line += (f"; left {unfilled} small one(s) open (every triangulation would fold over the faces "
                 "around, be degenerate or repeat an edge of the mesh)")
    line += f"; kept {counted(kept, 'larger opening', 'larger openings')}"
    return (np.vstack(added) if added else np.empty((0, 3), dtype=np.int64)), line
