"""Exact polyhedral log map from windows of the wavefront (compiled, numba ``cache=True``;
the module was ``_windows.py``).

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
  no window needed is lost;
* a query ``y`` in face ``f`` takes the minimum over the windows stored in ``f`` that
  see ``y`` through their interval, the saddle/boundary vertices of ``f``
  (``D(v) + |y - v|``) and ``g`` if it lies on ``f``.  The direction is towards the
  winning pseudo-source's image, the length ``sigma + |y - s|``.

Transport along the path is the product of the hinge rotations about the crossed
edges (stored per window) and, where the path passes through a pseudo-source vertex,
the rotation that keeps the vector's angle to the path (incoming tangent onto
outgoing tangent, normal onto normal), then the vertex's own path onward (stored
per pseudo-source vertex, built in order of increasing distance).

All arrays of one structure travel together as a :class:`Windows` tuple.
"""

from __future__ import annotations

import heapq
from typing import NamedTuple

import numpy as np
from numba import njit
from numpy.lib.stride_tricks import as_strided


#: pseudo-source kinds stored in ``links[:, 2]`` besides a vertex index
CENTRE = -1  #: a window lit by the centre g
DIRECT = -2  #: the centre itself, on the face (no visibility test)

#: columns of a window itself: source (x, y), sigma, interval end p (x, y), end q (x, y)
WINDOW_COLUMNS = 7
#: columns of ``Windows.geometry``: the window, then its pseudo-source (``links[:, 2]`` as a float): one
#: 64-byte row per window, all a query reads of it (:func:`best_candidate`)
GEOMETRY_COLUMNS = 8
#: the column of ``Windows.geometry`` holding the pseudo-source
SOURCE_COLUMN = 7
#: columns of ``Windows.links``: face entered, entry edge (local index of its opposite vertex),
#: pseudo-source (vertex, CENTRE or DIRECT), face the pseudo-source lit first, parent window
LINK_COLUMNS = 5

#: relative tolerance of the visibility and trimming tests (lengths of the radius' order)
TOL = 1e-11
#: a window narrower than this share of its edge is dropped: what it lights is a ray
#: (through a vertex), and a strip that narrow next to the other candidates changes
#: no distance by more than about that share of an edge
MIN_WIDTH = 1e-7
#: visibility slack (multiple of TOL) of the second look for a point no window sees
SLIVER_SLACK = 1e5
#: a new window survives on an edge only where it is shorter than the windows already
#: there by this share of the reach (the old ones give way where they are longer at
#: all): near-ties of many strips (noisy scans) then stay one window, at a cost of at
#: most this much length
MARGIN = 1e-11


class Windows(NamedTuple):
    """The arrays of one structure's windows (or of several, packed; see :func:`pack`).

    Attributes
    ----------
    face_start : array, shape (a, m + 1) int64
        Windows of face ``f`` for structure ``i`` are rows
        ``face_start[i, f]:face_start[i, f + 1]`` (``a`` structures packed, 1 for one).
    geometry : array, shape (w, 8)
        Source (x, y) in the face's frame, ``sigma``, interval ends p and q (x, y), and
        the pseudo-source (``links[:, 2]`` as a float, beside what a query reads with it).
    transport : array, shape (w, 3, 3)
        Transport from the face's plane to the plane of the face the pseudo-source lit
        first (for the centre: to the centre's face).
    links : array, shape (w, 5) int64
        Face, entry edge, pseudo-source, first lit face, parent window (-1 for a seed).
    frame_row : array, shape (a, n) int64
        Row of ``source_frames`` of each pseudo-source vertex, -1 for the other vertices.
    source_frames : array, shape (k, 3, 3)
        Per pseudo-source vertex: its outgoing frame ``[b, n x b, n]`` (columns)
        carried on to the centre's plane.
    distance : array, shape (a, n)
        Exact vertex distances (``inf`` outside the reach).
    reach : array, shape (a,)
        Every answer shorter than ``reach`` is exact; longer ones are flagged.
    """

    face_start: np.ndarray
    geometry: np.ndarray
    transport: np.ndarray
    links: np.ndarray
    frame_row: np.ndarray
    source_frames: np.ndarray
    distance: np.ndarray
    reach: np.ndarray


