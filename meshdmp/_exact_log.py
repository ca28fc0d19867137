"""The exact log map and the parallel transport from a structure's windows (compiled,
numba ``cache=True``; the windows are :mod:`meshdmp._window_arrays`, filled by
:mod:`meshdmp._window_propagation`).

A query ``y`` in face ``f`` takes the minimum over the windows stored in ``f`` that
see ``y`` through their interval, the saddle/boundary vertices of ``f``
(``D(v) + |y - v|``) and ``g`` if it lies on ``f``.  The direction is towards the
winning pseudo-source's image, the length ``sigma + |y - s|``.

Transport along the path is the product of the hinge rotations about the crossed
edges (stored per window) and, where the path passes through a pseudo-source vertex,
the rotation that keeps the vector's angle to the path (incoming tangent onto
outgoing tangent, normal onto normal), then the vertex's own path onward (stored
per pseudo-source vertex, built in order of increasing distance).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ._window_arrays import DIRECT, SLIVER_SLACK, SOURCE_COLUMN, TOL, Windows, cross2

__all__ = ["Windows", "best_candidate", "log", "log_into", "log_vector_into", "transport_into", "vertex_frames"]


@njit(cache=True)
def best_candidate(P2, F, W, a, f, yx, yy, skip_vertex, slack=1.0):
    """The shortest candidate for the point ``(yx, yy)`` of face ``f``'s frame.

    Returns ``(length, kind, index, sx, sy)``: kind 0 a window (row ``index``), 1 a
    corner (local vertex ``index``), -1 none.  Candidates whose pseudo-source is
    ``skip_vertex`` (or that sit on ``y``) are left out.  Ties keep the first in the
    order windows (stored order), then corners 0, 1, 2.  ``slack`` widens the
    visibility test (a multiple of ``TOL``).
    """
    best = np.inf
    kind = -1
    idx = -1
    bsx = 0.0
    bsy = 0.0
    wf = W.geometry
    for w in range(W.face_start[a, f], W.face_start[a, f + 1]):
        src = wf[w, SOURCE_COLUMN]  # (the window's one row: no read of wi)
        if src == skip_vertex and src >= 0:
            continue
        sx = wf[w, 0]
        sy = wf[w, 1]
        dx = yx - sx
        dy = yy - sy
        r = np.sqrt(dx * dx + dy * dy)
        val = wf[w, 2] + r
        if val >= best:
            continue
        if src != DIRECT:
            if r <= 1e-14 * (1.0 + wf[w, 2]):
                continue
            ax = wf[w, 3] - sx
            ay = wf[w, 4] - sy
            bx = wf[w, 5] - sx
            by = wf[w, 6] - sy
            o = cross2(ax, ay, bx, by)
            if o < 0.0:
                ax, ay, bx, by = bx, by, ax, ay
            eps = slack * TOL * (np.sqrt(ax * ax + ay * ay) + np.sqrt(bx * bx + by * by)) * r
            if cross2(ax, ay, dx, dy) < -eps or cross2(dx, dy, bx, by) < -eps:
                continue
        best = val
        kind = 0
        idx = w
        bsx = sx
        bsy = sy
    for j in range(3):
        v = F[f, j]
        if W.frame_row[a, v] < 0 or v == skip_vertex:
            continue
        sx = P2[f, j, 0]
        sy = P2[f, j, 1]
        r = np.sqrt((yx - sx) ** 2 + (yy - sy) ** 2)
        if r <= 1e-14 * (1.0 + W.distance[a, v]):
            continue
        val = W.distance[a, v] + r
        if val < best:
            best = val
            kind = 1
            idx = j
            bsx = sx
            bsy = sy
    return best, kind, idx, bsx, bsy


@njit(cache=True)
def transport_into(F, FN, W, a, f, kind, idx, ux, uy, uz, R):
    """Transport (3, 3) from face ``f``'s plane to the centre's, along the path of the
    candidate ``(kind, idx)`` leaving ``y`` in the unit direction ``u``; into ``R``."""
    if kind == 0:
        Rw = W.transport[idx]
        src = W.links[idx, 2]
        if src < 0:
            for r in range(3):
                for c in range(3):
                    R[r, c] = Rw[r, c]
            return
        nf = W.links[idx, 3]
        ax = Rw[0, 0] * ux + Rw[0, 1] * uy + Rw[0, 2] * uz
        ay = Rw[1, 0] * ux + Rw[1, 1] * uy + Rw[1, 2] * uz
        az = Rw[2, 0] * ux + Rw[2, 1] * uy + Rw[2, 2] * uz
        Q = W.source_frames[W.frame_row[a, src]]
    else:
        nf = f
        ax = ux
        ay = uy
        az = uz
        Q = W.source_frames[W.frame_row[a, F[f, idx]]]
    nx = FN[nf, 0]
    ny = FN[nf, 1]
    nz = FN[nf, 2]
    # M = [a, n x a, n]; A = Q M^T
    mx = ny * az - nz * ay
    my = nz * ax - nx * az
    mz = nx * ay - ny * ax
    A = R  # Q M^T held in scalars, then times Rw
    a00 = Q[0, 0] * ax + Q[0, 1] * mx + Q[0, 2] * nx
    a01 = Q[0, 0] * ay + Q[0, 1] * my + Q[0, 2] * ny
    a02 = Q[0, 0] * az + Q[0, 1] * mz + Q[0, 2] * nz
    a10 = Q[1, 0] * ax + Q[1, 1] * mx + Q[1, 2] * nx
    a11 = Q[1, 0] * ay + Q[1, 1] * my + Q[1, 2] * ny
    a12 = Q[1, 0] * az + Q[1, 1] * mz + Q[1, 2] * nz
    a20 = Q[2, 0] * ax + Q[2, 1] * mx + Q[2, 2] * nx
    a21 = Q[2, 0] * ay + Q[2, 1] * my + Q[2, 2] * ny
    a22 = Q[2, 0] * az + Q[2, 1] * mz + Q[2, 2] * nz
    if kind == 0:
        for c in range(3):
            x0 = Rw[0, c]
            x1 = Rw[1, c]
            x2 = Rw[2, c]
            A[0, c] = a00 * x0 + a01 * x1 + a02 * x2
            A[1, c] = a10 * x0 + a11 * x1 + a12 * x2
            A[2, c] = a20 * x0 + a21 * x1 + a22 * x2
    else:
        A[0, 0] = a00
        A[0, 1] = a01
        A[0, 2] = a02
        A[1, 0] = a10
        A[1, 1] = a11
        A[1, 2] = a12
        A[2, 0] = a20
        A[2, 1] = a21
        A[2, 2] = a22


@njit(cache=True, inline="always")
def log_vector_into(F, FX, P2, W, a, f, b1, b2, v):
    """The log's vector for ``y = (f, bary)`` (``b1, b2`` its second and third coordinates):
    writes ``v`` (3,) and returns ``(ok, kind, idx, ux, uy, uz)``, the winning candidate of
    :func:`best_candidate` and the path's unit direction at ``y`` (``ok`` False, ``v``
    untouched, when no candidate is shorter than ``W.reach``).  The part of
    :func:`log_into` the point queries (:mod:`meshdmp._log_query`) share with it."""
    yx = b1 * P2[f, 1, 0] + b2 * P2[f, 2, 0]
    yy = b1 * P2[f, 1, 1] + b2 * P2[f, 2, 1]
    L, kind, idx, sx, sy = best_candidate(P2, F, W, a, f, yx, yy, -1)
    if kind < 0:
        # y in a sliver no window kept (narrower than MIN_WIDTH of an edge): the windows
        # beside it, seen with a 1e-6 visibility slack, are off by about the sliver's width
        L, kind, idx, sx, sy = best_candidate(P2, F, W, a, f, yx, yy, -1, SLIVER_SLACK)
    if kind < 0 or not (L < W.reach[a]):
        return False, kind, idx, 0.0, 0.0, 0.0
    dx = sx - yx
    dy = sy - yy
    r = np.sqrt(dx * dx + dy * dy)
    ux = 0.0
    uy = 0.0
    uz = 0.0
    if r > 0.0:
        dx /= r
        dy /= r
        ux = dx * FX[f, 0, 0] + dy * FX[f, 1, 0]
        uy = dx * FX[f, 0, 1] + dy * FX[f, 1, 1]
        uz = dx * FX[f, 0, 2] + dy * FX[f, 1, 2]
    v[0] = L * ux
    v[1] = L * uy
    v[2] = L * uz
    return True, kind, idx, ux, uy, uz


@njit(cache=True)
def log_into(F, FN, FX, P2, W, a, f, bary, v, R, d):
    """``Log_y(g)`` for ``y = (f, bary)``: the exact polyhedral shortest geodesic.

    Writes ``v`` (3,) (direction of the path at ``y``, length the geodesic distance),
    ``R`` (3, 3) (transport from ``f``'s plane to the centre's face plane along the
    path) and ``d`` (3,) (the path's unit direction on arrival at ``g``, ``R u``).
    Allocates nothing.

    Returns
    -------
    ok : bool
        False when no candidate shorter than ``W.reach`` exists (``y`` is beyond what the
        structure answers exactly): ``v`` is then NaN.  A tie between paths (the cut
        locus) keeps the first candidate in :func:`best_candidate`'s order.
    """
    ok, kind, idx, ux, uy, uz = log_vector_into(F, FX, P2, W, a, f, bary[1], bary[2], v)
    if not ok:
        for c in range(3):
            v[c] = np.nan
            d[c] = np.nan
            for c2 in range(3):
                R[c, c2] = np.nan
        return False
    transport_into(F, FN, W, a, f, kind, idx, ux, uy, uz, R)
    for c in range(3):
        d[c] = R[c, 0] * ux + R[c, 1] * uy + R[c, 2] * uz
    return True


@njit(cache=True)
def log(F, FN, FX, P2, W, a, f, bary):
    """Allocating wrapper of :func:`log_into`: returns ``(v, R, d, ok)``."""
    v = np.empty(3)
    R = np.empty((3, 3))
    d = np.empty(3)
    ok = log_into(F, FN, FX, P2, W, a, f, bary, v, R, d)
    return v, R, d, ok


@njit(cache=True)
def vertex_frames(F, FN, FX, P2, W, order, vertex_faces_start, vertex_faces, vertex_local):
    """Fill ``W.source_frames`` for the pseudo-source vertices in ``order`` (increasing distance):
    each vertex's own shortest path leaves it along ``b`` in face ``f_o``; ``q`` is
    ``T [b, n_o x b, n_o]`` with ``T`` the transport along that path.  Returns the
    largest mismatch between the candidates' length at a vertex and its exact distance
    (a self-check of the structure: round-off size when every window is there)."""
    R = np.empty((3, 3))
    worst = 0.0
    done = np.zeros(W.distance.shape[1], dtype=np.bool_)
    for i in range(order.shape[0]):
        v = order[i]
        best = np.inf
        bf = -1
        bk = -1
        bidx = -1
        bx = 0.0
        by = 0.0
        byx = 0.0
        byy = 0.0
        for t in range(vertex_faces_start[v], vertex_faces_start[v + 1]):
            fo = vertex_faces[t]
            jv = vertex_local[t]
            yx = P2[fo, jv, 0]
            yy = P2[fo, jv, 1]
            L, kind, idx, sx, sy = best_candidate(P2, F, W, 0, fo, yx, yy, v)
            if kind < 0:
                continue
            # the candidate's own pseudo-source must already have its frame
            if kind == 0:
                s = W.links[idx, 2]
            else:
                s = F[fo, idx]
            if s >= 0 and not done[s]:
                continue
            if L < best:
                best = L
                bf = fo
                bk = kind
                bidx = idx
                bx = sx
                by = sy
                byx = yx
                byy = yy
        q = W.source_frames[W.frame_row[0, v]]
        if bf < 0:
            worst = np.inf
            for r in range(3):
                for c in range(3):
                    q[r, c] = 1.0 if r == c else 0.0
            done[v] = True
            continue
        worst = max(worst, abs(best - W.distance[0, v]))
        dx = bx - byx
        dy = by - byy
        r = np.sqrt(dx * dx + dy * dy)
        dx /= r
        dy /= r
        ux = dx * FX[bf, 0, 0] + dy * FX[bf, 1, 0]
        uy = dx * FX[bf, 0, 1] + dy * FX[bf, 1, 1]
        uz = dx * FX[bf, 0, 2] + dy * FX[bf, 1, 2]
        transport_into(F, FN, W, 0, bf, bk, bidx, ux, uy, uz, R)
        nx = FN[bf, 0]
        ny = FN[bf, 1]
        nz = FN[bf, 2]
        mx = ny * uz - nz * uy
        my = nz * ux - nx * uz
        mz = nx * uy - ny * ux
        for rr in range(3):
            q[rr, 0] = R[rr, 0] * ux + R[rr, 1] * uy + R[rr, 2] * uz
            q[rr, 1] = R[rr, 0] * mx + R[rr, 1] * my + R[rr, 2] * mz
            q[rr, 2] = R[rr, 0] * nx + R[rr, 1] * ny + R[rr, 2] * nz
        done[v] = True
    return worst
