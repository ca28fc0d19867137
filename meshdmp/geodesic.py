"""Geodesic structures towards a centre, and the cache that holds them.

A :class:`GeodesicStructure` answers, for every surface point ``y`` of a face
within its working radius, the logarithmic map towards its centre ``g`` (paper
eq. 6) as the **exact polyhedral shortest geodesic**: its length, its direction at
``y`` and the parallel transport along it.  It is built in two steps:

1. **windows** and **exact vertex distances**: the wavefront from ``g`` and from every
   saddle/boundary vertex (the pseudo-sources a shortest path may bend at) pushed
   through the faces nearest first and trimmed against each other and the vertex
   distances found on the way, Mitchell-Mount-Papadimitriou's / Chen-Han's exact
   propagation (:mod:`meshdmp._window_propagation`), stopped at the reach (the working radius
   plus one longest edge); any surface point can be the centre;
2. each pseudo-source vertex's own outgoing direction and transport, in order of
   distance.

A query is a minimum over the few windows stored in ``y``'s face (O(1), no
shooting); the build grows with the area inside the radius, not with the mesh.
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Iterable, Protocol

import numpy as np

from .errors import GeodesicError, OffSurfaceError
from .surface_point import SurfacePoint

if TYPE_CHECKING:  # pragma: no cover
    from ._window_arrays import Windows

#: barycentric coordinate under which a centre is treated as lying on an edge/vertex
_ON_EDGE = 1e-9
#: bound on the windows of one structure, per face of the mesh (a propagation never runs away)
MAX_WINDOWS_PER_FACE = 64
#: the structure's reach beyond its working radius, in longest edges: a point of a covered
#: face (all its vertices closer than the radius) is less than one edge farther
REACH_EDGES = 1.0
#: the window arrays' first capacity per vertex within reach (they grow beyond it)
WINDOWS_PER_VERTEX = 24
#: the 26 grid cells around a cache key
_NEIGHBOUR_CELLS = tuple(
    (i, j, k) for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1) if (i, j, k) != (0, 0, 0)
)


class MeshGeometry(Protocol):
    """What the structures and their cache read of a mesh (:class:`meshdmp.mesh.Mesh` is one):
    its arrays, a few lengths, and the projection of a point onto it.  Defined here, on the
    reading side, so that this module does not import the mesh's (which builds a cache).

    Attributes
    ----------
    vertices : array, shape (n, 3)
    faces : array, shape (m, 3)
    adjacency : array, shape (m, 3)
        The face across the edge opposite each corner, -1 on the boundary.
    face_normals : array, shape (m, 3)
    face_frames : array, shape (m, 2, 3)
        Each face's in-plane orthonormal axes.
    face_coords : array, shape (m, 3, 2)
        Each face's corners in its own frame.
    face_areas : array, shape (m,)
    vertex_faces : tuple of three arrays
        ``(start (n + 1,), faces (3m,), local index (3m,))``: the faces around each vertex.
    pseudo_source_vertices : array, shape (n,) bool
        The saddle and boundary vertices a shortest path may bend at.
    diagonal, mean_edge_length, max_edge_length : float
    name : str
    """

    @property
    def vertices(self) -> np.ndarray: ...
    @property
    def faces(self) -> np.ndarray: ...
    @property
    def adjacency(self) -> np.ndarray: ...
    @property
    def face_normals(self) -> np.ndarray: ...
    @property
    def face_frames(self) -> np.ndarray: ...
    @property
    def face_coords(self) -> np.ndarray: ...
    @property
    def face_areas(self) -> np.ndarray: ...
    @property
    def vertex_faces(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...
    @property
    def pseudo_source_vertices(self) -> np.ndarray: ...
    @property
    def diagonal(self) -> float: ...
    @property
    def mean_edge_length(self) -> float: ...
    @property
    def max_edge_length(self) -> float: ...
    @property
    def name(self) -> str: ...

    def surface_point(self, p: Any) -> SurfacePoint:
        """``p`` as a :class:`SurfacePoint` (a 3-D point projected onto the surface)."""
        ...

    def project(self, x: Any) -> SurfacePoint:
        """The closest surface point to ``x`` (3,)."""
        ...


@dataclass
class GeodesicStructure:
    """The exact geodesics towards one centre: vertex distances and windows.

    Attributes
    ----------
    centre : SurfacePoint
    radius : float
        Working radius: every point of a covered face (all its vertices closer than
        ``radius``) gets its exact geodesic (``inf`` for the whole mesh).
    vertex_distance : array, shape (n_vertices,)
        Exact geodesic distance from the centre, ``inf`` beyond the structure's reach.
    covered : array, shape (n_faces,) bool
    windows : meshdmp._window_arrays.Windows
        The wavefront's windows per face with their pseudo-sources and transports
        (see :mod:`meshdmp._window_arrays`); exact answers up to ``windows.reach[0]``.
    buffers : tuple of two arrays
        The windows' arrays in two flat buffers (floats, ints; ``windows`` are views of
        them but for the pseudo-source frames ``source_frames``, :func:`meshdmp._window_arrays.windows_of`):
        what the compiled point queries take (:mod:`meshdmp._log_query`).
    self_check : float
        Largest difference, over the pseudo-source vertices, between the windows' own
        answer at the vertex and its MMP distance (round-off when nothing is missing).
    build_seconds : float
    """

    centre: SurfacePoint
    radius: float
    vertex_distance: np.ndarray
    covered: np.ndarray
    windows: "Windows"
    buffers: tuple[np.ndarray, np.ndarray]
    self_check: float = 0.0
    build_seconds: float = 0.0

    @property
    def nbytes(self) -> int:
        return int(self.covered.nbytes + sum(getattr(a, "nbytes", 8) for a in self.windows))

    @property
    def n_windows(self) -> int:
        return int(len(self.windows.geometry))

    def covers(self, face: int) -> bool:
        return bool(self.covered[face])


def pack(structures) -> "Windows":
    """The windows of several structures in one :class:`~meshdmp._window_arrays.Windows`
    (structure ``i`` is index ``i`` of its per-structure rows), for compiled loops
    that switch between centres."""
    from ._window_arrays import Windows

    Ws = [s.windows for s in structures]
    nw = np.cumsum([0] + [len(W.geometry) for W in Ws])
    nq = np.cumsum([0] + [len(W.source_frames) for W in Ws])
    links = np.concatenate([W.links for W in Ws])
    for i, W in enumerate(Ws):  # parents point into the packed rows
        p = links[nw[i]: nw[i + 1], 4]
        p[p >= 0] += nw[i]
    return Windows(
        face_start=np.concatenate([W.face_start + nw[i] for i, W in enumerate(Ws)]),
        geometry=np.concatenate([W.geometry for W in Ws]),
        transport=np.concatenate([W.transport for W in Ws]),
        links=links,
        frame_row=np.concatenate([np.where(W.frame_row >= 0, W.frame_row + nq[i], -1) for i, W in enumerate(Ws)]),
        source_frames=np.concatenate([W.source_frames for W in Ws]),
        distance=np.concatenate([W.distance for W in Ws]),
        reach=np.concatenate([W.reach for W in Ws]),
    )


def _centre_faces(mesh: MeshGeometry, centre: SurfacePoint):
    """The faces holding the centre (one inside a face, two on an edge, the fan at a
    vertex), each with the centre's barycentric coordinates in it and the transport
    (3, 3) from its plane to the centre's face plane: hinge rotations across the
    edges through the centre, fewest faces first (breadth-first)."""
    from . import _exp_map

    V, F, ADJ = mesh.vertices, mesh.faces, mesh.adjacency
    g = centre.position
    f0 = int(centre.face)
    b0 = np.asarray(centre.bary, dtype=float)
    out = {f0: (b0, np.eye(3))}
    queue = [f0]
    while queue:
        f = queue.pop(0)
        b, T = out[f]
        for j in range(3):
            nb = int(ADJ[f, j])
            if nb < 0 or nb in out or b[j] >= _ON_EDGE:
                continue  # the centre is on edge j only when its coordinate j is 0
            P = V[F[nb]]
            bn = np.linalg.lstsq(np.vstack([P.T, np.ones(3)]), np.append(g, 1.0), rcond=None)[0]
            bn = np.where(np.abs(bn) < _ON_EDGE, 0.0, bn)
            out[nb] = (bn, T @ _exp_map.hinge_rotation(V, F, mesh.face_normals, nb, _local_opposite(F, nb, f), f))
            queue.append(nb)
    return out


def _local_opposite(F: np.ndarray, f: int, g: int) -> int:
    """The local index in face ``f`` of its vertex not shared with neighbour ``g``."""
    return int(np.flatnonzero(~np.isin(F[f], F[g]))[0])


def build_structure(mesh: MeshGeometry, centre: SurfacePoint, radius: float = np.inf) -> GeodesicStructure:
    """Build the exact geodesic structure of ``mesh`` towards ``centre`` within ``radius``.

    The windows and the exact vertex distances (:func:`meshdmp._window_propagation.propagate`),
    seeded at the centre, up to a reach of ``radius`` plus one of the mesh's longest
    edges (:data:`REACH_EDGES`: every point of a covered face is within reach), then
    each pseudo-source vertex's own outgoing frame (:func:`meshdmp._exact_log.vertex_frames`).

    Parameters
    ----------
    mesh : MeshGeometry
        A :class:`meshdmp.mesh.Mesh`, or anything with its arrays (:class:`MeshGeometry`).
    centre : SurfacePoint
    radius : float
        Working radius in mesh units; ``inf`` propagates over the whole mesh.
    """
    from . import _exact_log
    from . import _window_arrays
    from . import _window_propagation

    t0 = time.perf_counter()
    F = mesh.faces
    reach = float(radius) + REACH_EDGES * mesh.max_edge_length if np.isfinite(radius) else np.inf
    P2 = mesh.face_coords
    # seeds: the centre into the edges of its faces (the pseudo-source vertices light
    # the edges opposite them when the propagation reaches them)
    direct_f, direct_r, direct_i = [], [], []
    seed_rows_f: list[tuple[float, ...]] = []
    seed_rows_i: list[tuple[int, ...]] = []
    centre_vertex = -1
    holding = _centre_faces(mesh, centre)
    for h, (b, T) in holding.items():
        gx, gy = b[1] * P2[h, 1] + b[2] * P2[h, 2]
        direct_f.append((gx, gy, 0.0, np.nan, np.nan, np.nan, np.nan))
        direct_r.append(T)
        direct_i.append((h, -1, _window_arrays.DIRECT, h, -1))
        for k in range(3):
            if b[k] >= _ON_EDGE:
                seed_rows_f.append((gx, gy, 0.0, 0, 0, 0, 0))
                seed_rows_i.append((h, k, _window_arrays.CENTRE, h, -1))
        if (b >= _ON_EDGE).sum() == 1:
            centre_vertex = int(F[h, int(np.argmax(b))])
    ps = mesh.pseudo_source_vertices.copy()
    if centre_vertex >= 0:
        ps[centre_vertex] = False  # the centre itself, not a pseudo-source
    start, vf, vl = mesh.vertex_faces
    seeds_f = np.array(seed_rows_f, dtype=float).reshape(-1, 7)
    seeds_i = np.array(seed_rows_i, dtype=np.int64).reshape(-1, 5)
    max_windows = MAX_WINDOWS_PER_FACE * len(F) + len(seeds_i)
    # room for the windows from the start (growing copies them): about ten per face within
    # reach on a saddle-rich mesh (23k on the 24k torus at 0.12 of the diagonal), twice
    # as many faces as vertices; the vertices within reach estimated by area
    n_near = len(mesh.vertices) if not np.isfinite(reach) else min(
        len(mesh.vertices), int(np.pi * reach**2 / float(mesh.face_areas.sum()) * len(mesh.vertices)) + 16)
    cap = min(max(1024, WINDOWS_PER_VERTEX * n_near), max_windows)
    D = np.full(len(mesh.vertices), np.inf)
    fb, ib, complete = _window_propagation.propagate(
        _window_arrays.PropagationMesh(F, mesh.face_normals, mesh.face_frames, mesh.adjacency, P2, start, vf, vl),
        _window_arrays.Seeds(seeds_f, seeds_i, np.array(direct_f, dtype=float), np.array(direct_r, dtype=float),
                 np.array(direct_i, dtype=np.int64)),
        D, ps.copy(), reach, cap, max_windows,
    )
    if not complete:
        raise GeodesicError(
            f"the wavefront towards {centre} needed more than {MAX_WINDOWS_PER_FACE} windows per face of the mesh"
        )
    if np.isfinite(reach):
        D[D >= reach] = np.inf
    ps &= np.isfinite(D)
    psv = np.flatnonzero(ps)
    vq = np.full(len(D), -1, dtype=np.int64)
    vq[psv] = np.arange(len(psv))
    W = _window_arrays.windows_of(fb, ib, np.zeros((len(psv), 3, 3)))  # views of the buffers (source_frames apart)
    W.frame_row[0] = vq
    W.distance[0] = D
    W.reach[0] = reach
    by_distance = psv[np.argsort(D[psv], kind="stable")]
    check = _exact_log.vertex_frames(F, mesh.face_normals, mesh.face_frames, P2, W, by_distance, start, vf, vl)
    covered = _window_propagation.covered_faces(F, D, float(radius))  # (inf: every vertex within reach)
    covered[list(holding)] = True
    ib[len(ib) - len(covered):] = covered  # (_window_arrays.is_covered reads it)
    return GeodesicStructure(
        centre=centre,
        radius=float(radius),
        vertex_distance=W.distance[0],
        covered=covered,
        windows=W,
        buffers=(fb, ib),
        self_check=float(check),
        build_seconds=time.perf_counter() - t0,
    )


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

    mesh: MeshGeometry
    tolerance: float | None = None
    max_bytes: int = 512 * 2**20
    default_radius: float | None = None
    _entries: "OrderedDict[tuple, GeodesicStructure]" = field(default_factory=OrderedDict, repr=False)
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False)
    _stats: CacheStats = field(default_factory=CacheStats, repr=False)
    #: ``(centre, structure, centre as (x, y, z, face), *structure.buffers)`` of the last :meth:`for_point`
    #: (None once entries change): :meth:`recent`'s answer, no lock, key or lookup; read-only
    last_used: "tuple[SurfacePoint, GeodesicStructure, np.ndarray, np.ndarray, np.ndarray] | None" = field(
        default=None, repr=False)

    def __post_init__(self) -> None:
        if self.tolerance is None:
            self.tolerance = 1e-6 * self.mesh.diagonal
        if self.default_radius is None:
            self.default_radius = 0.1 * self.mesh.diagonal

    def _radius0(self) -> float:
        """``default_radius`` (set by ``__post_init__``)."""
        assert self.default_radius is not None
        return float(self.default_radius)

    def _cell(self) -> float:
        """``tolerance`` (set by ``__post_init__``)."""
        assert self.tolerance is not None
        return float(self.tolerance)

    def key(self, centre: SurfacePoint) -> tuple:
        """The grid cell of ``centre``'s position (cells of size ``tolerance``)."""
        x, y, z = centre.position.tolist()
        t = self.tolerance
        return (round(x / t), round(y / t), round(z / t))

    def get(self, centre, radius: float | None = None) -> GeodesicStructure:
        """The structure for ``centre`` covering at least ``radius`` (built on a miss)."""
        c = self.mesh.surface_point(centre)
        radius = self._radius0() if radius is None else float(radius)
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

    def _lookup(self, k: tuple, c: SurfacePoint):
        """The entry for key ``k``, or for a neighbouring grid cell whose centre lies
        within ``tolerance`` of ``c`` (two centres that close may round to adjacent
        cells).  Call with the lock held.  Returns ``(key, structure or None)``."""
        s = self._entries.get(k)
        if s is not None:
            return k, s
        for dk in _NEIGHBOUR_CELLS:
            k2 = (k[0] + dk[0], k[1] + dk[1], k[2] + dk[2])
            s = self._entries.get(k2)
            if s is not None and np.linalg.norm(s.centre.position - c.position) <= self._cell():
                return k2, s
        return k, None

    def for_point(self, y: SurfacePoint, centre) -> GeodesicStructure:
        """A structure towards ``centre`` that covers the face of ``y``: the cached one
        if it does, else one built (or rebuilt) with a radius large enough."""
        c = self.mesh.surface_point(centre)
        with self._lock:
            k, s = self._lookup(self.key(c), c)
            if s is not None and s.covers(y.face):
                self._entries.move_to_end(k)
                self._stats.hits += 1
                self._remember(c, s)
                return s
        chord = float(np.linalg.norm(y.position - c.position))
        radius = max(self._radius0(), 2.0 * chord + 4.0 * self.mesh.mean_edge_length)
        while True:
            s = self.get(c, radius)
            if s.covers(y.face):
                self._remember(c, s)
                return s
            if not np.isfinite(s.radius):
                raise OffSurfaceError(
                    f"no geodesic from face {y.face} to the centre on face {c.face}: "
                    "they lie on parts of the mesh that are not connected"
                )
            radius = 2.0 * s.radius if s.radius < self.mesh.diagonal * 2 else np.inf

    def recent(self, centre: SurfacePoint) -> "tuple[SurfacePoint, GeodesicStructure, np.ndarray, np.ndarray, np.ndarray] | None":
        """``(centre, structure, centre's (x, y, z, face), *structure.buffers)`` for the structure :meth:`for_point`
        last returned, if it was for this very ``centre`` object and no entry has changed
        since; else None (then ask :meth:`for_point`).  Counts no hit: the compiled query
        the structure answers counts it in the structure's buffer
        (:data:`meshdmp._window_arrays.HITS`), which :meth:`stats` adds up."""
        r = self.last_used
        if r is not None and r[0] is centre:
            return r
        return None

    def _remember(self, c: SurfacePoint, s: GeodesicStructure) -> None:
        self.last_used = (c, s, np.array([c.position[0], c.position[1], c.position[2], float(c.face)]), *s.buffers)

    def _retire(self, s: GeodesicStructure) -> None:
        """``s`` leaves the cache: its count of compiled queries joins the hits (lock held)."""
        from ._window_arrays import HITS

        self._stats.hits += int(s.buffers[1][HITS])

    def _insert(self, k: tuple, s: GeodesicStructure) -> None:
        with self._lock:
            self.last_used = None
            old = self._entries.pop(k, None)
            if old is not None:
                self._stats.bytes -= old.nbytes
                self._retire(old)
            self._entries[k] = s
            self._stats.builds += 1
            self._stats.build_seconds += s.build_seconds
            self._stats.bytes += s.nbytes
            while self._stats.bytes > self.max_bytes and len(self._entries) > 1:
                _, ev = self._entries.popitem(last=False)
                self._stats.bytes -= ev.nbytes
                self._retire(ev)
                self._stats.evictions += 1

    def warm(self, centres: Iterable, radius: float | None = None, progress: bool = False) -> CacheStats:
        """Build (or refresh) the structures for ``centres`` ahead of use."""
        centres = list(centres)
        it: Iterable[Any] = centres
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
        from ._window_arrays import HITS

        with self._lock:
            s = CacheStats(**self._stats.to_dict())
            s.hits += sum(int(e.buffers[1][HITS]) for e in self._entries.values())
            s.entries = len(self._entries)
            s.max_bytes = self.max_bytes
            return s

    def clear(self) -> None:
        with self._lock:
            self.last_used = None
            for e in self._entries.values():
                self._retire(e)
            self._entries.clear()
            self._stats.bytes = 0

    def __len__(self) -> int:
        return len(self._entries)
