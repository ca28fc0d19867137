"""Compiled MeshDMP integrator: the loop of :func:`meshdmp.dmp.integrate_reference` in one numba call.

It performs exactly the reference integrator's arithmetic (the same operations
in the same order, through the allocation-free ``*_into`` forms of the kernels
the reference calls), so the two agree bit for bit
(``tests/unit/test_rollout_fast.py``).  Buffers are allocated once per call: the
steady state allocates nothing (``test_rollout_fast`` counts numba's
allocations).  When the point leaves the area a
structure covers, the loop returns early and the Python wrapper grows the
structure's radius and resumes from that step.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from . import _exp_map
from . import _exact_log

__all__ = [
    "BOUNDARY_MARGIN",
    "CentreArrays",
    "LoopConstants",
    "LoopState",
    "MeshArrays",
    "RolloutBuffers",
    "basis_forcing",
    "centre_offsets",
    "integrate",
    "mesh_arrays",
    "velocity_forcing",
    "velocity_forcing_into",
]

#: inward share of the velocity kept by a step that starts on the boundary (see
#: ``_exp_map.keep_inside``): without it round-off can pin the point to the edge
BOUNDARY_MARGIN = 1e-9


class MeshArrays(NamedTuple):
    """The mesh as the compiled loop reads it (:class:`meshdmp.mesh.Mesh` attributes)."""

    V: np.ndarray  # (n, 3) vertices
    F: np.ndarray  # (m, 3) faces
    FN: np.ndarray  # (m, 3) face normals
    ADJ: np.ndarray  # (m, 3) adjacency
    FX: np.ndarray  # (m, 2, 3) face frames
    P2: np.ndarray  # (m, 3, 2) face corner coordinates in their frames


def mesh_arrays(mesh) -> MeshArrays:
    """:class:`MeshArrays` of a :class:`meshdmp.mesh.Mesh`."""
    return MeshArrays(mesh.vertices, mesh.faces, mesh.face_normals, mesh.adjacency, mesh.face_frames,
                      mesh.face_coords)


class CentreArrays(NamedTuple):
    """The centre of a rollout: ``a`` anchors and their structures, for ``n`` steps."""

    windows: _exact_log.Windows  # the anchors' structures packed (:func:`meshdmp.geodesic.pack`)
    covered: np.ndarray  # (a, m) bool: faces each structure covers
    anchor_face: np.ndarray  # (a,) int64
    anchor_pos: np.ndarray  # (a, 3)
    anchor_of_step: np.ndarray  # (n,) int64
    offsets: np.ndarray  # (n, 3): Log_anchor(g_k) in T_anchor (zeros for a fixed centre)
    frames: np.ndarray  # (a, 3, 2): the forcing frame E at each anchor


class LoopConstants(NamedTuple):
    """The transformation system's constants and the integration's."""

    W: np.ndarray  # (N, 2) forcing weights
    centres: np.ndarray  # (N,) basis phases
    width: float
    alpha: float
    beta: float
    omega: float
    dt: float
    r: float  # amplitude
    phase0: float
    velocity_frame: bool


class LoopState(NamedTuple):
    """Where the loop is: step ``k``, the point (``face``, ``bary`` (3,), ``pos`` (3,)), ``z``
    (3,), the velocity frame's last direction ``zdir`` (3,) and ``hit`` (on the boundary)."""

    k: int
    face: int
    bary: np.ndarray
    pos: np.ndarray
    z: np.ndarray
    zdir: np.ndarray
    hit: bool


class RolloutBuffers(NamedTuple):
    """The output arrays, one row per step, written by the loop."""

    positions: np.ndarray  # (n, 3)
    velocities: np.ndarray  # (n, 3)
    faces: np.ndarray  # (n,) int64
    bary: np.ndarray  # (n, 3)
    hit: np.ndarray  # (n,) bool


@njit(cache=True)
def basis_forcing(phi, centres, width, W):
    """The forcing term ``f(phi)`` (eq. 14) as two floats: ``sum Psi_i W_i / sum Psi_i`` for the
    basis ``centres`` (N,), ``width`` ``h`` and weights ``W`` (N, 2)."""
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
def velocity_forcing_into(n, zdir, f0, f1, r, out):
    """``out = r T(y, z) f`` with the paper's frame ``T = [z/|z|, n x z/|z|]``."""
    d = zdir[0] * n[0] + zdir[1] * n[1] + zdir[2] * n[2]
    a0 = zdir[0] - d * n[0]
    a1 = zdir[1] - d * n[1]
    a2 = zdir[2] - d * n[2]
    an = np.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
    a0 /= an
    a1 /= an
    a2 /= an
    b0 = n[1] * a2 - n[2] * a1
    b1 = n[2] * a0 - n[0] * a2
    b2 = n[0] * a1 - n[1] * a0
    out[0] = r * (a0 * f0 + b0 * f1)
    out[1] = r * (a1 * f0 + b1 * f1)
    out[2] = r * (a2 * f0 + b2 * f1)


@njit(cache=True)
def velocity_forcing(n, zdir, f0, f1, r):
    """:func:`velocity_forcing_into`, returning a new (3,) array."""
    out = np.empty(3)
    velocity_forcing_into(n, zdir, f0, f1, r, out)
    return out


