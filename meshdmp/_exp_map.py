"""The exponential map's walk on the mesh, and the hinge rotations it composes (compiled,
numba ``cache=True``; the module was ``_kernels.py``).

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
def _edge_unit(V, ia, ib):
    """Unit vector from vertex ``ia`` to vertex ``ib`` (three scalars)."""
    ex = V[ib, 0] - V[ia, 0]
    ey = V[ib, 1] - V[ia, 1]
    ez = V[ib, 2] - V[ia, 2]
    en = np.sqrt(ex * ex + ey * ey + ez * ez)
    return ex / en, ey / en, ez / en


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
def hinge_rotation_into(V, F, FN, f, j, g, R):
    """Rotation (3, 3), written into ``R``, about the edge opposite vertex ``j`` of
    ``f`` taking face ``f``'s plane onto face ``g``'s (it maps ``FN[f]`` to ``FN[g]``
    and fixes the edge): ``R = e e^T + m_g m_f^T + n_g n_f^T`` with ``m = n x e``."""
    ia = F[f, (j + 1) % 3]
    ib = F[f, (j + 2) % 3]
    e = _edge_unit(V, ia, ib)
    nf = (FN[f, 0], FN[f, 1], FN[f, 2])
    ng = (FN[g, 0], FN[g, 1], FN[g, 2])
    mf = (nf[1] * e[2] - nf[2] * e[1], nf[2] * e[0] - nf[0] * e[2], nf[0] * e[1] - nf[1] * e[0])
    mg = (ng[1] * e[2] - ng[2] * e[1], ng[2] * e[0] - ng[0] * e[2], ng[0] * e[1] - ng[1] * e[0])
    for r in range(3):
        for c in range(3):
            R[r, c] = e[r] * e[c] + mg[r] * mf[c] + ng[r] * nf[c]


@njit(cache=True)
def hinge_rotation(V, F, FN, f, j, g):
    """:func:`hinge_rotation_into`, returning a new (3, 3) array."""
    R = np.empty((3, 3))
    hinge_rotation_into(V, F, FN, f, j, g, R)
    return R


@njit(cache=True, inline="always")
def _bary_pos_into(V, F, f, lam, out):
    i0 = F[f, 0]
    i1 = F[f, 1]
    i2 = F[f, 2]
    for c in range(3):
        out[c] = lam[0] * V[i0, c] + lam[1] * V[i1, c] + lam[2] * V[i2, c]


@njit(cache=True)
def walk(V, F, FN, ADJ, face, bary, vec, path, record):
    """Straightest-geodesic walk (allocating wrapper of :func:`walk_into`).

    Returns
    -------
    face, bary (3,), position (3,), hit_boundary, travelled, R (3, 3), direction (3,), n_path
    """
    lam = np.empty(3)
    R = np.empty((3, 3))
    direction = np.empty(3)
    pos = np.empty(3)
    face, hit, travelled, n_path = walk_into(V, F, FN, ADJ, face, bary, vec, path, record, lam, R, direction, pos)
    return face, lam, pos, hit, travelled, R, direction, n_path


@njit(cache=True)
def walk_into(V, F, FN, ADJ, face, bary, vec, path, record, lam, R, direction, pos):
    """Straightest-geodesic walk from ``(face, bary)`` along ``vec`` (in the face plane).

    Parameters
    ----------
    path : array, shape (k, 3)
        Scratch space for the polyline (start, edge crossings, end) when ``record``.

    lam, R, direction, pos : arrays, shapes (3,), (3, 3), (3,), (3,)
        Written: end barycentric coordinates, transport, end direction, end position.

    Returns
    -------
    face, hit_boundary, travelled, n_path
        ``R`` is the parallel transport from the start face's plane to the end
        face's plane along the walk (product of hinge rotations); ``direction`` is
        the unit direction of travel at the end (in the end face); ``n_path`` the
        number of rows of ``path`` written.  On the boundary the walk stops at the
        crossing point (inside the mesh, on the boundary edge) and the leftover
        length is not travelled: ``hit_boundary`` is True.  A walk that reaches a
        vertex steps off it along the crossed edge by ``VERTEX_EPS`` (barycentric).

    Notes
    -----
    Written with scalars into the caller's buffers: a walk allocates nothing,
    and a face crossing costs tens of nanoseconds.
    """
    for c in range(3):
        lam[c] = bary[c]
        direction[c] = 0.0
        for c2 in range(3):
            R[c, c2] = 1.0 if c == c2 else 0.0
    r0 = vec[0]
    r1 = vec[1]
    r2 = vec[2]
    travelled = 0.0
    n_path = 0
    length = np.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
    if length > 0.0:
        direction[0] = r0 / length
        direction[1] = r1 / length
        direction[2] = r2 / length
    if record:
        _bary_pos_into(V, F, face, lam, path[0])
        n_path = 1
    if length == 0.0:
        _bary_pos_into(V, F, face, lam, pos)
        return face, False, 0.0, n_path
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
            _bary_pos_into(V, F, face, lam, pos)
            if record:
                for c in range(3):
                    path[n_path, c] = pos[c]
                n_path += 1
            if rl > 0.0:
                direction[0] = r0 / rl
                direction[1] = r1 / rl
                direction[2] = r2 / rl
            return face, False, travelled, n_path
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
            _bary_pos_into(V, F, face, lam, pos)
            if record:
                for c in range(3):
                    path[n_path, c] = pos[c]
                n_path += 1
            rr = np.sqrt(max(r0 * r0 + r1 * r1 + r2 * r2, 1e-300))
            if rl > 0.0:
                direction[0] = r0 / rr
                direction[1] = r1 / rr
                direction[2] = r2 / rr
            return face, True, travelled, n_path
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
        ex, ey, ez = _edge_unit(V, va, vb)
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
            _bary_pos_into(V, F, face, lam, path[n_path])
            n_path += 1
    _bary_pos_into(V, F, face, lam, pos)
    return face, True, travelled, n_path


@njit(cache=True)
def keep_inside_into(V, F, FN, ADJ, face, bary, v, margin):
    """In place: ``v`` loses its outward component through each boundary edge the
    point ``(face, bary)`` lies on, and gains ``margin * |v|`` inward (so that
    round-off does not leave a walk stuck on the edge).  Unchanged away from the
    boundary.  Allocates nothing."""
    nv = np.sqrt(_dot(v, v))
    for j in range(3):
        if bary[j] > 1e-9 or ADJ[face, j] >= 0:
            continue
        ia = F[face, (j + 1) % 3]
        ib = F[face, (j + 2) % 3]
        io = F[face, j]
        e0, e1, e2 = _edge_unit(V, ia, ib)
        u0 = V[io, 0] - V[ia, 0]
        u1 = V[io, 1] - V[ia, 1]
        u2 = V[io, 2] - V[ia, 2]
        ue = u0 * e0 + u1 * e1 + u2 * e2
        u0 -= ue * e0
        u1 -= ue * e1
        u2 -= ue * e2
        un = np.sqrt(u0 * u0 + u1 * u1 + u2 * u2)  # in-plane, perpendicular to the edge, inwards
        u0 /= un
        u1 /= un
        u2 /= un
        d = v[0] * u0 + v[1] * u1 + v[2] * u2
        if d < margin * nv:
            k = margin * nv - d
            v[0] += k * u0
            v[1] += k * u1
            v[2] += k * u2


@njit(cache=True)
def keep_inside(V, F, FN, ADJ, face, bary, v, margin):
    """:func:`keep_inside_into` on a copy of ``v``."""
    out = v.copy()
    keep_inside_into(V, F, FN, ADJ, face, bary, out, margin)
    return out