class PropagationMesh(NamedTuple):
    """What the propagation reads of a mesh (:class:`meshdmp.mesh.Mesh`'s arrays)."""

    faces: np.ndarray  #: (m, 3) int64
    normals: np.ndarray  #: (m, 3)
    frames: np.ndarray  #: (m, 2, 3): :attr:`Mesh.face_frames`
    adjacency: np.ndarray  #: (m, 3) int64: the neighbour across the edge opposite each corner, -1 on the boundary
    coords: np.ndarray  #: (m, 3, 2): :attr:`Mesh.face_coords`
    vertex_faces_start: np.ndarray  #: (n + 1,) int64: :attr:`Mesh.vertex_faces`
    vertex_faces: np.ndarray  #: (3m,) int64
    vertex_local: np.ndarray  #: (3m,) int64


class Seeds(NamedTuple):
    """The centre's windows the wavefront starts from.

    ``links[i, 0]`` is the face a seed is *emitted from* (one holding the centre),
    ``[i, 1]`` the edge it lights (local index of its opposite vertex: the whole edge, from
    a source inside or at a corner of the face), ``[i, 2]`` the pseudo-source
    (:data:`CENTRE`), ``[i, 3]`` the same face; ``geometry[i, :3]`` its source and sigma in
    the face frame.  The ``direct_*`` rows are the centre itself on each face holding it
    (kind :data:`DIRECT`), put first in the structure; ``direct_transport`` the transport
    from that face to the centre's.
    """

    geometry: np.ndarray  #: (k, 7)
    links: np.ndarray  #: (k, 5) int64
    direct_geometry: np.ndarray  #: (d, 7)
    direct_transport: np.ndarray  #: (d, 3, 3)
    direct_links: np.ndarray  #: (d, 5) int64


# ------------------------------------------------------------ the buffers
#: ints at the head of a structure's int buffer: faces, vertices, windows, then the count
#: of the queries it answered (its cache's hits, :data:`HITS`)
HEAD = 4
#: the slot of the hit count in a structure's int buffer
HITS = 3


@njit(cache=True)
def _new_buffers(m, n, w):
    """A structure's two flat buffers: floats ``[geometry (8w) | transport (9w) | distance (n) | reach]`` and
    ints ``[m, n, w, hits | face_start (m + 1) | links (5w) | frame_row (n) | covered (m)]``, so a
    compiled query takes a structure in two arguments (:func:`windows_of`)."""
    fb = np.empty(w * (GEOMETRY_COLUMNS + 9) + n + 1)
    ib = np.zeros(HEAD + m + 1 + LINK_COLUMNS * w + n + m, dtype=np.int64)
    ib[0] = m
    ib[1] = n
    ib[2] = w
    return fb, ib


@njit(cache=True, inline="always")
def rows_view(buf, o, n, k):
    """``buf[o:o + n k]`` as an (n, k) array (a view by strides: no reshape call, which
    costs ~25 ns each, a tenth of a warm query's work for the dozen views it takes)."""
    s = buf.itemsize
    return as_strided(buf[o:o + n * k], shape=(n, k), strides=(k * s, s))


@njit(cache=True, inline="always")
def blocks_view(buf, o, n, k, j):
    """``buf[o:o + n k j]`` as an (n, k, j) array (a view, as :func:`rows_view`)."""
    s = buf.itemsize
    return as_strided(buf[o:o + n * k * j], shape=(n, k, j), strides=(k * j * s, j * s, s))


