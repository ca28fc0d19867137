"""Compiled kernels behind the mesh operators (numba, ``cache=True``).

Conventions shared by every kernel:

* ``V`` (n, 3) float64 vertices, ``F`` (m, 3) int64 faces, consistently oriented.
* ``FN`` (m, 3) unit face normals.
* ``ADJ`` (m, 3) int64: ``ADJ[f, j]`` is the face across the edge *opposite* local
  vertex ``j`` of face ``f`` (the edge ``F[f, j+1] -> F[f, j+2]``), or -1 on the
  mesh boundary.
* a surface point is ``(face, bary)`` with ``bary`` (3,) barycentric coordinates.

The exponential map is the *straightest geodesic* walk (Polthier & Schmies): the
paper's Algorithm 1 with the leftover vector *rotated about the crossed edge*
(hinge unfolding) instead of projected and renormalised, which would change its
angle with the edge (see DESIGN-NOTES §2).  The product of the hinge rotations met
on the way is the discrete Levi-Civita parallel transport along the walk.
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: barycentric tolerance under which an exit point counts as "at a vertex"
VERTEX_EPS = 1e-10
#: hard bound on the faces one walk may cross (a walk never runs away)
MAX_CROSSINGS = 1_000_000


@njit(cache=True, inline="always")
def _cross(a, b):
    return np.array(
        (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])
    )


@njit(cache=True, inline="always")
def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(cache=True, inline="always")
def mv3(R, v):
    """``R @ v`` for a 3x3 matrix, without BLAS (a call per step costs more than the product)."""
    out = np.empty(3)
    for i in range(3):
        out[i] = R[i, 0] * v[0] + R[i, 1] * v[1] + R[i, 2] * v[2]
    return out


@njit(cache=True, inline="always")
def mtv3(R, v):
    """``R.T @ v`` for a 3x3 matrix."""
    out = np.empty(3)
    for i in range(3):
        out[i] = R[0, i] * v[0] + R[1, i] * v[1] + R[2, i] * v[2]
    return out


@njit(cache=True, inline="always")
def mm3(A, B):
    """``A @ B`` for 3x3 matrices."""
    out = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            out[i, j] = A[i, 0] * B[0, j] + A[i, 1] * B[1, j] + A[i, 2] * B[2, j]
    return out


@njit(cache=True)
def tangent_part(v, n):
    """``v - (v . n) n``: the component of ``v`` in the plane normal to unit ``n``."""
    d = v[0] * n[0] + v[1] * n[1] + v[2] * n[2]
    return v - d * n


@njit(cache=True)
def bary_direction(V, F, f, r):
    """Rate of change of the barycentric coordinates of face ``f`` along ``r`` (3,)."""
    A = V[F[f, 0]]
    e1 = V[F[f, 1]] - A
    e2 = V[F[f, 2]] - A
    g11 = _dot(e1, e1)
    g12 = _dot(e1, e2)
    g22 = _dot(e2, e2)
    det = g11 * g22 - g12 * g12
    b1 = _dot(r, e1)
    b2 = _dot(r, e2)
    d1 = (g22 * b1 - g12 * b2) / det
    d2 = (g11 * b2 - g12 * b1) / det
    out = np.empty(3)
    out[0] = -d1 - d2
    out[1] = d1
    out[2] = d2
    return out


@njit(cache=True)
def bary_position(V, F, f, bary):
    """Cartesian position of the surface point ``(f, bary)``."""
    return bary[0] * V[F[f, 0]] + bary[1] * V[F[f, 1]] + bary[2] * V[F[f, 2]]


@njit(cache=True)
def project_to_face_plane(FN, f, v):
    """Norm-preserving projection of ``v`` onto the plane of face ``f``."""
    n = FN[f]
    w = v - _dot(v, n) * n
    nw = np.sqrt(_dot(w, w))
    nv = np.sqrt(_dot(v, v))
    if nw < 1e-300:
        return w * 0.0
    return w * (nv / nw)


@njit(cache=True)
def hinge_rotation(V, F, FN, f, j, g):
    """Rotation (3, 3) about the edge opposite vertex ``j`` of ``f`` taking face
    ``f``'s plane onto face ``g``'s (it maps ``FN[f]`` to ``FN[g]`` and fixes the edge)."""
    a = V[F[f, (j + 1) % 3]]
    b = V[F[f, (j + 2) % 3]]
    e = b - a
    e = e / np.sqrt(_dot(e, e))
    nf = FN[f]
    ng = FN[g]
    mf = _cross(nf, e)
    mg = _cross(ng, e)
    R = np.empty((3, 3))
    for r in range(3):
        for c in range(3):
            R[r, c] = e[r] * e[c] + mg[r] * mf[c] + ng[r] * nf[c]
    return R


@njit(cache=True)
def walk(V, F, FN, ADJ, face, bary, vec, path, record):
    """Straightest-geodesic walk from ``(face, bary)`` along ``vec`` (in the face plane).

    Parameters
    ----------
    path : array, shape (k, 3)
        Scratch space for the polyline (start, edge crossings, end) when ``record``.

    Returns
    -------
    face, bary (3,), position (3,), hit_boundary, travelled, R (3, 3), direction (3,), n_path
        ``R`` is the parallel transport from the start face's plane to the end
        face's plane along the walk (product of hinge rotations); ``direction`` is
        the unit direction of travel at the end (in the end face); ``n_path`` the
        number of rows of ``path`` written.  On the boundary the walk stops at the
        crossing point (inside the mesh, on the boundary edge) and the leftover
        length is not travelled: ``hit_boundary`` is True.  A walk that reaches a
        vertex steps off it along the crossed edge by ``VERTEX_EPS`` (barycentric).

    Notes
    -----
    Written with scalars: the per-crossing work allocates nothing (three small
    arrays per walk), which makes a crossing cost tens of nanoseconds.
    """
    lam = bary.copy()
    r0 = vec[0]
    r1 = vec[1]
    r2 = vec[2]
    R = np.eye(3)
    travelled = 0.0
    n_path = 0
    length = np.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
    direction = np.zeros(3)
    if length > 0.0:
        direction[0] = r0 / length
        direction[1] = r1 / length
        direction[2] = r2 / length
    if record:
        path[0] = bary_position(V, F, face, lam)
        n_path = 1
    if length == 0.0:
        return face, lam, bary_position(V, F, face, lam), False, 0.0, R, direction, n_path
    entered = -1
    for _ in range(MAX_CROSSINGS):
        # barycentric rate along r (inline bary_direction)
        i0 = F[face, 0]
        i1 = F[face, 1]
        i2 = F[face, 2]
        ax = V[i0, 0]
        ay = V[i0, 1]
        az = V[i0, 2]
        e1x = V[i1, 0] - ax
        e1y = V[i1, 1] - ay
        e1z = V[i1, 2] - az
        e2x = V[i2, 0] - ax
        e2y = V[i2, 1] - ay
        e2z = V[i2, 2] - az
        g11 = e1x * e1x + e1y * e1y + e1z * e1z
        g12 = e1x * e2x + e1y * e2y + e1z * e2z
        g22 = e2x * e2x + e2y * e2y + e2z * e2z
        det = g11 * g22 - g12 * g12
        b1 = r0 * e1x + r1 * e1y + r2 * e1z
        b2 = r0 * e2x + r1 * e2y + r2 * e2z
        d1 = (g22 * b1 - g12 * b2) / det
        d2 = (g11 * b2 - g12 * b1) / det
        d0 = -d1 - d2
        tmin = np.inf
        jmin = -1
        for j in range(3):
            dj = d0 if j == 0 else (d1 if j == 1 else d2)
            if dj < 0.0:
                if j == entered and lam[j] <= VERTEX_EPS:
                    continue  # grazing the edge just crossed: do not bounce back
                t = lam[j] / (-dj)
                if t < tmin:
                    tmin = t
                    jmin = j
        rl = np.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
        if jmin < 0 or tmin >= 1.0:
            lam[0] += d0
            lam[1] += d1
            lam[2] += d2
            ssum = 0.0
            for k in range(3):
                if lam[k] < 0.0:
                    lam[k] = 0.0
                ssum += lam[k]
            for k in range(3):
                lam[k] /= ssum
            travelled += rl
            pos = bary_position(V, F, face, lam)
            if record:
                path[n_path] = pos
                n_path += 1
            if rl > 0.0:
                direction[0] = r0 / rl
                direction[1] = r1 / rl
                direction[2] = r2 / rl
            return face, lam, pos, False, travelled, R, direction, n_path
        # move to the exit edge (opposite vertex jmin)
        lam[0] += tmin * d0
        lam[1] += tmin * d1
        lam[2] += tmin * d2
        lam[jmin] = 0.0
        ja = (jmin + 1) % 3
        jb = (jmin + 2) % 3
        la = lam[ja]
        lb = lam[jb]
        if la < 0.0:
            la = 0.0
        if lb < 0.0:
            lb = 0.0
        ssum = la + lb
        la /= ssum
        lb /= ssum
        travelled += tmin * rl
        r0 *= 1.0 - tmin
        r1 *= 1.0 - tmin
        r2 *= 1.0 - tmin
        nxt = ADJ[face, jmin]
        if nxt < 0:
            lam[ja] = la
            lam[jb] = lb
            pos = bary_position(V, F, face, lam)
            if record:
                path[n_path] = pos
                n_path += 1
            rr = np.sqrt(max(r0 * r0 + r1 * r1 + r2 * r2, 1e-300))
            if rl > 0.0:
                direction[0] = r0 / rr
                direction[1] = r1 / rr
                direction[2] = r2 / rr
            return face, lam, pos, True, travelled, R, direction, n_path
        # a walk through a vertex: step off it along the edge (documented rule)
        if la < VERTEX_EPS:
            la = VERTEX_EPS
            lb = 1.0 - VERTEX_EPS
        elif lb < VERTEX_EPS:
            lb = VERTEX_EPS
            la = 1.0 - VERTEX_EPS
        va = F[face, ja]
        vb = F[face, jb]
        # hinge rotation about the edge va -> vb taking face's plane onto nxt's
        ex = V[vb, 0] - V[va, 0]
        ey = V[vb, 1] - V[va, 1]
        ez = V[vb, 2] - V[va, 2]
        en = np.sqrt(ex * ex + ey * ey + ez * ez)
        ex /= en
        ey /= en
        ez /= en
        nfx = FN[face, 0]
        nfy = FN[face, 1]
        nfz = FN[face, 2]
        ngx = FN[nxt, 0]
        ngy = FN[nxt, 1]
        ngz = FN[nxt, 2]
        mfx = nfy * ez - nfz * ey
        mfy = nfz * ex - nfx * ez
        mfz = nfx * ey - nfy * ex
        mgx = ngy * ez - ngz * ey
        mgy = ngz * ex - ngx * ez
        mgz = ngx * ey - ngy * ex
        # r <- Rs r
        ce = r0 * ex + r1 * ey + r2 * ez
        cm = r0 * mfx + r1 * mfy + r2 * mfz
        cn = r0 * nfx + r1 * nfy + r2 * nfz
        r0 = ce * ex + cm * mgx + cn * ngx
        r1 = ce * ey + cm * mgy + cn * ngy
        r2 = ce * ez + cm * mgz + cn * ngz
        # R <- Rs R, column by column
        for c in range(3):
            x0 = R[0, c]
            x1 = R[1, c]
            x2 = R[2, c]
            ce = x0 * ex + x1 * ey + x2 * ez
            cm = x0 * mfx + x1 * mfy + x2 * mfz
            cn = x0 * nfx + x1 * nfy + x2 * nfz
            R[0, c] = ce * ex + cm * mgx + cn * ngx
            R[1, c] = ce * ey + cm * mgy + cn * ngy
            R[2, c] = ce * ez + cm * mgz + cn * ngz
        ent = -1
        for k in range(3):
            vk = F[nxt, k]
            if vk == va:
                lam[k] = la
            elif vk == vb:
                lam[k] = lb
            else:
                lam[k] = 0.0
                ent = k
        face = nxt
        entered = ent
        if record and n_path < path.shape[0] - 1:
            path[n_path] = bary_position(V, F, face, lam)
            n_path += 1
    pos = bary_position(V, F, face, lam)
    return face, lam, pos, True, travelled, R, direction, n_path


@njit(cache=True)
def log_from_image(S, C, f, y):
    """``Log_y(g)`` for ``y`` on face ``f`` from the face's unfolded source image.

    ``S[f]`` is the centre ``g`` unfolded into the plane of face ``f`` and ``C[f]``
    the trilateration residual (0 where the three vertex distances come from one
    straight unfolding, the exact polyhedral case): length
    ``sqrt(|S - y|^2 - C)``, direction ``S - y``.
    """
    w = S[f] - y
    nw = np.sqrt(_dot(w, w))
    if nw < 1e-300:
        return w * 0.0
    l2 = nw * nw - C[f]
    if l2 < 0.0:
        l2 = 0.0
    return w * (np.sqrt(l2) / nw)


@njit(cache=True)
def _shoot(V, F, FN, ADJ, yface, ybary, gpos, v, iters):
    """Aim the straightest walk from ``(yface, ybary)`` at ``gpos`` starting from ``v``.

    Gauss-Newton on the walk's end point: the miss, carried back by the walk's
    transport, corrects ``v``; a correction that does not reduce the miss is
    halved (up to 6 times: it jumped to the other side of a vertex)."""
    path = np.empty((2, 3))
    n = FN[yface]
    ef, eb, epos, hit, trav, R, d, _ = walk(V, F, FN, ADJ, yface, ybary, v, path, False)
    miss_v = gpos - epos
    miss = np.inf if hit else np.sqrt(_dot(miss_v, miss_v))
    tol = 1e-10 * (1.0 + np.sqrt(_dot(v, v)))
    for _ in range(iters):
        if miss <= tol or not np.isfinite(miss):
            break
        dv = mtv3(R, miss_v)
        dv = dv - _dot(dv, n) * n
        step = 1.0
        accepted = False
        for _h in range(6):
            vt = v + step * dv
            ef2, eb2, epos2, hit2, trav2, R2, d2, _ = walk(V, F, FN, ADJ, yface, ybary, vt, path, False)
            mv2 = gpos - epos2
            m2 = np.inf if hit2 else np.sqrt(_dot(mv2, mv2))
            if m2 < miss:
                if step == 1.0 and m2 > 0.3 * miss:
                    # slow (the end point moves less than the correction): try a longer step
                    vt3 = v + 2.0 * dv
                    ef3, eb3, epos3, hit3, trav3, R3, d3, _ = walk(V, F, FN, ADJ, yface, ybary, vt3, path, False)
                    mv3 = gpos - epos3
                    m3 = np.inf if hit3 else np.sqrt(_dot(mv3, mv3))
                    if m3 < m2:
                        vt, R2, d2, mv2, m2 = vt3, R3, d3, mv3, m3
                v, R, d, miss_v, miss = vt, R2, d2, mv2, m2
                accepted = True
                break
            step *= 0.5
        if not accepted:
            break
    return v, R, d, miss


@njit(cache=True)
def log_refined(V, F, FN, ADJ, S, C, D, yface, ybary, ypos, gface, gpos, iters):
    """``Log_y(g)`` refined by shooting, with the transport ``T_y -> T_g``.

    The face image gives the first direction; then the straightest walk from
    ``y`` is aimed at ``g``: the miss at the end, carried back by the walk's
    transport, corrects the vector.  Inside one strip of faces the map from the
    initial vector to the end point is an isometry of the unfolding, so one
    correction is exact once the walk crosses the right faces; a correction that
    does not reduce the miss is rejected.  A face that straddles the cut locus has
    an image mixing two geodesics: when the walk from it does not converge, the
    images of the three neighbouring faces (unfolded across the shared edge) are
    tried too and the shortest converged vector wins.  A converged shot longer
    than ``min_i D_i + |y - v_i|`` (the exact vertex distances ``D`` bound the
    distance) is a geodesic but not the shortest, and is refused.
    Where nothing converges (a shortest path through a saddle vertex, which no
    straight walk follows), the image's vector is returned.

    Returns
    -------
    v (3,), R (3, 3), arrival direction (3,), miss (float)
    """
    v0 = log_from_image(S, C, yface, ypos)
    L0 = np.sqrt(_dot(v0, v0))
    scale = 1.0 + L0
    tol = 1e-9 * scale
    # bounds on the distance from the exact vertex distances D (triangle inequality
    # inside the face): a converged shot longer than the upper bound is a geodesic,
    # but not the shortest one (another strip), and is not accepted
    upper = np.inf
    lower = 0.0
    for i in range(3):
        dv = V[F[yface, i]] - ypos
        e = np.sqrt(_dot(dv, dv))
        upper = min(upper, D[F[yface, i]] + e)
        lower = max(lower, D[F[yface, i]] - e)
    longest = upper * (1.0 + 1e-12) + tol
    bv, bR, bd, bm = _shoot(V, F, FN, ADJ, yface, ybary, gpos, v0, iters)
    if bm <= tol and np.sqrt(_dot(bv, bv)) <= longest:
        return bv, bR, bd, bm
    fR, fd, fm = bR, bd, bm  # the primary shot's transport, if nothing better turns up
    found = False
    best_len = np.inf
    for j in range(3):
        nb = ADJ[yface, j]
        if nb < 0 or np.isnan(S[nb, 0]):
            continue
        Rh = hinge_rotation(V, F, FN, yface, j, nb)
        a = V[F[yface, (j + 1) % 3]]
        img = a + mtv3(Rh, S[nb] - a)  # neighbour's image unfolded into this face's plane
        w = img - ypos
        nw = np.sqrt(_dot(w, w))
        if nw < 1e-300:
            continue
        l2 = nw * nw - C[nb]
        w = w * (np.sqrt(max(l2, 0.0)) / nw)
        cv, cR, cd, cm = _shoot(V, F, FN, ADJ, yface, ybary, gpos, w, min(iters, 2))
        clen = np.sqrt(_dot(cv, cv))
        if cm <= tol and clen <= longest and clen < best_len:
            bv, bR, bd, bm, best_len, found = cv, cR, cd, cm, clen, True
    if found:
        return bv, bR, bd, bm
    # no straight walk reaches g along a shortest path (a saddle vertex on the way, or
    # a cut-locus face): the image's vector, its length kept within the bounds, with
    # the primary shot's transport
    if L0 > 0.0:
        Lc = min(max(L0, lower), upper)
        v0 = v0 * (Lc / L0)
    return v0, fR, fd, fm
    best_len = np.inf
    for j in range(3):
        nb = ADJ[yface, j]
        if nb < 0 or np.isnan(S[nb, 0]):
            continue
        Rh = hinge_rotation(V, F, FN, yface, j, nb)
        a = V[F[yface, (j + 1) % 3]]
        img = a + mtv3(Rh, S[nb] - a)  # neighbour's image unfolded into this face's plane
        w = img - ypos
        nw = np.sqrt(_dot(w, w))
        if nw < 1e-300:
            continue
        l2 = nw * nw - C[nb]
        w = w * (np.sqrt(max(l2, 0.0)) / nw)
        cv, cR, cd, cm = _shoot(V, F, FN, ADJ, yface, ybary, gpos, w, min(iters, 2))
        clen = np.sqrt(_dot(cv, cv))
        if cm <= tol and (bm > tol or clen < best_len):
            bv, bR, bd, bm, best_len = cv, cR, cd, cm, clen
        elif bm > tol and cm < bm:
            bv, bR, bd, bm = cv, cR, cd, cm
    return bv, bR, bd, bm


@njit(cache=True)
def closest_on_triangle(p, a, b, c):
    """Closest point to ``p`` on triangle ``abc`` and its barycentric coordinates
    (Ericson, *Real-Time Collision Detection*, §5.1.5)."""
    ab = b - a
    ac = c - a
    ap = p - a
    d1 = _dot(ab, ap)
    d2 = _dot(ac, ap)
    if d1 <= 0.0 and d2 <= 0.0:
        return 1.0, 0.0, 0.0
    bp = p - b
    d3 = _dot(ab, bp)
    d4 = _dot(ac, bp)
    if d3 >= 0.0 and d4 <= d3:
        return 0.0, 1.0, 0.0
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        v = d1 / (d1 - d3)
        return 1.0 - v, v, 0.0
    cp = p - c
    d5 = _dot(ab, cp)
    d6 = _dot(ac, cp)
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
def closest_among(V, F, X, cand, out_face, out_bary, out_pos, out_dist):
    """For each query row ``X[i]``, the closest point over candidate faces ``cand[i]``."""
    for i in range(X.shape[0]):
        best = np.inf
        for c in range(cand.shape[1]):
            f = cand[i, c]
            a = V[F[f, 0]]
            b = V[F[f, 1]]
            cc = V[F[f, 2]]
            u, v, w = closest_on_triangle(X[i], a, b, cc)
            q = u * a + v * b + w * cc
            d = np.sqrt(_dot(X[i] - q, X[i] - q))
            if d < best:
                best = d
                out_face[i] = f
                out_bary[i, 0] = u
                out_bary[i, 1] = v
                out_bary[i, 2] = w
                out_pos[i] = q
                out_dist[i] = d


@njit(cache=True)
def keep_inside(V, F, FN, ADJ, face, bary, v, margin):
    """``v`` without its outward component through each boundary edge the point
    ``(face, bary)`` lies on, plus ``margin * |v|`` inward (so that round-off does
    not leave a walk stuck on the edge).  ``v`` unchanged away from the boundary."""
    out = v.copy()
    nv = np.sqrt(_dot(v, v))
    for j in range(3):
        if bary[j] > 1e-9 or ADJ[face, j] >= 0:
            continue
        a = V[F[face, (j + 1) % 3]]
        b = V[F[face, (j + 2) % 3]]
        e = b - a
        e = e / np.sqrt(_dot(e, e))
        u = V[F[face, j]] - a
        u = u - _dot(u, e) * e
        u = u / np.sqrt(_dot(u, u))  # in-plane, perpendicular to the edge, pointing inside
        d = _dot(out, u)
        if d < margin * nv:
            out = out + (margin * nv - d) * u
    return out
