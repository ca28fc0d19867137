"""Axis-aligned bounding-box tree over the faces, for exact closest-point queries.

Built once per mesh (median split on the longest axis, leaves of at most
``LEAF`` faces), packed for the queries (:func:`pack`: a node per cache line, a leaf's
triangles side by side) and queried best-first with a stack, compiled with numba.  It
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
    "closest_bary",
    "closest_on_triangle",
    "distance_within",
    "nearest",
    "pack",
]

LEAF = 4


@njit(cache=True, inline="always")
def _dot3(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(cache=True, inline="always")
def closest_bary(px, py, pz, ax, ay, az, bx, by, bz, cx, cy, cz):
    """Barycentric coordinates of the closest point to ``p`` on triangle ``abc``
    (Ericson, *Real-Time Collision Detection*, §5.1.5), in scalars: no temporary arrays
    (the array form allocated five per triangle, most of a projection's time)."""
    abx = bx - ax
    aby = by - ay
    abz = bz - az
    acx = cx - ax
    acy = cy - ay
    acz = cz - az
    apx = px - ax
    apy = py - ay
    apz = pz - az
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    if d1 <= 0.0 and d2 <= 0.0:
        return 1.0, 0.0, 0.0
    bpx = px - bx
    bpy = py - by
    bpz = pz - bz
    d3 = abx * bpx + aby * bpy + abz * bpz
    d4 = acx * bpx + acy * bpy + acz * bpz
    if d3 >= 0.0 and d4 <= d3:
        return 0.0, 1.0, 0.0
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        v = d1 / (d1 - d3)
        return 1.0 - v, v, 0.0
    cpx = px - cx
    cpy = py - cy
    cpz = pz - cz
    d5 = abx * cpx + aby * cpy + abz * cpz
    d6 = acx * cpx + acy * cpy + acz * cpz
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
def closest_on_triangle(p, a, b, c):
    """Closest point to ``p`` on triangle ``abc`` and its barycentric coordinates
    (:func:`closest_bary` on arrays (3,))."""
    return closest_bary(p[0], p[1], p[2], a[0], a[1], a[2], b[0], b[1], b[2], c[0], c[1], c[2])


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


@njit(cache=True)
def pack(V, F, lo, hi, left, right, start, count, order):
    """The tree of :func:`build` as the queries read it: ``nodes`` (k, 8), one cache line
    per node (``lo`` (3), ``hi`` (3), then ``left`` and -1 for an inner node, whose right
    child is ``left + 1``, or the leaf's first row and face count), and ``tris`` (m, 9),
    the faces' corners in the leaves' order (a leaf's triangles side by side, no lookup
    through ``F`` and ``V``); ``order`` maps a row of ``tris`` to its face."""
    k = lo.shape[0]
    nodes = np.empty((k, 8))
    for i in range(k):
        for c in range(3):
            nodes[i, c] = lo[i, c]
            nodes[i, 3 + c] = hi[i, c]
        if left[i] < 0:
            nodes[i, 6] = start[i]
            nodes[i, 7] = count[i]
        else:
            assert right[i] == left[i] + 1
            nodes[i, 6] = left[i]
            nodes[i, 7] = -1.0
    m = order.shape[0]
    tris = np.empty((m, 9))
    for j in range(m):
        f = order[j]
        for c in range(3):
            tris[j, c] = V[F[f, 0], c]
            tris[j, 3 + c] = V[F[f, 1], c]
            tris[j, 6 + c] = V[F[f, 2], c]
    return nodes, tris, order


@njit(cache=True, inline="always")
def _box_d2(x0, x1, x2, nodes, node):
    d2 = 0.0
    for c in range(3):
        xc = x0 if c == 0 else (x1 if c == 1 else x2)
        if xc < nodes[node, c]:
            d = nodes[node, c] - xc
            d2 += d * d
        elif xc > nodes[node, 3 + c]:
            d = xc - nodes[node, 3 + c]
            d2 += d * d
    return d2


@njit(cache=True, inline="always")
def nearest(nodes, tris, order, x0, x1, x2, bound, stack):
    """Closest point of the surface to ``x`` nearer than ``bound`` (best-first descent of
    the tree of :func:`pack`, pruning boxes at the best distance so far; ``stack`` (128, 2)
    float scratch: node, squared distance to its box).

    A child's box is measured once, when its parent is opened (nearer child on top), and
    the node is skipped when pushed or popped if that is not below the best so far: the
    leaves are visited in the order of a descent that measured each box on popping.

    Returns ``(face, u, v, w, q0, q1, q2, d)``: the face (-1 when nothing is nearer than
    ``bound``), barycentric coordinates, position and distance (``bound`` when none).
    """
    best = bound
    face = -1
    bu = bv = bw = q0 = q1 = q2 = 0.0
    sp = 0
    stack[0, 0] = 0.0
    stack[0, 1] = _box_d2(x0, x1, x2, nodes, 0)
    sp = 1
    while sp > 0:
        sp -= 1
        if stack[sp, 1] >= best * best:
            continue
        node = int(stack[sp, 0])
        if nodes[node, 7] >= 0.0:  # a leaf
            j0 = int(nodes[node, 6])
            for j in range(j0, j0 + int(nodes[node, 7])):
                ax = tris[j, 0]
                ay = tris[j, 1]
                az = tris[j, 2]
                bx = tris[j, 3]
                by = tris[j, 4]
                bz = tris[j, 5]
                cx = tris[j, 6]
                cy = tris[j, 7]
                cz = tris[j, 8]
                u, v, w = closest_bary(x0, x1, x2, ax, ay, az, bx, by, bz, cx, cy, cz)
                p0 = u * ax + v * bx + w * cx
                p1 = u * ay + v * by + w * cy
                p2 = u * az + v * bz + w * cz
                d = np.sqrt((x0 - p0) ** 2 + (x1 - p1) ** 2 + (x2 - p2) ** 2)
                if d < best:
                    best = d
                    face = order[j]
                    bu, bv, bw = u, v, w
                    q0, q1, q2 = p0, p1, p2
        else:
            l = int(nodes[node, 6])
            r = l + 1
            dl = _box_d2(x0, x1, x2, nodes, l)
            dr = _box_d2(x0, x1, x2, nodes, r)
            if dl < dr:
                l, r = r, l
                dl, dr = dr, dl
            bb = best * best
            if dl < bb:  # farther first, nearer on top
                stack[sp, 0] = l
                stack[sp, 1] = dl
                sp += 1
            if dr < bb:
                stack[sp, 0] = r
                stack[sp, 1] = dr
                sp += 1
    return face, bu, bv, bw, q0, q1, q2, best


@njit(cache=True)
def closest(nodes, tris, order, X, out_face, out_bary, out_pos, out_dist):
    """Exact closest surface point for every row of ``X`` (k, 3) (the tree of :func:`pack`)."""
    stack = np.empty((128, 2))
    for i in range(X.shape[0]):
        f, u, v, w, q0, q1, q2, d = nearest(nodes, tris, order, X[i, 0], X[i, 1], X[i, 2], np.inf, stack)
        out_face[i] = f
        out_bary[i, 0] = u
        out_bary[i, 1] = v
        out_bary[i, 2] = w
        out_pos[i, 0] = q0
        out_pos[i, 1] = q1
        out_pos[i, 2] = q2
        out_dist[i] = d


@njit(cache=True)
def distance_within(nodes, tris, order, x, within):
    """Exact distance from ``x`` (3,) to the surface if it is at most ``within``, else ``inf``
    (the descent prunes at ``within`` from the start: a far point costs a few boxes)."""
    stack = np.empty((128, 2))
    d = nearest(nodes, tris, order, x[0], x[1], x[2], np.nextafter(within, np.inf), stack)[7]
    return d if d <= within else np.inf