@njit(cache=True, inline="always")
def windows_of(fb, ib, q):
    """The :class:`Windows` held in a structure's buffers (views, O(1)); ``q`` its
    pseudo-source frames (k, 3, 3) (``source_frames``), kept apart (only the transport reads them)."""
    m = ib[0]
    n = ib[1]
    w = ib[2]
    wf = rows_view(fb, 0, w, GEOMETRY_COLUMNS)
    o = GEOMETRY_COLUMNS * w
    wr = blocks_view(fb, o, w, 3, 3)
    o += 9 * w
    d = rows_view(fb, o, 1, n)
    reach = fb[o + n:o + n + 1]
    i = HEAD
    face_start = rows_view(ib, i, 1, m + 1)
    i += m + 1
    wi = rows_view(ib, i, w, LINK_COLUMNS)
    vq = rows_view(ib, i + LINK_COLUMNS * w, 1, n)
    return Windows(face_start, wf, wr, wi, vq, q, d, reach)


@njit(cache=True, inline="always")
def is_covered(ib, f):
    """Whether face ``f`` is covered (the int buffer's last ``m`` entries)."""
    return ib[ib.shape[0] - ib[0] + f] != 0


# ----------------------------------------------------------------- propagation
@njit(cache=True, inline="always")
def _cross2(ax, ay, bx, by):
    return ax * by - ay * bx


@njit(cache=True)
def _trim_at(sx, sy, sigma, e0x, e0y, e1x, e1y, d0, ta, tb, tol):
    """Smallest ``t`` in ``[ta, tb]`` from which ``sigma + |x(t) - s| <= d0 + t L + tol``
    along ``x(t) = e0 + t (e1 - e0)`` (the route through ``e0`` at distance ``d0``);
    ``tb + 1`` if none.  The left side minus ``t L`` does not increase with ``t``."""
    if not np.isfinite(d0):
        return ta
    ex = e1x - e0x
    ey = e1y - e0y
    L = np.sqrt(ex * ex + ey * ey)

    def g(t):
        return sigma + np.sqrt((e0x + t * ex - sx) ** 2 + (e0y + t * ey - sy) ** 2) - t * L - d0 - tol

    if g(ta) <= 0.0:
        return ta
    if g(tb) > 0.0:
        return tb + 1.0
    c = d0 + tol - sigma
    wx = e0x - sx
    wy = e0y - sy
    den = 2.0 * (ex * wx + ey * wy - c * L)
    t = ta
    if den != 0.0:
        t = (c * c - wx * wx - wy * wy) / den
    if not (t >= ta):
        t = ta
    if t > tb:
        t = tb
    return t


@njit(cache=True)
def _lit_interval(sx, sy, px, py, qx, qy, e0x, e0y, e1x, e1y):
    """Interval ``[ta, tb]`` of ``t`` with ``e0 + t (e1 - e0)`` inside the wedge from ``s``
    through ``[p, q]`` (``ta > tb`` when empty)."""
    ax = px - sx
    ay = py - sy
    bx = qx - sx
    by = qy - sy
    if _cross2(ax, ay, bx, by) < 0.0:
        ax, ay, bx, by = bx, by, ax, ay
    ex = e1x - e0x
    ey = e1y - e0y
    wx = e0x - sx
    wy = e0y - sy
    scale = (np.sqrt(ax * ax + ay * ay) + np.sqrt(ex * ex + ey * ey)) * (
        np.sqrt(bx * bx + by * by) + np.sqrt(ex * ex + ey * ey))
    eps = 1e-12 * scale
    ta = 0.0
    tb = 1.0
    # cross(a, w + t e) >= -eps and cross(w + t e, b) >= -eps, each linear in t
    for side in range(2):
        if side == 0:
            c0 = _cross2(ax, ay, wx, wy) + eps
            c1 = _cross2(ax, ay, ex, ey)
        else:
            c0 = _cross2(wx, wy, bx, by) + eps
            c1 = _cross2(ex, ey, bx, by)
        if c1 > 0.0:
            ta = max(ta, -c0 / c1)
        elif c1 < 0.0:
            tb = min(tb, -c0 / c1)
        elif c0 < 0.0:
            return 1.0, 0.0
    return ta, tb


