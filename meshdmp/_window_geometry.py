"""The 2-D geometry of a window on an edge, in a face's frame (compiled, numba
``cache=True``): the part of an edge inside a window's wedge (:func:`lit_interval`), the
trims against the route through an end vertex (:func:`trim_at`) and against another window
on the same edge (:func:`beaten_until`, :func:`trim_by`), and the unfolding into the
neighbouring face's frame (:func:`to_neighbour`); what :func:`meshdmp._window_propagation.propagate`
does to each window it pushes on.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ._window_arrays import MIN_WIDTH, cross2


@njit(cache=True)
def trim_at(sx, sy, sigma, e0x, e0y, e1x, e1y, d0, ta, tb, tol):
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
def lit_interval(sx, sy, px, py, qx, qy, e0x, e0y, e1x, e1y):
    """Interval ``[ta, tb]`` of ``t`` with ``e0 + t (e1 - e0)`` inside the wedge from ``s``
    through ``[p, q]`` (``ta > tb`` when empty)."""
    ax = px - sx
    ay = py - sy
    bx = qx - sx
    by = qy - sy
    if cross2(ax, ay, bx, by) < 0.0:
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
            c0 = cross2(ax, ay, wx, wy) + eps
            c1 = cross2(ax, ay, ex, ey)
        else:
            c0 = cross2(wx, wy, bx, by) + eps
            c1 = cross2(ex, ey, bx, by)
        if c1 > 0.0:
            ta = max(ta, -c0 / c1)
        elif c1 < 0.0:
            tb = min(tb, -c0 / c1)
        elif c0 < 0.0:
            return 1.0, 0.0
    return ta, tb


@njit(cache=True)
def seg_min_dist(sx, sy, ax, ay, bx, by):
    ex = bx - ax
    ey = by - ay
    ee = ex * ex + ey * ey
    t = 0.0
    if ee > 0.0:
        t = ((sx - ax) * ex + (sy - ay) * ey) / ee
        t = min(max(t, 0.0), 1.0)
    return np.sqrt((ax + t * ex - sx) ** 2 + (ay + t * ey - sy) ** 2)


@njit(cache=True)
def to_neighbour(P2, F, h, k, hn, x, y):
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
def beaten_until(s1x, s1y, sg1, s2x, s2y, sg2, e0x, e0y, e1x, e1y, t0, t1, tol):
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
    r1 = seg_min_dist(s1x, s1y, x0, y0, x1, y1)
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
        r2 = seg_min_dist(s2x, s2y, x0, y0, x1, y1)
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
def trim_by(wf, a, b, P2, h, j, tol):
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
        t = beaten_until(wf[a, 0], wf[a, 1], wf[a, 2], wf[b, 0], wf[b, 1], wf[b, 2],
                          e0x, e0y, e1x, e1y, lo, hi, tol)
        if t > hi:
            t = hi if hi < tb else tb + 1.0
        ta = t
    if ta <= tb and hi == tb:  # from the end of a (u = 1 - t)
        u = beaten_until(wf[a, 0], wf[a, 1], wf[a, 2], wf[b, 0], wf[b, 1], wf[b, 2],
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
