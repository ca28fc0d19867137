"""Geodesic structures towards a centre, and the cache that holds them.

A :class:`GeodesicStructure` answers, for every surface point ``y`` within its
working radius, the logarithmic map towards its centre ``g`` (paper eq. 6)::

    Log_y(g) = S_f - y    (length sqrt(|S_f - y|^2 - C_f))   for y on face f

where ``S_f`` is ``g`` *unfolded into the plane of face f* and ``C_f`` a residual.
It is built in three steps:

1. **exact distances** from ``g`` to the vertices within the radius: Kirsanov's
   exact MMP window propagation (``tvb-gdist``), run on the sub-mesh of faces that
   meet the Euclidean ball of the radius around ``g`` (a geodesic shorter than the
   radius never leaves that ball, so distances below it are exact), with ``g``
   inserted as a vertex (face or edge split) so any surface point can be a centre;
2. **source image per face** by planar trilateration of its three vertex
   distances (a 2x2 linear solve).  Where the three vertices see ``g`` through one
   straight unfolding (always on developable surfaces) the image is exact and
   ``C_f = 0``; elsewhere (faces straddling a cut locus or a saddle vertex's
   shadow) ``C_f`` absorbs the mismatch so the length is still exact at the vertices;
3. nothing else: parallel transport and ``Log_g(y)`` are obtained per query by a
   straightest walk from ``y`` towards ``S_f`` (:func:`meshdmp._kernels.walk`),
   whose hinge rotations are the discrete Levi-Civita transport.

Queries are O(1) (a face look-up); the build is dominated by step 1 and grows
with the area inside the radius, not with the mesh.
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Iterable

import numpy as np

from .errors import OffSurfaceError

if TYPE_CHECKING:  # pragma: no cover
    from .mesh import Mesh, SurfacePoint

#: barycentric coordinate under which a centre is treated as lying on an edge/vertex
_ON_EDGE = 1e-9
#: the 26 grid cells around a cache key
_NEIGHBOUR_CELLS = tuple(
    (i, j, k) for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1) if (i, j, k) != (0, 0, 0)
)


@dataclass
class GeodesicStructure:
    """Distances and unfolded source images towards one centre.

    Attributes
    ----------
    centre : SurfacePoint
    radius : float
        Working radius: every point with geodesic distance < radius is covered
        (``inf`` for the whole mesh).
    vertex_distance : array, shape (n_vertices,)
        Exact geodesic distance from the centre, ``inf`` outside the radius.
    image : array, shape (n_faces, 3)
        The centre unfolded into each face's plane (NaN where not covered).
    residual : array, shape (n_faces,)
    build_seconds : float
    """

    centre: "SurfacePoint"
    radius: float
    vertex_distance: np.ndarray
    image: np.ndarray
    residual: np.ndarray
    covered: np.ndarray
    build_seconds: float = 0.0

    @property
    def nbytes(self) -> int:
        return int(
            self.vertex_distance.nbytes + self.image.nbytes + self.residual.nbytes + self.covered.nbytes
        )

    def covers(self, face: int) -> bool:
        return bool(self.covered[face])


def _submesh_faces(mesh: "Mesh", centre: np.ndarray, radius: float) -> np.ndarray:
    """Indices of the faces whose bounding sphere meets the ball (centre, radius)."""
    if not np.isfinite(radius):
        return np.arange(len(mesh.faces))
    d = np.linalg.norm(mesh.face_centroids - centre, axis=1) - mesh.face_circumradii
    return np.flatnonzero(d < radius)


def build_structure(mesh: "Mesh", centre: "SurfacePoint", radius: float = np.inf) -> GeodesicStructure:
    """Build the geodesic structure of ``mesh`` towards ``centre`` within ``radius``.

    Parameters
    ----------
    mesh : Mesh
    centre : SurfacePoint
    radius : float
        Working radius in mesh units; ``inf`` propagates over the whole mesh.
    """
    import gdist

    t0 = time.perf_counter()
    V, F = mesh.vertices, mesh.faces
    g = centre.position
    f0 = int(centre.face)
    sub = _submesh_faces(mesh, g, radius)
    if not np.isin(f0, sub):
        sub = np.union1d(sub, [f0])
    SF = F[sub]
    used, inv = np.unique(SF, return_inverse=True)
    SF = inv.reshape(-1, 3).astype(np.int32)
    SV = V[used]
    local_f0 = int(np.searchsorted(sub, f0))
    b = np.asarray(centre.bary, dtype=float)
    small = b < _ON_EDGE
    if small.sum() >= 2:  # at a vertex
        src = int(np.searchsorted(used, F[f0, int(np.argmax(b))]))
        faces_all = SF
        verts_all = SV
    else:
        src = len(SV)
        verts_all = np.vstack([SV, g[None, :]])
        a_, b_, c_ = SF[local_f0]
        if small.sum() == 1:  # on the edge opposite local vertex j: split both faces
            j = int(np.argmin(b))
            ring = (a_, b_, c_)
            ea, eb, opp = ring[(j + 1) % 3], ring[(j + 2) % 3], ring[j]
            new = [(ea, src, opp), (src, eb, opp)]
            keep = np.ones(len(SF), bool)
            keep[local_f0] = False
            nb = int(mesh.adjacency[f0, j])
            if nb >= 0 and np.isin(nb, sub):
                ln = int(np.searchsorted(sub, nb))
                keep[ln] = False
                rn = SF[ln]
                far = [v for v in rn if v != ea and v != eb][0]
                new += [(eb, src, far), (src, ea, far)]
            faces_all = np.vstack([SF[keep], np.array(new, dtype=np.int32)])
        else:
            keep = np.ones(len(SF), bool)
            keep[local_f0] = False
            new = np.array([(a_, b_, src), (b_, c_, src), (c_, a_, src)], dtype=np.int32)
            faces_all = np.vstack([SF[keep], new])
    max_d = float(radius) if np.isfinite(radius) else 0.0
    d = gdist.compute_gdist(
        np.ascontiguousarray(verts_all, dtype=np.float64),
        np.ascontiguousarray(faces_all, dtype=np.int32),
        source_indices=np.array([src], dtype=np.int32),
        max_distance=max_d if max_d > 0 else np.finfo(np.float64).max,
    )
    d = np.asarray(d, dtype=float)[: len(SV)]
    d[d > 1e30] = np.inf
    if np.isfinite(radius):
        d[d >= radius] = np.inf
    D = np.full(len(V), np.inf)
    D[used] = d
    image, residual, covered = _images(mesh, D, sub)
    image[f0] = g
    residual[f0] = 0.0
    covered[f0] = True
    return GeodesicStructure(
        centre=centre,
        radius=float(radius),
        vertex_distance=D,
        image=image,
        residual=residual,
        covered=covered,
        build_seconds=time.perf_counter() - t0,
    )


def _images(mesh: "Mesh", D: np.ndarray, faces: np.ndarray):
    """Planar trilateration of the source image in each face (see module doc)."""
    m = len(mesh.faces)
    image = np.full((m, 3), np.nan)
    residual = np.zeros(m)
    covered = np.zeros(m, dtype=bool)
    F = mesh.faces[faces]
    dist = D[F]
    ok = np.isfinite(dist).all(axis=1)
    faces, F, dist = faces[ok], F[ok], dist[ok]
    V = mesh.vertices
    A = V[F[:, 0]]
    e1 = V[F[:, 1]] - A
    e2 = V[F[:, 2]] - A
    g11 = np.einsum("ij,ij->i", e1, e1)
    g12 = np.einsum("ij,ij->i", e1, e2)
    g22 = np.einsum("ij,ij->i", e2, e2)
    d0, d1, d2 = dist[:, 0], dist[:, 1], dist[:, 2]
    r1 = 0.5 * (g11 + d0 * d0 - d1 * d1)
    r2 = 0.5 * (g22 + d0 * d0 - d2 * d2)
    det = g11 * g22 - g12 * g12
    a = (g22 * r1 - g12 * r2) / det
    b = (g11 * r2 - g12 * r1) / det
    q = a[:, None] * e1 + b[:, None] * e2
    image[faces] = A + q
    residual[faces] = np.einsum("ij,ij->i", q, q) - d0 * d0
    covered[faces] = True
    return image, residual, covered


@dataclass
class CacheStats:
    """What a :class:`GeodesicCache` has done (all JSON-able numbers)."""

    hits: int = 0
    misses: int = 0
    builds: int = 0
    evictions: int = 0
    build_seconds: float = 0.0
    entries: int = 0
    bytes: int = 0
    max_bytes: int = 0

    def to_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass
class GeodesicCache:
    """Per-mesh LRU map from a centre to its :class:`GeodesicStructure`.

    The key is the centre's surface position quantised to ``tolerance`` (mesh
    units; default 1e-6 of the bounding-box diagonal) on a grid; a miss also
    looks in the 26 neighbouring cells, so two centres closer than the tolerance
    share a structure even across a cell boundary.  Entries are evicted least-recently-used once their
    total size exceeds ``max_bytes``.  Thread-safe (one lock; builds run outside
    it, a concurrent duplicate build is harmless).

    A structure built for a radius answers queries within that radius; a query
    farther out rebuilds it with a larger radius (doubling, up to the whole mesh).
    ``default_radius`` (0.1 of the diagonal unless given) is the radius of a
    structure built for a bare ``get``; rollouts ask for the radius their pattern
    needs (1.5 x its extent), so a polishing skill on a large part builds only
    the patch it works on.
    """

    mesh: "Mesh"
    tolerance: float | None = None
    max_bytes: int = 512 * 2**20
    default_radius: float | None = None
    _entries: "OrderedDict[tuple, GeodesicStructure]" = field(default_factory=OrderedDict, repr=False)
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False)
    _stats: CacheStats = field(default_factory=CacheStats, repr=False)

    def __post_init__(self) -> None:
        if self.tolerance is None:
            self.tolerance = 1e-6 * self.mesh.diagonal
        if self.default_radius is None:
            self.default_radius = 0.1 * self.mesh.diagonal

    def key(self, centre: "SurfacePoint") -> tuple:
        """The grid cell of ``centre``'s position (cells of size ``tolerance``)."""
        x, y, z = centre.position.tolist()
        t = self.tolerance
        return (round(x / t), round(y / t), round(z / t))

    def get(self, centre, radius: float | None = None) -> GeodesicStructure:
        """The structure for ``centre`` covering at least ``radius`` (built on a miss)."""
        c = self.mesh.surface_point(centre)
        radius = float(self.default_radius if radius is None else radius)
        k = self.key(c)
        with self._lock:
            k, s = self._lookup(k, c)
            if s is not None and s.radius >= radius:
                self._entries.move_to_end(k)
                self._stats.hits += 1
                return s
            self._stats.misses += 1
        s = build_structure(self.mesh, c, radius if radius < 0.999 * self.mesh.diagonal * 2 else np.inf)
        self._insert(k, s)
        return s

    def _lookup(self, k: tuple, c: "SurfacePoint"):
        """The entry for key ``k``, or for a neighbouring grid cell whose centre lies
        within ``tolerance`` of ``c`` (two centres that close may round to adjacent
        cells).  Call with the lock held.  Returns ``(key, structure or None)``."""
        s = self._entries.get(k)
        if s is not None:
            return k, s
        for dk in _NEIGHBOUR_CELLS:
            k2 = (k[0] + dk[0], k[1] + dk[1], k[2] + dk[2])
            s = self._entries.get(k2)
            if s is not None and np.linalg.norm(s.centre.position - c.position) <= self.tolerance:
                return k2, s
        return k, None

    def for_point(self, y: "SurfacePoint", centre) -> GeodesicStructure:
        """A structure towards ``centre`` that covers the face of ``y``: the cached one
        if it does, else one built (or rebuilt) with a radius large enough."""
        c = self.mesh.surface_point(centre)
        with self._lock:
            k, s = self._lookup(self.key(c), c)
            if s is not None and s.covers(y.face):
                self._entries.move_to_end(k)
                self._stats.hits += 1
                return s
        chord = float(np.linalg.norm(y.position - c.position))
        radius = max(float(self.default_radius), 2.0 * chord + 4.0 * self.mesh.mean_edge_length)
        while True:
            s = self.get(c, radius)
            if s.covers(y.face):
                return s
            if not np.isfinite(s.radius):
                raise OffSurfaceError(
                    f"no geodesic from face {y.face} to the centre on face {c.face}: "
                    "they lie on parts of the mesh that are not connected"
                )
            radius = 2.0 * s.radius if s.radius < self.mesh.diagonal * 2 else np.inf

    def _insert(self, k: tuple, s: GeodesicStructure) -> None:
        with self._lock:
            old = self._entries.pop(k, None)
            if old is not None:
                self._stats.bytes -= old.nbytes
            self._entries[k] = s
            self._stats.builds += 1
            self._stats.build_seconds += s.build_seconds
            self._stats.bytes += s.nbytes
            while self._stats.bytes > self.max_bytes and len(self._entries) > 1:
                _, ev = self._entries.popitem(last=False)
                self._stats.bytes -= ev.nbytes
                self._stats.evictions += 1

    def warm(self, centres: Iterable, radius: float | None = None, progress: bool = False) -> CacheStats:
        """Build (or refresh) the structures for ``centres`` ahead of use."""
        centres = list(centres)
        it = centres
        if progress:
            from tqdm import tqdm

            it = tqdm(centres, desc=f"warming {self.mesh.name}", unit="centre")
        for c in it:
            self.get(c, radius)
        return self.stats()

    def warm_path(self, polyline, spacing: float, radius: float | None = None, progress: bool = False) -> CacheStats:
        """Warm centres every ``spacing`` (mesh units) along a polyline (k, 3)."""
        P = np.asarray(polyline, dtype=float).reshape(-1, 3)
        seg = np.linalg.norm(np.diff(P, axis=0), axis=1)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        n = max(int(np.ceil(s[-1] / spacing)) + 1, 2) if s[-1] > 0 else 1
        u = np.linspace(0.0, s[-1], n)
        pts = np.column_stack([np.interp(u, s, P[:, k]) for k in range(3)])
        return self.warm([self.mesh.project(p) for p in pts], radius=radius, progress=progress)

    def nearest(self, point: np.ndarray) -> GeodesicStructure | None:
        """The cached structure whose centre is nearest to ``point`` (Euclidean)."""
        with self._lock:
            if not self._entries:
                return None
            items = list(self._entries.values())
        C = np.array([s.centre.position for s in items])
        return items[int(np.argmin(np.linalg.norm(C - point, axis=1)))]

    def stats(self) -> CacheStats:
        with self._lock:
            s = CacheStats(**self._stats.to_dict())
            s.entries = len(self._entries)
            s.max_bytes = self.max_bytes
            return s

    def clear(self) -> None:
        with self._lock:
            self._entries.clear()
            self._stats.bytes = 0

    def __len__(self) -> int:
        return len(self._entries)