@njit(cache=True)
def _seg_min_dist(sx, sy, ax, ay, bx, by):
    ex = bx - ax
    ey = by - ay
    ee = ex * ex + ey * ey
    t = 0.0
    if ee > 0.0:
        t = ((sx - ax) * ex + (sy - ay) * ey) / ee
        t = min(max(t, 0.0), 1.0)
    return np.sqrt((ax + t * ex - sx) ** 2 + (ay + t * ey - sy) ** 2)


@njit(cache=True)
def _to_neighbour(P2, F, h, k, hn, x, y):
    """2-D point ``(x, y)`` of face ``h``'s frame in the frame of ``hn``, its neighbour
    across the edge opposite local vertex ``k`` (rigid: the unfolding), and the
    unfolding's rotation ``(c, s)`` (vectors: ``(c dx - s dy, s dx + c dy)``)."""
    va = F[h, (k + 1) % 3]
    vb = F[h, (k + 2) % 3]
    ka = 0
    kb = 0
    for i in range(3):
        if F[hn, i] == va:
            ka = i
        elif F[hn, i] == vb:
            kb = i
    pax = P2[h, (k + 1) % 3, 0]
    pay = P2[h, (k + 1) % 3, 1]
    ux = P2[h, (k + 2) % 3, 0] - pax
    uy = P2[h, (k + 2) % 3, 1] - pay
    qax = P2[hn, ka, 0]
    qay = P2[hn, ka, 1]
    wx = P2[hn, kb, 0] - qax
    wy = P2[hn, kb, 1] - qay
    ll = ux * ux + uy * uy
    c = (ux * wx + uy * wy) / ll
    s = (ux * wy - uy * wx) / ll
    dx = x - pax
    dy = y - pay
    return qax + c * dx - s * dy, qay + s * dx + c * dy, c, s


@njit(cache=True)
def _h(s1x, s1y, sg1, s2x, s2y, sg2, e0x, e0y, ex, ey, t):
    x = e0x + t * ex
    y = e0y + t * ey
    return sg1 + np.sqrt((x - s1x) ** 2 + (y - s1y) ** 2) - sg2 - np.sqrt((x - s2x) ** 2 + (y - s2y) ** 2)


