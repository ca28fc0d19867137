"""The exact log's window propagation: the wavefront from the centre pushed through the
faces, nearest first, into the windows of :mod:`meshdmp._window_arrays` (compiled, numba
``cache=True``; with :mod:`meshdmp._exact_log` and :mod:`meshdmp._window_arrays` the
module ``_windows.py`` was).

A shortest path from a surface point ``y`` to the centre ``g`` is, in the faces it
crosses unfolded into one plane, a straight segment from ``y`` to its *pseudo-source*:
``g`` itself, or the last vertex it passes through, which is a saddle vertex (angle
sum > 2 pi) or a boundary vertex (shortest paths never pass through other
vertices).  Then ``d(y) = sigma + |y - s|`` with ``s`` the pseudo-source unfolded and
``sigma`` its own distance (0 for ``g``).  This is the structure of Mitchell-Mount-
Papadimitriou's and Chen-Han's algorithms, and the propagation is theirs: one heap,
nearest first, which also yields the exact vertex distances ``D``:

* a **window** is an interval ``[p, q]`` of an edge lit by a pseudo-source ``s``
  through a strip of faces; it is stored in the face it *enters*, in that face's 2-D
  frame (:attr:`Mesh.face_frames`), with ``sigma`` and the transport along the strip;
* windows start at ``g`` (into the edges of the faces holding it) and at every
  saddle/boundary vertex within the radius (into the edges opposite it, once the
  heap reaches the vertex: its distance is then exact, as every shorter window has
  been pushed on), and are pushed through faces: the part of each further edge
  inside the window's wedge becomes a child window, and a face's far corner inside
  the wedge gets the window's length there (a real path: ``D`` keeps the shortest);
* a window is **trimmed** to the part of its edge where it is not longer than a
  route through one of the edge's end vertices, ``D(a) + |x - a|`` with ``D(a)`` the
  distance found so far, and than the other windows on the edge: a route longer
  than a real path at ``x`` is longer at every point behind ``x`` too, so it is
  never the shortest; the shortest path's own window is never trimmed (its length
  at ``x`` is ``d(x) <= D(a) + |x - a|``).  Only real path lengths enter a trim, so
  no window needed is lost.

The queries that read the windows are :mod:`meshdmp._exact_log`.
"""

from __future__ import annotations

import heapq

import numpy as np
from numba import njit

from ._window_arrays import (CENTRE, LINK_COLUMNS, MARGIN, MIN_WIDTH, SOURCE_COLUMN, TOL, WINDOW_COLUMNS, new_buffers,
                             windows_of)
from ._window_geometry import lit_interval, seg_min_dist, to_neighbour, trim_at, trim_by


@njit(cache=True, inline="always")
def _relax(D, ps, heap, v, val, reach):
    """Vertex ``v`` is reached by a real path of length ``val``: keep the shorter, and
    queue a pseudo-source vertex to light its own windows at that distance."""
    if val < D[v]:
        D[v] = val
        if ps[v] and val < reach:
            heapq.heappush(heap, (val, -1 - np.int64(v)))


