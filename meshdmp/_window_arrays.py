"""The arrays of an exact-log structure: the windows of the wavefront per face, their
pseudo-sources' frames and the exact vertex distances (:class:`Windows`), what the
propagation reads of a mesh (:class:`PropagationMesh`) and starts from (:class:`Seeds`),
and a structure's two flat buffers (:func:`windows_of`) that the compiled queries take.

The propagation that fills them is :mod:`meshdmp._window_propagation`; the log map and
the transport that read them, :mod:`meshdmp._exact_log` (together the module
``_windows.py`` was).
"""

from __future__ import annotations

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
def new_buffers(m, n, w):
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


@njit(cache=True, inline="always")
def cross2(ax, ay, bx, by):
    """The z component of the 2-D cross product ``a x b``."""
    return ax * by - ay * bx