@njit(cache=True)
def _beaten_until(s1x, s1y, sg1, s2x, s2y, sg2, e0x, e0y, e1x, e1y, t0, t1, tol):
    """Smallest ``t`` in ``[t0, t1]`` at which window 1 is no longer longer than window 2
    by more than ``tol`` along ``e0 + t (e1 - e0)`` (``t0`` if it is not at ``t0``;
    ``t1 + 1`` if it is longer on the whole of ``[t0, t1]``).  The crossings of
    ``sigma1 + |x - s1| = sigma2 + |x - s2| + tol`` are the real roots of a quadratic
    (squared twice); each piece between them is tested at its middle."""
    ex = e1x - e0x
    ey = e1y - e0y
    h0 = _h(s1x, s1y, sg1, s2x, s2y, sg2, e0x, e0y, ex, ey, t0)
    if h0 <= tol:
        return t0
    dl = sg2 + tol - sg1
    p1x = e0x - s1x
    p1y = e0y - s1y
    p2x = e0x - s2x
    p2y = e0y - s2y
    A = (p1x * p1x + p1y * p1y) - (p2x * p2x + p2y * p2y) - dl * dl
    B = 2.0 * (ex * (p1x - p2x) + ey * (p1y - p2y))
    L2 = ex * ex + ey * ey
    ep2 = ex * p2x + ey * p2y
    qa = B * B - 4.0 * dl * dl * L2
    qb = 2.0 * B * A - 8.0 * dl * dl * ep2
    qc = A * A - 4.0 * dl * dl * (p2x * p2x + p2y * p2y)
    r1 = np.inf
    r2 = np.inf
    if qa != 0.0:
        disc = max(qb * qb - 4.0 * qa * qc, 0.0)  # a double root (equal sigmas) may round below 0
        if True:
            sq = np.sqrt(disc)
            qq = -0.5 * (qb + (sq if qb >= 0.0 else -sq))
            r1 = qq / qa
            r2 = qc / qq if qq != 0.0 else np.inf
    elif qb != 0.0:
        r1 = -qc / qb
    if r2 < r1:
        r1, r2 = r2, r1
    for k in range(2):
        r = r1 if k == 0 else r2
        if not (r > t0 and r <= t1):
            continue
        nxt = t1
        if k == 0 and r2 > r and r2 < t1:
            nxt = r2
        # (a crossing at the end of the interval shows only there, if round-off moves h(r))
        if _h(s1x, s1y, sg1, s2x, s2y, sg2, e0x, e0y, ex, ey, 0.5 * (r + nxt)) <= tol or (
                _h(s1x, s1y, sg1, s2x, s2y, sg2, e0x, e0y, ex, ey, r) <= tol) or (
                nxt == t1 and _h(s1x, s1y, sg1, s2x, s2y, sg2, e0x, e0y, ex, ey, t1) <= tol):
            return r
    # no crossing found: make sure (round-off in the quadratic must not drop a window
    # where it is the shorter one).  Bounds on h's derivatives over the interval can
    # prove it above tol throughout from its values at the ends: |h'| <= L |u1 - u2|
    # <= L min(2, 2 |s1 - s2| / r1) (u the unit vectors from the sources, r the least
    # distances from them to the interval) and h'' >= -L^2 / r2; else refine the first
    # of 16 samples that is not beaten
    L = np.sqrt(L2)
    dt = t1 - t0
    x0 = e0x + t0 * ex
    y0 = e0y + t0 * ey
    x1 = e0x + t1 * ex
    y1 = e0y + t1 * ey
    r1 = _seg_min_dist(s1x, s1y, x0, y0, x1, y1)
    slope = L * min(2.0, 2.0 * np.sqrt((s1x - s2x) ** 2 + (s1y - s2y) ** 2) / r1) if r1 > 0.0 else 2.0 * L
    if h0 - tol > slope * dt:
        return t1 + 1.0
    h1 = _h(s1x, s1y, sg1, s2x, s2y, sg2, e0x, e0y, ex, ey, t1)
    if abs(h1 - tol) <= 1e-3 * abs(tol):
        # a tie at t1 (where the other window was trimmed before: round-off in the
        # quadratic, badly conditioned for near sigmas, hides that root), h falling into
        # it: h - tol has at most two roots, so none before t1 (h would rise into t1)
        a1 = np.sqrt((x1 - s1x) ** 2 + (y1 - s1y) ** 2)
        a2 = np.sqrt((x1 - s2x) ** 2 + (y1 - s2y) ** 2)
        if a1 > 0.0 and a2 > 0.0 and (ex * (x1 - s1x) + ey * (y1 - s1y)) / a1 < (
                ex * (x1 - s2x) + ey * (y1 - s2y)) / a2:
            return t1 + 1.0
    if h1 > tol:
        if 0.5 * (h0 + h1) - tol > 0.5 * slope * dt:
            return t1 + 1.0
        r2 = _seg_min_dist(s2x, s2y, x0, y0, x1, y1)
        if r2 > 0.0 and min(h0, h1) - tol > L2 / r2 * dt * dt / 8.0:
            return t1 + 1.0
    prev = t0
    for k in range(1, 17):
        t = t0 + (t1 - t0) * k / 16.0 if k < 16 else t1
        if (h1 if k == 16 else _h(s1x, s1y, sg1, s2x, s2y, sg2, e0x, e0y, ex, ey, t)) <= tol:
            lo = prev
            hi = t
            while hi - lo > 1e-12:  # of the edge: far below MIN_WIDTH
                mid = 0.5 * (lo + hi)
                if _h(s1x, s1y, sg1, s2x, s2y, sg2, e0x, e0y, ex, ey, mid) <= tol:
                    hi = mid
                else:
                    lo = mid
            return lo
        prev = t
    return t1 + 1.0


