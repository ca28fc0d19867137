"""Axis-aligned bounding-box tree over the faces, for exact closest-point queries.

Built once per mesh (median split on the longest axis, leaves of at most
``LEAF`` faces) and queried best-first with a stack, compiled with numba.  It
returns the exact closest point (Ericson's point-triangle routine,
:func:`closest_on_triangle`, the package's one); trimesh's
``proximity.closest_point`` was measured up to 3e-5 off on the shared meshes.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = [
    "LEAF",
    "build",
    "closest",
    "closest_on_triangle",
    "distance_within",
]

LEAF = 4


@njit(cache=True, inline="always")
def _dot3(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(cache=True)
def closest_on_triangle(p, a, b, c):
    """Closest point to ``p`` on triangle ``abc`` and its barycentric coordinates
    (Ericson, *Real-Time Collision Detection*, §5.1.5)."""
    ab = b - a
    ac = c - a
    ap = p - a
    d1 = _dot3(ab, ap)
    d2 = _dot3(ac, ap)
    if d1 <= 0.0 and d2 <= 0.0:
        return 1.0, 0.0, 0.0
    bp = p - b
    d3 = _dot3(ab, bp)
    d4 = _dot3(ac, bp)
    if d3 >= 0.0 and d4 <= d3:
        return 0.0, 1.0, 0.0
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        v = d1 / (d1 - d3)
        return 1.0 - v, v, 0.0
    cp = p - c
    d5 = _dot3(ab, cp)
    d6 = _dot3(ac, cp)
    if d6 >= 0.0 and d5 <= d6:
        return 0.0, 0.0, 1.0
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        w = d2 / (d2 - d6)
        return 1.0 - w, 0.0, w
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        return 0.0, 1.0 - w, w
    denom = 1.0 / (va + vb + vc)
    v = vb * denom
    w = vc * denom
    return 1.0 - v - w, v, w


@njit(cache=True)
def build(V, F):
    """Returns ``(lo, hi, left, right, start, count, order)``; a leaf has ``left == -1``."""
    m = F.shape[0]
    tlo = np.empty((m, 3))
    thi = np.empty((m, 3))
    cen = np.empty((m, 3))
    for f in range(m):
        for c in range(3):
            a = V[F[f, 0], c]
            b = V[F[f, 1], c]
            d = V[F[f, 2], c]
            tlo[f, c] = min(a, b, d)
            thi[f, c] = max(a, b, d)
            cen[f, c] = (a + b + d) / 3.0
    order = np.arange(m)
    cap = 2 * m + 1
    lo = np.empty((cap, 3))
    hi = np.empty((cap, 3))
    left = np.full(cap, -1, dtype=np.int64)
    right = np.full(cap, -1, dtype=np.int64)
    start = np.zeros(cap, dtype=np.int64)
    count = np.zeros(cap, dtype=np.int64)
    n_nodes = 1
    start[0] = 0
    count[0] = m
    stack = np.empty(cap, dtype=np.int64)
    sp = 0
    stack[sp] = 0
    sp += 1
    while sp > 0:
        sp -= 1
        node = stack[sp]
        s0 = start[node]
        cnt = count[node]
        for c in range(3):
            lo[node, c] = np.inf
            hi[node, c] = -np.inf
        for i in range(s0, s0 + cnt):
            f = order[i]
            for c in range(3):
                lo[node, c] = min(lo[node, c], tlo[f, c])
                hi[node, c] = max(hi[node, c], thi[f, c])
        if cnt <= LEAF:
            continue
        ext = hi[node] - lo[node]
        ax = 0
        if ext[1] > ext[ax]:
            ax = 1
        if ext[2] > ext[ax]:
            ax = 2
        seg = order[s0 : s0 + cnt].copy()
        keys = np.empty(cnt)
        for i in range(cnt):
            keys[i] = cen[seg[i], ax]
        srt = np.argsort(keys)
        for i in range(cnt):
            order[s0 + i] = seg[srt[i]]
        half = cnt // 2
        l = n_nodes
        r = n_nodes + 1
        n_nodes += 2
        start[l] = s0
        count[l] = half
        start[r] = s0 + half
        count[r] = cnt - half
        left[node] = l
        right[node] = r
        stack[sp] = l
        sp += 1
        stack[sp] = r
        sp += 1
    return lo[:n_nodes].copy(), hi[:n_nodes].copy(), left[:n_nodes].copy(), right[:n_nodes].copy(), \
        start[:n_nodes].copy(), count[:n_nodes].copy(), order


@njit(cache=True, inline="always")
def _box_d2(x, lo, hi, node):
    d2 = 0.0
    for c in range(3):
        if x[c] < lo[node, c]:
            d = lo[node, c] - x[c]
            d2 += d * d
        elif x[c] > hi[node, c]:
            d = x[c] - hi[node, c]
            d2 += d * d
    return d2


@njit(cache=True, inline="always")
def _nearest(V, F, lo, hi, left, right, start, count, order, x, bound, stack):
    """Closest point of the surface to ``x`` (3,) nearer than ``bound`` (best-first descent,
    pruning boxes at the best distance so far).

    Returns ``(face, u, v, w, q0, q1, q2, d)``: the face (-1 when nothing is nearer than
    ``bound``), barycentric coordinates, position and distance (``bound`` when none).
    """
    best = bound
    face = -1
    bu = bv = bw = q0 = q1 = q2 = 0.0
    sp = 0
    stack[sp] = 0
    sp += 1
    while sp > 0:
        sp -= 1
        node = stack[sp]
        if _box_d2(x, lo, hi, node) >= best * best:
            continue
        if left[node] < 0:
            for j in range(start[node], start[node] + count[node]):
                f = order[j]
                a = V[F[f, 0]]
                b = V[F[f, 1]]
                c = V[F[f, 2]]
                u, v, w = closest_on_triangle(x, a, b, c)
                p0 = u * a[0] + v * b[0] + w * c[0]
                p1 = u * a[1] + v * b[1] + w * c[1]
                p2 = u * a[2] + v * b[2] + w * c[2]
                d = np.sqrt((x[0] - p0) ** 2 + (x[1] - p1) ** 2 + (x[2] - p2) ** 2)
                if d < best:
                    best = d
                    face = f
                    bu, bv, bw = u, v, w
                    q0, q1, q2 = p0, p1, p2
        else:
            l = left[node]
            r = right[node]
            if _box_d2(x, lo, hi, l) < _box_d2(x, lo, hi, r):
                l, r = r, l
            stack[sp] = l  # farther first, nearer on top
            sp += 1
            stack[sp] = r
            sp += 1
    return face, bu, bv, bw, q0, q1, q2, best


@njit(cache=True)
def closest(V, F, lo, hi, left, right, start, count, order, X, out_face, out_bary, out_pos, out_dist):
    """Exact closest surface point for every row of ``X`` (k, 3)."""
    stack = np.empty(128, dtype=np.int64)
    for i in range(X.shape[0]):
        f, u, v, w, q0, q1, q2, d = _nearest(V, F, lo, hi, left, right, start, count, order,
                                             X[i], np.inf, stack)
        out_face[i] = f
        out_bary[i, 0] = u
        out_bary[i, 1] = v
        out_bary[i, 2] = w
        out_pos[i, 0] = q0
        out_pos[i, 1] = q1
        out_pos[i, 2] = q2
        out_dist[i] = d


@njit(cache=True)
def distance_within(V, F, lo, hi, left, right, start, count, order, x, within):
    """Exact distance from ``x`` (3,) to the surface if it is at most ``within``, else ``inf``
    (the descent prunes at ``within`` from the start: a far point costs a few boxes)."""
    stack = np.empty(128, dtype=np.int64)
    d = _nearest(V, F, lo, hi, left, right, start, count, order, x,
                 np.nextafter(within, np.inf), stack)[7]
    return d if d <= within else np.inf