@njit(cache=True)
def integrate(mesh, track, consts, state, out):
    """Integrate from ``state.k``; returns the :class:`LoopState` reached: ``k == n_steps`` when
    done, else the step whose face the anchor does not cover.

    ``mesh`` :class:`MeshArrays`, ``track`` :class:`CentreArrays`, ``consts``
    :class:`LoopConstants`, ``out`` :class:`RolloutBuffers` (written).  ``state``'s ``bary``,
    ``pos``, ``z`` and ``zdir`` are updated in place.  Every buffer is allocated once before
    the loop: a step allocates nothing."""
    V, F, FN, ADJ, FX, P2 = mesh
    windows, covered, anchor_face, anchor_pos, anchor_of_step, offsets, frames = track
    W, centres, width, alpha, beta, omega, dt, r, phase0, velocity_frame = consts
    k0, face, bary, pos, z, zdir, hit = state
    out_p, out_v, out_f, out_b, out_hit = out
    n_steps = out_p.shape[0]
    path = np.empty((2, 3))
    L = np.empty(3)
    R = np.empty((3, 3))
    d = np.empty(3)
    fw = np.empty(3)
    zt = np.empty(3)
    stepv = np.empty(3)
    Rw = np.empty((3, 3))
    dw = np.empty(3)
    for k in range(k0, n_steps):
        for c in range(3):
            out_p[k, c] = pos[c]
            out_v[k, c] = omega * z[c]
            out_b[k, c] = bary[c]
        out_f[k] = face
        out_hit[k] = hit
        if k == n_steps - 1:
            return LoopState(n_steps, face, bary, pos, z, zdir, hit)
        a = anchor_of_step[k]
        if face == anchor_face[a]:
            for c in range(3):
                L[c] = anchor_pos[a, c] - pos[c]
                for c2 in range(3):
                    R[c, c2] = 1.0 if c == c2 else 0.0
        else:
            if not covered[a, face]:
                return LoopState(k, face, bary, pos, z, zdir, hit)
            if not _exact_log.log_into(F, FN, FX, P2, windows, a, face, bary, L, R, d):
                return LoopState(k, face, bary, pos, z, zdir, hit)
        o0 = offsets[k, 0]
        o1 = offsets[k, 1]
        o2 = offsets[k, 2]
        for c in range(3):
            L[c] = L[c] + (R[0, c] * o0 + R[1, c] * o1 + R[2, c] * o2)
        f0, f1 = basis_forcing(phase0 + omega * k * dt, centres, width, W)
        n = FN[face]
        if velocity_frame:
            zn = np.sqrt(z[0] * z[0] + z[1] * z[1] + z[2] * z[2])
            if zn > 1e-12:
                for c in range(3):
                    zdir[c] = z[c] / zn
            velocity_forcing_into(n, zdir, f0, f1, r, fw)
        else:
            E = frames[a]
            g0 = E[0, 0] * f0 + E[0, 1] * f1
            g1 = E[1, 0] * f0 + E[1, 1] * f1
            g2 = E[2, 0] * f0 + E[2, 1] * f1
            for c in range(3):
                fw[c] = r * (R[0, c] * g0 + R[1, c] * g1 + R[2, c] * g2)
        for c in range(3):
            zt[c] = z[c] + dt * omega * (alpha * (beta * L[c] - z[c]) + fw[c])
        dn = zt[0] * n[0] + zt[1] * n[1] + zt[2] * n[2]
        for c in range(3):
            zt[c] = zt[c] - dn * n[c]
        if hit:  # on the boundary: step along it or inwards, never out
            _exp_map.keep_inside_into(V, F, FN, ADJ, face, bary, zt, BOUNDARY_MARGIN)
        for c in range(3):
            stepv[c] = dt * omega * zt[c]
        face, hit, _t, _np = _exp_map.walk_into(V, F, FN, ADJ, face, bary, stepv, path, False, bary, Rw, dw, pos)
        n = FN[face]
        for c in range(3):
            z[c] = Rw[c, 0] * zt[0] + Rw[c, 1] * zt[1] + Rw[c, 2] * zt[2]
        dn = z[0] * n[0] + z[1] * n[1] + z[2] * n[2]
        for c in range(3):
            z[c] = z[c] - dn * n[c]
        if hit:
            _exp_map.keep_inside_into(V, F, FN, ADJ, face, bary, z, 0.0)
    return LoopState(n_steps, face, bary, pos, z, zdir, hit)


@njit(cache=True)
def centre_offsets(mesh, windows, anchor_face, anchor_pos, anchor_of_step, faces, barys, points, out):
    """``Log_a(g_k)`` for every step ``k`` of a moving centre, in its anchor's tangent plane:
    the reverse of the arrival direction of the geodesic from ``g_k`` to the anchor
    (``mesh`` :class:`MeshArrays`; ``faces`` (n,), ``barys`` (n, 3), ``points`` (n, 3) the
    centre's steps; ``out`` (n, 3) written).  Returns the number of steps the anchors'
    structures do not answer (NaN rows)."""
    F, FN, FX, P2 = mesh.F, mesh.FN, mesh.FX, mesh.P2
    missed = 0
    for k in range(faces.shape[0]):
        a = anchor_of_step[k]
        if faces[k] == anchor_face[a]:
            for c in range(3):
                out[k, c] = points[k, c] - anchor_pos[a, c]
            continue
        v, R, d, ok = _exact_log.log(F, FN, FX, P2, windows, a, faces[k], barys[k])
        missed += not ok
        nv = np.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
        for c in range(3):
            out[k, c] = -nv * d[c]
    return missed