@njit(cache=True)
def _trim_by(wf, a, b, P2, h, j, tol):
    """Trim window ``a``'s interval (columns 7, 8: ``t`` along face ``h``'s edge ``j``)
    from both ends to where window ``b`` is not shorter by more than ``tol``; only
    where ``b`` lights too.  Returns False if nothing of ``a`` is left."""
    ta = wf[a, 7]
    tb = wf[a, 8]
    ua = wf[b, 7]
    ub = wf[b, 8]
    lo = max(ta, ua)
    hi = min(tb, ub)
    if hi <= lo:
        return True
    e0x = P2[h, (j + 1) % 3, 0]
    e0y = P2[h, (j + 1) % 3, 1]
    e1x = P2[h, (j + 2) % 3, 0]
    e1y = P2[h, (j + 2) % 3, 1]
    if lo == ta:  # from the start of a
        t = _beaten_until(wf[a, 0], wf[a, 1], wf[a, 2], wf[b, 0], wf[b, 1], wf[b, 2],
                          e0x, e0y, e1x, e1y, lo, hi, tol)
        if t > hi:
            t = hi if hi < tb else tb + 1.0
        ta = t
    if ta <= tb and hi == tb:  # from the end of a (u = 1 - t)
        u = _beaten_until(wf[a, 0], wf[a, 1], wf[a, 2], wf[b, 0], wf[b, 1], wf[b, 2],
                          e1x, e1y, e0x, e0y, 1.0 - hi, 1.0 - max(lo, ta), tol)
        if u > 1.0 - max(lo, ta):
            u = 1.0 - lo if lo > ta else 1.0 - ta + 1.0
        tb = 1.0 - u
    if tb - ta <= MIN_WIDTH:
        return False
    wf[a, 7] = ta
    wf[a, 8] = tb
    wf[a, 3] = e0x + ta * (e1x - e0x)
    wf[a, 4] = e0y + ta * (e1y - e0y)
    wf[a, 5] = e0x + tb * (e1x - e0x)
    wf[a, 6] = e0y + tb * (e1y - e0y)
    return True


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
                ta, tb = _lit_interval(sx, sy, px, py, qx, qy, e0x, e0y, e1x, e1y)
                if ta > tb:
                    continue
                if ek == 0 and tb == 1.0:  # the far corner is inside the wedge: a real path
                    _relax(D, ps, heap, F[h, b], sigma + np.sqrt((e1x - sx) ** 2 + (e1y - sy) ** 2), reach)
            hn = ADJ[h, k]
            if hn < 0:
                continue
            ta = _trim_at(sx, sy, sigma, e0x, e0y, e1x, e1y, D[F[h, a]], ta, tb, tol)
            if ta > tb:
                continue
            # the route through e1: the same test from the other end (u = 1 - t)
            u = _trim_at(sx, sy, sigma, e1x, e1y, e0x, e0y, D[F[h, b]], 1.0 - tb, 1.0 - ta, tol)
            if u > 1.0 - ta:
                continue
            tb = 1.0 - u
            if tb - ta <= MIN_WIDTH:
                continue  # a ray (through a vertex): lights no area
            ax_ = e0x + ta * (e1x - e0x)
            ay_ = e0y + ta * (e1y - e0y)
            bx_ = e0x + tb * (e1x - e0x)
            by_ = e0y + tb * (e1y - e0y)
            dmin = sigma + _seg_min_dist(sx, sy, ax_, ay_, bx_, by_)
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
            nsx, nsy, uc, us = _to_neighbour(P2, F, h, k, hn, sx, sy)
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
                if not _trim_by(wf, n, o, P2, hn, jn, -margin):
                    keep = False
                    break
                if not _trim_by(wf, o, n, P2, hn, jn, tol):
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
    fb, ib = _new_buffers(n_faces, n_vertices, total)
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


# ----------------------------------------------------------------------- query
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
            o = _cross2(ax, ay, bx, by)
            if o < 0.0:
                ax, ay, bx, by = bx, by, ax, ay
            eps = slack * TOL * (np.sqrt(ax * ax + ay * ay) + np.sqrt(bx * bx + by * by)) * r
            if _cross2(ax, ay, dx, dy) < -eps or _cross2(dx, dy, bx, by) < -eps:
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