@njit(cache=True)
def propagate(mesh, seeds, D, ps, reach, cap, max_windows, envelope=True):
    """Propagate the wavefront from the centre's seed windows (see the module docstring),
    computing the exact vertex distances ``D`` on the way.

    One heap, nearest first (as in MMP / Chen-Han), holds the windows (keyed on their
    least distance) and the pseudo-source vertices (keyed on their distance so far).
    A window pushed through its face offers its length at the face's far corner when
    the corner is inside its wedge (a real path), as a seed offers its length at the
    ends of the edge it lights; a pseudo-source vertex popped has its exact distance
    (every shorter window was pushed before it) and lights the edges opposite it.
    A new window on an edge and the windows already there trim each other (a window
    longer than another real path at a point of the edge is longer behind it too),
    and so does the route through either end of the edge at its distance so far (an
    upper bound: a real path); a window left with nothing is not pushed on.

    Parameters
    ----------
    mesh : PropagationMesh
        The mesh's faces, normals, frames, adjacency, 2-D corners and faces around each vertex.
    seeds : Seeds
        The centre's windows the wavefront starts from.
    D : array, shape (n,)
        Filled in: exact distances of the vertices closer than ``reach`` (``inf``
        beyond). Give it all ``inf``.
    ps : array, shape (n,) bool
        The pseudo-source vertices (saddle, boundary), the centre excluded.
    reach : float
        Windows farther than this from the centre are not pushed on.
    cap : int
        Initial capacity (grown as needed).
    max_windows : int
        Bound on the number of windows (a propagation never runs away): reaching it
        returns ``ok = False``.

    Returns
    -------
    fb, ib : arrays
        The direct windows and the live ones, by face, in the structure's buffers
        (:func:`by_face`, :func:`windows_of`).
    ok : bool
    """
    F = mesh.faces
    ADJ = mesh.adjacency
    P2 = mesh.coords
    vertex_faces_start = mesh.vertex_faces_start
    vertex_faces = mesh.vertex_faces
    vertex_local = mesh.vertex_local
    seeds_f = seeds.geometry
    seeds_i = seeds.links
    tol = TOL * max(reach, 1.0) if np.isfinite(reach) else TOL
    margin = MARGIN * reach if np.isfinite(reach) else MARGIN
    # the geometry (WINDOW_COLUMNS), then t at the interval's ends along the edge, and the
    # unfolding's rotation (c, s) from the first lit face's frame to this face's (the transport)
    wf = np.empty((cap, WINDOW_COLUMNS + 4))
    wi = np.empty((cap, LINK_COLUMNS), dtype=np.int64)
    nxt = np.empty(cap, dtype=np.int64)
    alive = np.zeros(cap, dtype=np.bool_)
    head = np.full(F.shape[0] * 3, -1, dtype=np.int64)
    n = 0
    heap = [(0.0, np.int64(0))]
    heap.pop()
    total = seeds_i.shape[0]
    i = 0
    fan = 0  # rows vertex_faces[fan:fan_end] of the pseudo-source vertex lighting now
    fan_end = 0
    fan_v = -1
    while True:
        # the centre's seeds first, then a popped pseudo-source vertex's fan (each seed
        # lights one edge of its face entirely), else a popped window is pushed through
        # the face it enters
        if i < total or fan < fan_end:
            if i < total:
                h = seeds_i[i, 0]
                sx = seeds_f[i, 0]
                sy = seeds_f[i, 1]
                sigma = seeds_f[i, 2]
                src = seeds_i[i, 2]
                first = seeds_i[i, 3]
                edges0 = seeds_i[i, 1]
                i += 1
            else:
                h = vertex_faces[fan]
                edges0 = vertex_local[fan]
                sx = P2[h, edges0, 0]
                sy = P2[h, edges0, 1]
                sigma = D[fan_v]
                src = fan_v
                first = h
                fan += 1
            parent = -1
            edges1 = -1
            whole = True
            pc = 1.0
            ps_ = 0.0
            px = py = qx = qy = 0.0
            for kc in range(3):  # the face's corners (the ends of the edge lit, and the centre's face)
                _relax(D, ps, heap, F[h, kc], sigma + np.sqrt((P2[h, kc, 0] - sx) ** 2 + (P2[h, kc, 1] - sy) ** 2),
                       reach)
        else:
            if len(heap) == 0:
                break
            _key, w = heapq.heappop(heap)
            if w < 0:  # a pseudo-source vertex at its exact distance
                v = -1 - w
                if _key > D[v]:
                    continue  # an older, longer entry
                fan = vertex_faces_start[v]
                fan_end = vertex_faces_start[v + 1]
                fan_v = v
                ps[v] = False  # lit once
                continue
            if not alive[w]:
                continue
            h = wi[w, 0]
            jent = wi[w, 1]
            sx = wf[w, 0]
            sy = wf[w, 1]
            sigma = wf[w, 2]
            px = wf[w, 3]
            py = wf[w, 4]
            qx = wf[w, 5]
            qy = wf[w, 6]
            src = wi[w, 2]
            first = wi[w, 3]
            parent = w
            edges0 = (jent + 1) % 3
            edges1 = (jent + 2) % 3
            pc = wf[w, 9]
            ps_ = wf[w, 10]
            whole = False
        for ek in range(2):
            k = edges0 if ek == 0 else edges1
            if k < 0:
                continue
            a = (k + 1) % 3
            b = (k + 2) % 3
            e0x = P2[h, a, 0]
            e0y = P2[h, a, 1]
            e1x = P2[h, b, 0]
            e1y = P2[h, b, 1]
            if whole:
                ta = 0.0
                tb = 1.0
            else:
                ta, tb = lit_interval(sx, sy, px, py, qx, qy, e0x, e0y, e1x, e1y)
                if ta > tb:
                    continue
                if ek == 0 and tb == 1.0:  # the far corner is inside the wedge: a real path
                    _relax(D, ps, heap, F[h, b], sigma + np.sqrt((e1x - sx) ** 2 + (e1y - sy) ** 2), reach)
            hn = ADJ[h, k]
            if hn < 0:
                continue
            ta = trim_at(sx, sy, sigma, e0x, e0y, e1x, e1y, D[F[h, a]], ta, tb, tol)
            if ta > tb:
                continue
            # the route through e1: the same test from the other end (u = 1 - t)
            u = trim_at(sx, sy, sigma, e1x, e1y, e0x, e0y, D[F[h, b]], 1.0 - tb, 1.0 - ta, tol)
            if u > 1.0 - ta:
                continue
            tb = 1.0 - u
            if tb - ta <= MIN_WIDTH:
                continue  # a ray (through a vertex): lights no area
            ax_ = e0x + ta * (e1x - e0x)
            ay_ = e0y + ta * (e1y - e0y)
            bx_ = e0x + tb * (e1x - e0x)
            by_ = e0y + tb * (e1y - e0y)
            dmin = sigma + seg_min_dist(sx, sy, ax_, ay_, bx_, by_)
            if dmin > reach:
                continue
            if n == max_windows:
                return by_face(mesh, seeds, wf, wi, alive, nxt, 0, D.shape[0]) + (False,)
            if n == wf.shape[0]:
                m2 = 2 * n
                wf2 = np.empty((m2, wf.shape[1]))
                wi2 = np.empty((m2, LINK_COLUMNS), dtype=np.int64)
                nx2 = np.empty(m2, dtype=np.int64)
                al2 = np.zeros(m2, dtype=np.bool_)
                wf2[:n] = wf[:n]
                wi2[:n] = wi[:n]
                nx2[:n] = nxt[:n]
                al2[:n] = alive[:n]
                wf = wf2
                wi = wi2
                nxt = nx2
                alive = al2
            # into the neighbour's frame, t along its edge jn (corner jn+1 -> jn+2)
            jn = 0
            for i2 in range(3):
                if F[hn, i2] != F[h, a] and F[hn, i2] != F[h, b]:
                    jn = i2
            nsx, nsy, uc, us = to_neighbour(P2, F, h, k, hn, sx, sy)
            wf[n, 0] = nsx
            wf[n, 1] = nsy
            wf[n, 2] = sigma
            # the edge is reversed in the neighbour: t' = 1 - t
            wf[n, 7] = 1.0 - tb
            wf[n, 8] = 1.0 - ta
            f0x = P2[hn, (jn + 1) % 3, 0]
            f0y = P2[hn, (jn + 1) % 3, 1]
            f1x = P2[hn, (jn + 2) % 3, 0]
            f1y = P2[hn, (jn + 2) % 3, 1]
            wf[n, 3] = f0x + (1.0 - tb) * (f1x - f0x)
            wf[n, 4] = f0y + (1.0 - tb) * (f1y - f0y)
            wf[n, 5] = f0x + (1.0 - ta) * (f1x - f0x)
            wf[n, 6] = f0y + (1.0 - ta) * (f1y - f0y)
            # the windows already on this edge and the new one trim each other
            slot = 3 * hn + jn
            keep = True
            o = head[slot]
            prev = -1
            while o >= 0 and envelope:
                if wf[o, 8] <= wf[n, 7] or wf[n, 8] <= wf[o, 7]:  # disjoint: nothing to trim
                    prev = o
                    o = nxt[o]
                    continue
                if not trim_by(wf, n, o, P2, hn, jn, -margin):
                    keep = False
                    break
                if not trim_by(wf, o, n, P2, hn, jn, tol):
                    alive[o] = False  # unlinked: the list holds live windows only
                    if prev < 0:
                        head[slot] = nxt[o]
                    else:
                        nxt[prev] = nxt[o]
                else:
                    prev = o
                o = nxt[o]
            if not keep:
                continue
            wf[n, 9] = uc * pc - us * ps_
            wf[n, 10] = us * pc + uc * ps_
            wi[n, 0] = hn
            wi[n, 1] = jn
            wi[n, 2] = src
            wi[n, 3] = first
            wi[n, 4] = parent
            alive[n] = True
            nxt[n] = head[slot]
            head[slot] = n
            heapq.heappush(heap, (dmin, n))
            n += 1
    return by_face(mesh, seeds, wf, wi, alive, nxt, n, D.shape[0]) + (True,)


