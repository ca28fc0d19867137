"""Triangle meshes as discrete manifolds (paper §II–III-B).

:class:`Mesh` validates and cleans its input once (see :mod:`meshdmp._cleaning`),
then answers the operators MeshDMP needs:

=====================  ==========================================================
``project(x)``         closest surface point (R-tree BVH over the faces)
``normal(p)``          unit normal of the face holding ``p`` (outward)
``smooth_normals``     the continuous normal field: angle-weighted vertex normals
                       interpolated barycentrically on each face (tool axis)
``log(p, q)``          ``Log_p(q)``: initial tangent of the shortest geodesic, of
                       length the geodesic distance (eq. 6); exact polyhedral
                       distances, served from a :class:`GeodesicCache` keyed by ``q``
``exp(p, v)``          ``Exp_p(v)``: straightest-geodesic walk (Algorithm 1 with
                       hinge rotation); stops *on* the boundary with
                       ``hit_boundary=True`` instead of leaving the mesh
``transport(p, q, v)`` discrete Levi-Civita transport along the geodesic p -> q
``log_and_transport``  ``Log_p(q)`` and ``P_{p->q}`` as a rotation (3, 3), along the
                       geodesic or, for nearby points, the chord's straightest walk
``geodesic(p, q)``     the geodesic polyline (eq. 2)
=====================  ==========================================================

Points are :class:`SurfacePoint` (face + barycentric coordinates) or 3-D points,
which are projected onto the mesh first.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np

from . import _bvh
from . import _exp_map
from . import _log_query
from . import _exact_log
from .errors import GeodesicError, OffSurfaceError
from .geodesic import GeodesicCache
from .surface_point import SurfacePoint

__all__ = ["Mesh", "SurfacePoint"]

#: the dtype of the arrays the compiled point queries take as they are
_FLOAT64 = np.dtype(np.float64)


class Mesh:
    """A validated, consistently oriented triangle mesh.

    Parameters
    ----------
    vertices : array_like, shape (n, 3)
    faces : array_like, shape (m, 3)
    repair : bool
        Also apply the documented repairs (split pinched vertices, drop slivers
        and faces on non-manifold edges, keep the largest component, fill small
        holes); see
        :func:`meshdmp._cleaning.clean_mesh`.
    name : str
    offset_tolerance : float, optional
        Largest distance from the surface at which :meth:`project` accepts a point
        (default 5 % of the bounding-box diagonal); farther raises
        :class:`~meshdmp.errors.OffSurfaceError`.
    validate : bool
        Skip cleaning for arrays already produced by ``clean_mesh`` (internal).
    """

    def __init__(
        self,
        vertices,
        faces,
        *,
        repair: bool = False,
        name: str = "mesh",
        offset_tolerance: float | None = None,
        validate: bool = True,
        **limits,
    ) -> None:
        self.report = None
        if validate:
            # lazy: cleaning needs scipy.sparse and scipy.spatial (~0.6 s to import, as long as
            # the rest of `import meshdmp`), which a client or `meshdmp --help` never uses
            from ._cleaning import clean_mesh

            V, F, self.report = clean_mesh(vertices, faces, repair=repair, source=name, **limits)
        else:
            V = np.asarray(vertices, dtype=np.float64)
            F = np.asarray(faces, dtype=np.int64)
        V = np.ascontiguousarray(V, dtype=np.float64)
        F = np.ascontiguousarray(F, dtype=np.int64)
        V.flags.writeable = False
        F.flags.writeable = False
        self.vertices = V
        self.faces = F
        self.name = name
        self.offset_tolerance = 0.05 * self.diagonal if offset_tolerance is None else float(offset_tolerance)
        self.cache = GeodesicCache(self)
        #: ``(bytes of a 3-D centre, its SurfacePoint)``: the projection of the last centre
        #: given as a position (``log(y, g)`` with the same ``g`` projects it once)
        self._centre_memo: tuple[bytes, SurfacePoint] | None = None

    # ------------------------------------------------------------------ derived
    def _ro(self, a: np.ndarray) -> np.ndarray:
        a = np.ascontiguousarray(a)
        a.flags.writeable = False
        return a

    @cached_property
    def face_normals(self) -> np.ndarray:
        V, F = self.vertices, self.faces
        n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
        return self._ro(n / np.linalg.norm(n, axis=1, keepdims=True))

    @cached_property
    def vertex_normals(self) -> np.ndarray:
        """(n, 3) unit vertex normals, angle-weighted (Thürmer & Wüthrich): the face normals
        around a vertex summed with the face's interior angle at it, so the result does not
        depend on how the surface around the vertex is triangulated. A vertex whose sum
        vanishes (a needle tip) takes the normal of one of its faces."""
        V, F = self.vertices, self.faces
        E = [V[F[:, (j + 1) % 3]] - V[F[:, j]] for j in range(3)]  # edge j -> j+1
        N = np.zeros_like(V)
        fallback = np.zeros_like(V)
        for j in range(3):
            a, b = E[j], -E[(j + 2) % 3]  # the two edges leaving vertex j
            cos = np.einsum("ij,ij->i", a, b) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1))
            np.add.at(N, F[:, j], np.arccos(np.clip(cos, -1.0, 1.0))[:, None] * self.face_normals)
            fallback[F[:, j]] = self.face_normals
        norm = np.linalg.norm(N, axis=1)
        weak = norm < 1e-9
        N[weak] = fallback[weak]
        norm[weak] = 1.0
        return self._ro(N / norm[:, None])

    def smooth_normals(self, faces, bary) -> np.ndarray:
        """(k, 3) unit normals of the smooth field at surface points (``faces`` (k,),
        ``bary`` (k, 3)): the barycentric interpolation of :attr:`vertex_normals`, so the
        field is continuous across edges and vertices (Phong normals). Where the
        interpolation nearly vanishes the face normal is used."""
        faces = np.asarray(faces, dtype=np.int64).reshape(-1)
        bary = np.asarray(bary, dtype=np.float64).reshape(-1, 3)
        N = np.einsum("kj,kji->ki", bary, self.vertex_normals[self.faces[faces]])
        norm = np.linalg.norm(N, axis=1)
        weak = norm < 1e-6
        N[weak] = self.face_normals[faces[weak]]
        norm[weak] = 1.0
        return N / norm[:, None]

    @cached_property
    def face_areas(self) -> np.ndarray:
        V, F = self.vertices, self.faces
        return self._ro(0.5 * np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1))

    @cached_property
    def face_centroids(self) -> np.ndarray:
        return self._ro(self.vertices[self.faces].mean(axis=1))

    @cached_property
    def face_circumradii(self) -> np.ndarray:
        """Largest distance from each face's centroid to its vertices (bounding sphere)."""
        return self._ro(np.linalg.norm(self.vertices[self.faces] - self.face_centroids[:, None, :], axis=2).max(axis=1))

    @cached_property
    def diagonal(self) -> float:
        return float(np.linalg.norm(self.vertices.max(axis=0) - self.vertices.min(axis=0)))

    @cached_property
    def mean_edge_length(self) -> float:
        V, F = self.vertices, self.faces
        e = np.linalg.norm(V[F] - V[np.roll(F, -1, axis=1)], axis=2)
        return float(e.mean())

    @cached_property
    def adjacency(self) -> np.ndarray:
        """(m, 3): face across the edge opposite each local vertex, -1 on the boundary."""
        F = self.faces
        m = len(F)
        a = F[:, [1, 2, 0]].reshape(-1)  # edge opposite local vertex j: (j+1, j+2)
        b = F[:, [2, 0, 1]].reshape(-1)
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        key = lo * (int(F.max()) + 1) + hi
        order = np.argsort(key, kind="stable")
        ks = key[order]
        adj = np.full(3 * m, -1, dtype=np.int64)
        same = np.flatnonzero(ks[1:] == ks[:-1])
        i, j = order[same], order[same + 1]
        adj[i] = j // 3
        adj[j] = i // 3
        return self._ro(adj.reshape(m, 3))

    @cached_property
    def max_edge_length(self) -> float:
        V, F = self.vertices, self.faces
        return float(np.linalg.norm(V[F] - V[np.roll(F, -1, axis=1)], axis=2).max())

    @cached_property
    def face_frames(self) -> np.ndarray:
        """(m, 2, 3): each face's in-plane orthonormal axes ``x`` (along its first
        edge) and ``y = n x x``; with :attr:`face_coords` its 2-D frame, origin at
        its first vertex."""
        V, F = self.vertices, self.faces
        x = V[F[:, 1]] - V[F[:, 0]]
        x /= np.linalg.norm(x, axis=1, keepdims=True)
        y = np.cross(self.face_normals, x)
        return self._ro(np.stack([x, y], axis=1))

    @cached_property
    def face_coords(self) -> np.ndarray:
        """(m, 3, 2): the 2-D coordinates of each face's corners in its frame
        (:attr:`face_frames`); corner 0 at the origin, corner 1 on the x axis."""
        V, F = self.vertices, self.faces
        E = V[F] - V[F[:, :1]]
        return self._ro(np.einsum("mkc,mac->mka", E, self.face_frames))

    @cached_property
    def vertex_faces(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Faces around each vertex: ``(start (n + 1,), faces (3m,), local index (3m,))``;
        vertex ``v``'s are ``faces[start[v]:start[v + 1]]``, ``v`` being their corner
        ``local``."""
        F = self.faces
        flat = F.reshape(-1)
        order = np.argsort(flat, kind="stable")
        start = np.zeros(len(self.vertices) + 1, dtype=np.int64)
        np.cumsum(np.bincount(flat, minlength=len(self.vertices)), out=start[1:])
        return self._ro(start), self._ro(order // 3), self._ro(order % 3)

    @cached_property
    def pseudo_source_vertices(self) -> np.ndarray:
        """(n,) bool: the vertices a shortest path may pass through, saddle vertices
        (angle sum above ``2 pi + 1e-9``) and boundary vertices.  A path through a
        flatter vertex bends by less than 1e-9 there: the straight windows on both
        sides of it serve it."""
        V, F = self.vertices, self.faces
        ang = np.zeros(len(V))
        for j in range(3):
            a = V[F[:, (j + 1) % 3]] - V[F[:, j]]
            b = V[F[:, (j + 2) % 3]] - V[F[:, j]]
            cos = np.einsum("ij,ij->i", a, b) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1))
            np.add.at(ang, F[:, j], np.arccos(np.clip(cos, -1.0, 1.0)))
        out = ang > 2.0 * np.pi + 1e-9
        out[self.boundary_edges.reshape(-1)] = True
        return self._ro(out)

    @cached_property
    def boundary_edges(self) -> np.ndarray:
        """(k, 2) vertex pairs of the edges on the mesh boundary."""
        f, j = np.nonzero(self.adjacency < 0)
        F = self.faces
        return self._ro(np.column_stack([F[f, (j + 1) % 3], F[f, (j + 2) % 3]]))

    def info(self) -> dict:
        """JSON-able summary (sizes, extent, boundary, cleaning report)."""
        lo, hi = self.vertices.min(axis=0), self.vertices.max(axis=0)
        out = {
            "name": self.name,
            "n_vertices": int(len(self.vertices)),
            "n_faces": int(len(self.faces)),
            "bbox_min": lo.tolist(),
            "bbox_max": hi.tolist(),
            "diagonal": self.diagonal,
            "offset_tolerance": self.offset_tolerance,
            "mean_edge_length": self.mean_edge_length,
            "area": float(self.face_areas.sum()),
            "n_boundary_edges": int(len(self.boundary_edges)),
        }
        if self.report is not None and hasattr(self.report, "to_dict"):
            out["report"] = self.report.to_dict()
        return out

    def __repr__(self) -> str:
        return f"Mesh({self.name!r}, {len(self.vertices)} vertices, {len(self.faces)} faces)"

    # ---------------------------------------------------------------- points
    @cached_property
    def _tree(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The AABB tree over the faces (:func:`meshdmp._bvh.build`), packed for the queries
        (:func:`meshdmp._bvh.pack`): ``(nodes, tris, order)``."""
        nodes, tris, order = _bvh.pack(self.vertices, self.faces, *_bvh.build(self.vertices, self.faces))
        return self._ro(nodes), self._ro(tris), self._ro(order)

    @cached_property
    def _query_buffers(self) -> tuple[np.ndarray, np.ndarray]:
        """The mesh as the compiled point queries read it (:func:`meshdmp._log_query.mesh_buffers`)."""
        return _log_query.mesh_buffers(self.faces, self.face_frames, self.face_coords, *self._tree)

    def project_many(self, points) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Exact closest surface points of ``points`` (k, 3), by an AABB tree over
        the faces (:mod:`meshdmp._bvh`, built on first use).

        Returns
        -------
        faces (k,), bary (k, 3), positions (k, 3), distances (k,)
        """
        X = np.ascontiguousarray(np.asarray(points, dtype=float).reshape(-1, 3))
        if not np.isfinite(X).all():
            bad = np.flatnonzero(~np.isfinite(X).all(axis=1))[:5].tolist()
            raise OffSurfaceError(f"{len(bad)}+ query points are not finite (first rows {bad})")
        n = len(X)
        tri = np.empty(n, dtype=np.int64)
        bary = np.empty((n, 3))
        P = np.empty((n, 3))
        dist = np.empty(n)
        _bvh.closest(*self._tree, X, tri, bary, P, dist)
        return tri, bary, P, dist

    @property
    def face_tree(self) -> tuple[np.ndarray, ...]:
        """``(nodes, tris, order)``: the AABB tree over the faces as :func:`meshdmp._bvh.pack`
        lays it out, the leading arguments of the compiled queries of :mod:`meshdmp._bvh`
        (``distance_within``, ``closest``, ``nearest``) for callers that loop over many points
        in compiled code (the link clearance of :mod:`meshdmp.preflight`)."""
        return self._tree

    def distance_within(self, x, within: float) -> float:
        """Exact distance from ``x`` (3,) to the surface if it is at most ``within``, else
        ``inf``: the same AABB tree as :meth:`project_many`, whose descent skips every box
        farther than ``within`` (a few us per point; the bridge's off-surface check)."""
        x = np.asarray(x, dtype=np.float64)
        return float(_bvh.distance_within(*self._tree, x, float(within)))

    def project(self, x) -> SurfacePoint:
        """Closest point on the surface to ``x`` (3,).

        Raises
        ------
        OffSurfaceError
            ``x`` is farther than ``offset_tolerance`` from the surface, or not finite.
        """
        x = np.asarray(x, dtype=float).reshape(3)
        f, b, P, d = self.project_many(x[None])
        if d[0] > self.offset_tolerance:
            raise OffSurfaceError(
                f"point {np.array2string(x, precision=4)} is {d[0]:.4g} from the surface of "
                f"{self.name!r}, more than the tolerance {self.offset_tolerance:.4g}: pass a point on "
                "the part (or raise offset_tolerance)"
            )
        return SurfacePoint(int(f[0]), b[0], P[0], float(d[0]))

    def surface_point(self, p) -> SurfacePoint:
        """``p`` as a :class:`SurfacePoint` (projecting a 3-D point)."""
        if isinstance(p, SurfacePoint):
            return p
        return self.project(p)

    def point(self, face: int, bary) -> SurfacePoint:
        """The surface point on ``face`` at barycentric coordinates ``bary``."""
        b = np.asarray(bary, dtype=float)
        return SurfacePoint(int(face), b, b @ self.vertices[self.faces[face]])

    def normal(self, p) -> np.ndarray:
        """Unit normal at ``p`` (the face normal; consistent with the orientation)."""
        return np.array(self.face_normals[self.surface_point(p).face])

    def to_tangent(self, p, v) -> np.ndarray:
        """Norm-preserving projection of ``v`` onto the tangent plane at ``p``."""
        p = self.surface_point(p)
        return _exp_map.project_to_face_plane(self.face_normals, p.face, np.asarray(v, dtype=float))

    # -------------------------------------------------------------- operators
    def _walk(self, p: SurfacePoint, v: np.ndarray, record: bool = False, max_points: int = 0):
        path = np.empty((max(max_points, 2), 3))
        out = _exp_map.walk(self.vertices, self.faces, self.face_normals, self.adjacency, p.face, p.bary, v, path,
                            record)
        return out, path

    def exp(self, p, v) -> SurfacePoint:
        """``Exp_p(v)``: walk the straightest geodesic from ``p`` along ``v``.

        ``v`` is first projected onto the tangent plane at ``p`` (norm-preserving).
        On an open surface the walk stops on the boundary edge it reaches; the
        result then has ``hit_boundary=True`` and ``travelled < |v|``.
        """
        p = self.surface_point(p)
        v = self.to_tangent(p, v)
        (f, b, pos, hit, travelled, _, _, _), _ = self._walk(p, v)
        return SurfacePoint(int(f), b, pos, 0.0, bool(hit), float(travelled))

    def _centre(self, q) -> SurfacePoint:
        """``q`` as a :class:`SurfacePoint`; a 3-D point's projection is kept for the next
        call with the same coordinates (a fixed centre given as a position)."""
        if isinstance(q, SurfacePoint):
            return q
        x = np.asarray(q, dtype=np.float64)
        key = x.tobytes()
        memo = self._centre_memo
        if memo is not None and memo[0] == key:
            return memo[1]
        c = self.project(x)
        self._centre_memo = (key, c)
        return c

    def log(self, p, q) -> np.ndarray:
        """``Log_p(q)`` (paper eq. 6): a vector in the tangent plane at ``p`` whose
        direction is the initial tangent of the shortest polyhedral geodesic to ``q``
        and whose length is its length, exact for every ``p`` in a face the structure
        covers (:mod:`meshdmp._exact_log`).  Served from ``self.cache`` keyed by ``q``.

        Where two shortest paths tie (``p`` on the cut locus of ``q``) the first
        candidate in a fixed order wins (windows of ``p``'s face in the structure's
        order, then its corners): the same inputs give the same path every time.

        With the structure for ``q`` warm (the same ``q`` as the last call, as a
        :class:`SurfacePoint` object or as coordinates), the projection of ``p`` and the
        minimum run in one compiled call (:mod:`meshdmp._log_query`); anything else takes
        the general path (which builds or grows the structure, or raises).  For many
        points towards one centre, :meth:`log_many`.
        """
        r = self.cache.last_used
        if r is not None and (q is r[0] or (type(q) is np.ndarray and self._centre_memo is not None
                                             and self._centre_memo[1] is r[0] and self._centre_memo[0] == q.tobytes())):
            # the structure of the last query to this centre (cache.recent; a centre given as
            # coordinates: the same values as the memo's, whose projection that query used)
            v = np.empty(3)
            mf, mi = self._query_buffers
            if type(p) is np.ndarray and p.dtype is _FLOAT64 and p.ndim == 1:
                st = _log_query.log_at_position(mf, mi, r[3], r[4], r[2], p, self.offset_tolerance, v)
            elif isinstance(p, SurfacePoint):
                st = _log_query.log_at_surface_point(mf, mi, r[3], r[4], r[2], p.face, p.bary, p.position, v)
            else:
                x = np.asarray(p, dtype=np.float64)
                st = _log_query.log_at_position(mf, mi, r[3], r[4], r[2], x, self.offset_tolerance, v) \
                    if x.ndim == 1 else _log_query.NOT_A_POINT
            if st == 0:  # _log_query.OK
                return v
        return self.log_and_transport(p, q if isinstance(q, SurfacePoint) else self._centre(q))[0]

    def log_many(self, points, q) -> np.ndarray:
        """``Log_y(q)`` for every row ``y`` of ``points`` (k, 3), each projected onto the
        mesh first: the rows of :meth:`log` in one compiled call (the structure for ``q``
        from ``self.cache``, grown once if a point lies beyond it).

        Returns
        -------
        array, shape (k, 3)

        Raises
        ------
        OffSurfaceError, GeodesicError
            As :meth:`log` does for the first row that raises.
        """
        X = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 3))
        out = np.empty_like(X)
        status = np.empty(len(X), dtype=np.int64)
        c = self._centre(q)
        rows = np.arange(len(X))
        mf, mi = self._query_buffers
        while len(rows):
            r = self.cache.recent(c)
            if r is None:  # build (or find) the structure through the general path, row by row
                out[rows[0]] = self.log_and_transport(X[rows[0]], c)[0]
                rows = rows[1:]
                continue
            fb, ib = r[3], r[4]
            Xr = X if len(rows) == len(X) else np.ascontiguousarray(X[rows])
            o = out if len(rows) == len(X) else np.empty_like(Xr)
            bad = _log_query.log_at_positions(mf, mi, fb, ib, r[2], Xr, self.offset_tolerance, o, status[: len(rows)])
            if o is not out:
                out[rows] = o
            if bad == 0:
                break
            rows = rows[np.flatnonzero(status[: len(rows)] != _log_query.OK)]
            out[rows[0]] = self.log_and_transport(X[rows[0]], c)[0]  # grows the structure, or raises
            rows = rows[1:]
        return out

    def log_and_transport(self, p, q, *, path: str = "geodesic") -> tuple[np.ndarray, np.ndarray]:
        """``Log_p(q)`` and the parallel transport ``P_{p->q}`` as its rotation matrix (paper
        §III-A: ``P_{p->q}(v) = R v``, ``R`` the rotation taking the path's tangent at ``p``
        to its tangent at ``q``).

        Parameters
        ----------
        p, q : SurfacePoint or array, shape (3,)
            Surface points (3-D points are projected first).
        path : {"geodesic", "chord"}
            ``"geodesic"``: along the exact shortest geodesic (the structure keyed by ``q``
            from ``self.cache``; ``v`` is ``Log_p(q)``, eq. 6).  ``"chord"``: along the
            straightest walk from ``p`` in the direction of the chord ``q - p`` (its
            norm-preserving projection onto ``T_p``, which is ``v``): for points a few
            faces apart (consecutive samples, neighbouring anchors of a moving centre),
            with no geodesic structure built (the hinges of the edges that walk crosses,
            which for such points are those of the geodesic but for round-off or a
            face corner cut differently).

        Returns
        -------
        v : array, shape (3,)
            Tangent at ``p``: ``Log_p(q)`` (``"geodesic"``) or the chord's walk vector.
        R : array, shape (3, 3)
            Rotation taking ``T_p`` to ``T_q`` (the composition of the hinge rotations about
            the edges crossed; ``R @ n_p = n_q``); the identity when ``p`` and ``q`` share
            a face, where ``v = q - p`` exactly.

        Raises
        ------
        GeodesicError
            ``"geodesic"``: ``p`` is not reached by ``q``'s structure even once grown.
        """
        p = self.surface_point(p)
        q = self.surface_point(q)
        if p.face == q.face:
            return q.position - p.position, np.eye(3)
        if path == "chord":
            d = _exp_map.project_to_face_plane(self.face_normals, p.face, q.position - p.position)
            return d, self._walk(p, d)[0][5]
        if path != "geodesic":
            raise ValueError(f"path must be 'geodesic' or 'chord', got {path!r}")
        v, R, _ = self._log_exact(p, q)
        return v, R

    def _log_exact(self, p: SurfacePoint, q: SurfacePoint) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(Log_p(q), R, d)``: the log, the transport ``R`` (3, 3) from ``p``'s face
        plane to ``q``'s along the path, and the path's unit direction ``d`` on arrival."""
        s = self.cache.for_point(p, q)
        v, R, d, ok = _exact_log.log(
            self.faces, self.face_normals, self.face_frames, self.face_coords, s.windows, 0, p.face, p.bary
        )
        if not ok:  # a covered face always has a candidate within reach: never silently wrong
            raise GeodesicError(
                f"no exact geodesic from face {p.face} to the centre on face {q.face} within the "
                f"structure's reach {s.windows.reach[0]:.6g}"
            )
        return v, R, d

    def distance(self, p, q) -> float:
        """Geodesic distance between ``p`` and ``q``."""
        return float(np.linalg.norm(self.log(p, q)))

    def _trace_to_centre(self, p: SurfacePoint, q: SurfacePoint, record: bool = False):
        v = self.log(p, q)
        n = int(8 + 4 * np.linalg.norm(v) / max(self.mean_edge_length * 0.2, 1e-300)) if record else 0
        return self._walk(p, v, record=record, max_points=n)

    def transport(self, p, q, v) -> np.ndarray:
        """Parallel transport of ``v`` (tangent at ``p``) along the geodesic to ``q``.

        The composition of the hinge rotations about the edges the geodesic crosses
        (discrete Levi-Civita transport); it preserves length exactly.
        """
        p = self.surface_point(p)
        q = self.surface_point(q)
        v = self.to_tangent(p, v)
        if p.face == q.face:
            return v
        w = self.log_and_transport(p, q)[1] @ v
        # the walk may end a hair short of q's face (round-off): land in q's plane
        return _exp_map.project_to_face_plane(self.face_normals, q.face, w)

    def geodesic(self, p, q) -> np.ndarray:
        """The geodesic from ``p`` to ``q`` as a polyline (k, 3) (paper eq. 2).

        The straightest walk from ``p`` along ``log(p, q)``: the exact shortest path where
        it passes no saddle/boundary vertex; where it does (the walk cannot bend there)
        the walk leaves the path at that vertex and the polyline's last point is set to
        ``q``.  ``log``, ``distance`` and ``transport`` follow the exact path in both cases.
        """
        p = self.surface_point(p)
        q = self.surface_point(q)
        if p.face == q.face:
            return np.vstack([p.position, q.position])
        (_, _, _, _, _, _, _, n), path = self._trace_to_centre(p, q, record=True)
        path = path[:n].copy()
        path[-1] = q.position
        return path
