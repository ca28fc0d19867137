"""The warm log map for a point in one compiled call: closest point + window minimum.

``Mesh.log(y, g)`` with a warm structure is a few microseconds of work (the AABB
descent to ``y``'s face, then the minimum over that face's windows,
:func:`meshdmp._window_propagation.best_candidate`), so what a call costs from Python is mostly
the calls themselves: numba's dispatcher types every argument (~0.07 us per array, a
named tuple of arrays ~2 us) and each Python-level step (projection, ``SurfacePoint``,
cache lookup, the structure's kernel) adds its own.  This module is the one compiled
entry per query, with the mesh in two flat buffers (:func:`mesh_buffers`) and a
structure's windows in two more (:func:`meshdmp._window_propagation.windows_of`):

* :func:`log_at_position` / :func:`log_at_positions`: the projection of ``y`` (the
  mesh's tree, :func:`meshdmp._bvh.nearest`, the same descent as ``Mesh.project``) and
  the log's vector (:func:`meshdmp._window_propagation.log_vector_into`, the same minimum as
  ``Mesh.log``'s general path), for one point or an array of them;
* :func:`log_at_surface_point`: the same from a face and barycentric coordinates.

The structure's :class:`~meshdmp._window_propagation.Windows` arrays are views of its buffers;
the mesh's are copies (frames, 2-D corners, the packed tree: ~220 B per face).  A query the fast path does not answer
(off the surface, a face the structure does not cover, no candidate within reach)
returns a status instead, and ``Mesh.log`` takes its general path, which grows the
structure or raises the error: the fast path gives the same vector or none.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ._bvh import nearest
from ._window_propagation import HITS, blocks_view, is_covered, log_vector_into, rows_view, windows_of

#: statuses of the point queries
OK = 0  #: answered
OFF_SURFACE = 1  #: farther than the offset tolerance from the surface, or not finite
NOT_COVERED = 2  #: in a face the structure does not cover (the general path grows it)
NO_CANDIDATE = 3  #: no candidate within reach (the general path raises GeodesicError)
NOT_A_POINT = 4  #: ``x`` is not of shape (3,) (the general path raises the error)

def mesh_buffers(F: np.ndarray, FX: np.ndarray, P2: np.ndarray, nodes: np.ndarray, tris: np.ndarray,
                 order: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """What the point queries read of a mesh in two flat buffers: floats ``[FX | P2 |
    nodes | tris]`` and ints ``[m, k | F | order]`` (faces (m, 3), face frames (m, 2, 3),
    face coordinates (m, 3, 2), the tree of :func:`meshdmp._bvh.pack`: ``nodes`` (k, 8),
    ``tris`` (m, 9), ``order`` (m,)); :func:`mesh_of` reads them back."""
    m, k = len(F), len(nodes)
    mf = np.concatenate([np.ravel(a) for a in (FX, P2, nodes, tris)]).astype(np.float64)
    mi = np.concatenate([[m, k]] + [np.ravel(a) for a in (F, order)]).astype(np.int64)
    return mf, mi


@njit(cache=True, inline="always")
def mesh_of(mf, mi):
    """``(F, FX, P2, nodes, tris, order)`` from :func:`mesh_buffers` (views, O(1))."""
    m = mi[0]
    k = mi[1]
    FX = blocks_view(mf, 0, m, 2, 3)
    o = 6 * m
    P2 = blocks_view(mf, o, m, 3, 2)
    o += 6 * m
    nodes = rows_view(mf, o, k, 8)
    o += 8 * k
    tris = rows_view(mf, o, m, 9)
    F = rows_view(mi, 2, m, 3)
    order = mi[2 + 3 * m:2 + 4 * m]
    return F, FX, P2, nodes, tris, order


@njit(cache=True, inline="always")
def _windows(fb, ib):
    """The structure's windows without the pseudo-source frames (the log needs no transport)."""
    return windows_of(fb, ib, blocks_view(fb, 0, 0, 3, 3))


@njit(cache=True, inline="always")
def _log_from(F, FX, P2, ib, W, f, b1, b2, px, py, pz, centre, v):
    """The log's vector for the surface point ``(f, b)`` at ``p`` into ``v``; a status.
    ``centre`` (4,): the centre's position and face; ``ib[HITS]`` counts the answers
    the structure gave (its cache's hits)."""
    if f == int(centre[3]):  # as Mesh.log_and_transport: the chord inside the face
        v[0] = centre[0] - px
        v[1] = centre[1] - py
        v[2] = centre[2] - pz
        return OK
    if not is_covered(ib, f):
        return NOT_COVERED
    ok, _kind, _idx, _ux, _uy, _uz = log_vector_into(F, FX, P2, W, 0, f, b1, b2, v)
    if not ok:
        return NO_CANDIDATE
    ib[HITS] += 1  # (the GIL is held: no other thread counts at the same time)
    return OK


@njit(cache=True, inline="always")
def _log_at(F, FX, P2, nodes, tris, order, ib, W, x0, x1, x2, tolerance, centre, v, stack):
    if not (np.isfinite(x0) and np.isfinite(x1) and np.isfinite(x2)):
        return OFF_SURFACE
    f, _u, b1, b2, px, py, pz, dist = nearest(nodes, tris, order, x0, x1, x2, np.inf, stack)
    if dist > tolerance:
        return OFF_SURFACE
    return _log_from(F, FX, P2, ib, W, f, b1, b2, px, py, pz, centre, v)


@njit(cache=True)
def log_at_position(mf, mi, fb, ib, centre, x, tolerance, v):
    """``Log_y(g)`` into ``v`` (3,) for the 3-D point ``x`` (3,), projected onto the mesh
    first (the mesh ``mf, mi`` of :func:`mesh_buffers`, its tree the one ``Mesh.project``
    descends; farther than ``tolerance`` from it is :data:`OFF_SURFACE`); the structure
    in its buffers ``fb, ib`` (:func:`meshdmp._window_propagation.windows_of`), ``centre`` (4,) the centre's position
    and face.  Returns a status (:data:`OK`, or why the general path must answer)."""
    if x.shape[0] != 3:
        return NOT_A_POINT
    F, FX, P2, nodes, tris, order = mesh_of(mf, mi)
    stack = np.empty((128, 2))
    return _log_at(F, FX, P2, nodes, tris, order, ib, _windows(fb, ib), x[0], x[1], x[2], tolerance, centre, v,
                   stack)


@njit(cache=True)
def log_at_positions(mf, mi, fb, ib, centre, X, tolerance, out, status):
    """:func:`log_at_position` for every row of ``X`` (k, 3), into ``out`` (k, 3) and
    ``status`` (k,); returns how many rows are not :data:`OK`."""
    F, FX, P2, nodes, tris, order = mesh_of(mf, mi)
    stack = np.empty((128, 2))
    W = _windows(fb, ib)
    bad = 0
    for i in range(X.shape[0]):
        status[i] = _log_at(F, FX, P2, nodes, tris, order, ib, W, X[i, 0], X[i, 1], X[i, 2], tolerance, centre,
                            out[i], stack)
        if status[i] != OK:
            bad += 1
    return bad


@njit(cache=True)
def log_at_surface_point(mf, mi, fb, ib, centre, f, bary, position, v):
    """``Log_y(g)`` into ``v`` (3,) for the surface point ``y = (f, bary)`` at ``position``;
    a status as :func:`log_at_position`'s."""
    F, FX, P2, _nodes, _tris, _order = mesh_of(mf, mi)
    return _log_from(F, FX, P2, ib, _windows(fb, ib), f, bary[1], bary[2], position[0], position[1], position[2],
                     centre, v)