@njit(cache=True)
def by_face(mesh, seeds, wf, wi, alive, rank, n, n_vertices):
    """The direct windows, then the live ones of the first ``n`` rows of ``propagate``'s
    arrays, reordered by the face they enter (stable: a face keeps their order),
    parents renumbered (-1 for a window whose parent died), each window's transport
    built from its unfolding's rotation: ``geometry (w, 8), transport (w, 3, 3), links (w, 5),
    face_start (m + 1,)`` with face ``f``'s windows at rows ``face_start[f]:face_start[f + 1]``
    (a counting sort, O(w + m)), written straight into the structure's buffers ``(fb, ib)``
    (:func:`windows_of`; the distances, ``frame_row`` and the covered faces are filled later).
    ``rank`` (n,) is scratch."""
    FN = mesh.normals
    FX = mesh.frames
    direct_f = seeds.direct_geometry
    direct_r = seeds.direct_transport
    direct_i = seeds.direct_links
    n_faces = FN.shape[0]
    nd = direct_i.shape[0]
    # counts at f + 2, running sums, then each row placed at face_start[f + 1]++: that
    # leaves face_start[f] at the start of face f
    face_start = np.zeros(n_faces + 2, dtype=np.int64)
    for r in range(nd):
        face_start[direct_i[r, 0] + 2] += 1
    for w in range(n):
        if alive[w]:
            face_start[wi[w, 0] + 2] += 1
    for f in range(n_faces):
        face_start[f + 2] += face_start[f + 1]
    total = face_start[n_faces + 1]
    fb, ib = new_buffers(n_faces, n_vertices, total)
    W = windows_of(fb, ib, np.empty((0, 3, 3)))
    wf2 = W.geometry
    wr2 = W.transport
    wi2 = W.links
    # the frame [x, y, n] of each face holding the centre, carried to the centre's face
    TF = np.zeros((nd, 3, 3))
    for r in range(nd):
        f = direct_i[r, 0]
        for i in range(3):
            for j in range(3):
                T = direct_r[r, i, j]
                TF[r, 0, i] += T * FX[f, 0, j]
                TF[r, 1, i] += T * FX[f, 1, j]
                TF[r, 2, i] += T * FN[f, j]
    a = np.empty(3)
    b = np.empty(3)
    for r in range(nd):
        o = face_start[direct_i[r, 0] + 1]
        face_start[direct_i[r, 0] + 1] += 1
        for c in range(WINDOW_COLUMNS):
            wf2[o, c] = direct_f[r, c]
        wf2[o, SOURCE_COLUMN] = direct_i[r, 2]
        wr2[o] = direct_r[r]
        wi2[o] = direct_i[r]
        wi2[o, 4] = -1
    for w in range(n):
        rank[w] = -1
        if alive[w]:
            h = wi[w, 0]
            rank[w] = face_start[h + 1]
            face_start[h + 1] += 1
    for w in range(n):
        o = rank[w]
        if o < 0:
            continue
        for c in range(WINDOW_COLUMNS):
            wf2[o, c] = wf[w, c]
        wf2[o, SOURCE_COLUMN] = wi[w, 2]
        for c in range(LINK_COLUMNS - 1):
            wi2[o, c] = wi[w, c]
        p = wi[w, 4]
        wi2[o, 4] = rank[p] if p >= 0 else -1
        # transport from face h's plane to the first lit face f1's: the unfolding takes
        # f1's 2-D vectors to h's by the rotation (c, s), so R = x1 (c x + s y)^T +
        # y1 (-s x + c y)^T + n1 n^T; for the centre, x1, y1, n1 carried on to the
        # centre's face (TF)
        h = wi[w, 0]
        f1 = wi[w, 3]
        c = wf[w, 9]
        s = wf[w, 10]
        k = 1.0 / np.sqrt(c * c + s * s)
        c *= k
        s *= k
        for j in range(3):
            a[j] = c * FX[h, 0, j] + s * FX[h, 1, j]
            b[j] = c * FX[h, 1, j] - s * FX[h, 0, j]
        if wi[w, 2] == CENTRE:
            t = 0
            for r in range(nd):
                if direct_i[r, 0] == f1:
                    t = r
            for r in range(3):
                for j in range(3):
                    wr2[o, r, j] = TF[t, 0, r] * a[j] + TF[t, 1, r] * b[j] + TF[t, 2, r] * FN[h, j]
        else:
            for r in range(3):
                for j in range(3):
                    wr2[o, r, j] = FX[f1, 0, r] * a[j] + FX[f1, 1, r] * b[j] + FN[f1, r] * FN[h, j]
    W.face_start[0, :] = face_start[:-1]
    return fb, ib


@njit(cache=True)
def covered_faces(F, D, radius):
    """(m,) bool: the faces whose three vertices are closer than ``radius`` (``D`` the
    vertex distances)."""
    out = np.empty(F.shape[0], dtype=np.bool_)
    for f in range(F.shape[0]):
        out[f] = D[F[f, 0]] < radius and D[F[f, 1]] < radius and D[F[f, 2]] < radius
    return out
