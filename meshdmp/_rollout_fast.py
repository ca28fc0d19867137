"""Compiled MeshDMP integrator: the loop of :meth:`MeshDMP._integrate` in one numba call.

It performs exactly the reference integrator's arithmetic (same kernels, same
order), so the two agree step for step (``tests/unit/test_rollout_fast.py``).
The steady state allocates nothing per step beyond numba's small fixed-size
temporaries; outputs are preallocated.  When the point leaves the area a
structure covers, the loop returns early and the Python wrapper grows the
structure's radius and resumes from that step.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from . import _kernels as K

#: inward share of the velocity kept by a step that starts on the boundary (see
#: ``_kernels.keep_inside``): without it round-off can pin the point to the edge
BOUNDARY_MARGIN = 1e-9


@njit(cache=True)
def _basis_forcing(phi, centres, width, W):
    s = 0.0
    f0 = 0.0
    f1 = 0.0
    for i in range(centres.shape[0]):
        p = np.exp(width * (np.cos(phi - centres[i]) - 1.0))
        s += p
        f0 += p * W[i, 0]
        f1 += p * W[i, 1]
    return f0 / s, f1 / s


@njit(cache=True)
def velocity_forcing(n, zdir, f0, f1, r):
    """``r T(y, z) f`` with the paper's frame ``T = [z/|z|, n x z/|z|]``."""
    e1 = zdir - (zdir[0] * n[0] + zdir[1] * n[1] + zdir[2] * n[2]) * n
    e1 = e1 / np.sqrt(e1[0] * e1[0] + e1[1] * e1[1] + e1[2] * e1[2])
    e2 = np.array((n[1] * e1[2] - n[2] * e1[1], n[2] * e1[0] - n[0] * e1[2], n[0] * e1[1] - n[1] * e1[0]))
    return r * (e1 * f0 + e2 * f1)


@njit(cache=True)
def integrate(V, F, FN, ADJ, images, residuals, distances, covered, anchor_face, anchor_pos, anchor_of_step, offsets, frames,
              W, centres, width, alpha, beta, omega, dt, r, phase0, velocity_frame, refine,
              k0, face, bary, pos, z, zdir, hit,
              out_p, out_v, out_f, out_b, out_hit):
    """Integrate from step ``k0``; returns ``(k, face, bary, pos, z, zdir, hit)`` where
    ``k == n_steps`` when done, else the step whose face the anchor does not cover."""
    n_steps = out_p.shape[0]
    path = np.empty((2, 3))
    for k in range(k0, n_steps):
        for c in range(3):
            out_p[k, c] = pos[c]
            out_v[k, c] = omega * z[c]
            out_b[k, c] = bary[c]
        out_f[k] = face
        out_hit[k] = hit
        if k == n_steps - 1:
            return n_steps, face, bary, pos, z, zdir, hit
        a = anchor_of_step[k]
        if face == anchor_face[a]:
            L = anchor_pos[a] - pos
            R = np.eye(3)
        else:
            if not covered[a, face]:
                return k, face, bary, pos, z, zdir, hit
            L, R, _d, _m = K.log_refined(V, F, FN, ADJ, images[a], residuals[a], distances[a], face, bary, pos,
                                         anchor_face[a], anchor_pos[a], refine)
        L = L + K.mtv3(R, offsets[k])
        f0, f1 = _basis_forcing(phase0 + omega * k * dt, centres, width, W)
        n = FN[face]
        if velocity_frame:
            zn = np.sqrt(z[0] * z[0] + z[1] * z[1] + z[2] * z[2])
            if zn > 1e-12:
                zdir = z / zn
            fw = velocity_forcing(n, zdir, f0, f1, r)
        else:
            E = frames[a]
            fg = E[:, 0] * f0 + E[:, 1] * f1
            fw = r * K.mtv3(R, fg)
        zt = z + dt * omega * (alpha * (beta * L - z) + fw)
        zt = K.tangent_part(zt, n)
        if hit:  # on the boundary: step along it or inwards, never out
            zt = K.keep_inside(V, F, FN, ADJ, face, bary, zt, BOUNDARY_MARGIN)
        face, bary, pos, hit, _t, Rw, _dd, _np = K.walk(V, F, FN, ADJ, face, bary, dt * omega * zt, path, False)
        z = K.tangent_part(K.mv3(Rw, zt), FN[face])
        if hit:
            z = K.keep_inside(V, F, FN, ADJ, face, bary, z, 0.0)
    return n_steps, face, bary, pos, z, zdir, hit


@njit(cache=True)
def centre_offsets(V, F, FN, ADJ, images, residuals, distances, anchor_face, anchor_pos, anchor_of_step,
                   faces, barys, points, refine, out):
    """``Log_a(g_k)`` for every step ``k`` of a moving centre, in its anchor's tangent plane:
    the reverse of the arrival direction of the geodesic from ``g_k`` to the anchor."""
    for k in range(faces.shape[0]):
        a = anchor_of_step[k]
        if faces[k] == anchor_face[a]:
            for c in range(3):
                out[k, c] = points[k, c] - anchor_pos[a, c]
            continue
        v, R, d, m = K.log_refined(V, F, FN, ADJ, images[a], residuals[a], distances[a], faces[k], barys[k],
                                   points[k],
                                   anchor_face[a], anchor_pos[a], refine)
        nv = np.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
        for c in range(3):
            out[k, c] = -nv * d[c]
