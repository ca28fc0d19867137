"""Cleaning and validation of triangle meshes (paper §II).

MeshDMP's operators (closest point, log/exp maps, parallel transport) need a
*connected, oriented, edge- and vertex-manifold* triangle mesh with finite
coordinates.  :func:`clean_mesh` turns the arrays a file loader returns into
such a mesh or raises an :class:`~meshdmp.errors.InvalidMeshError` subclass
whose message says what is wrong, how many, where (first offending indices, in
the *input* numbering) and what to do.

Always done (``repair=False``), in this order:

1. shape/dtype checks; face indices in ``[0, n_vertices)`` (checked element by
   element, not with a min/max shortcut); raw size limits;
2. drop unreferenced vertices, then refuse non-finite (or absurdly large,
   ``|x| > 1e100``) coordinates;
3. weld vertices closer than ``weld_tolerance`` x the bounding-box diagonal
   (exact duplicates, STL soups, OBJ UV seams), but never into a pinch the file
   did not have: where the faces around a welded vertex form separate fans and
   each fan is one vertex of the file (two sheets of a shell touching at a
   point, each with its own vertex there), the vertices are kept apart (step 5
   checks this; a fan the weld itself puts together, as in a polygon soup, does
   not say which fans belong together, and the pinch is reported);
4. drop degenerate faces (a repeated index, or zero area: height below 1e-12 of
   the longest edge) and duplicate faces (same vertex set, any winding);
5. check edge-manifoldness (no edge in more than two faces) and
   vertex-manifoldness (the faces around every vertex form one fan);
6. orient consistently: a breadth-first search over the face adjacency graph
   (here: connected components of its orientation double cover, which is the
   same search done in C) flips faces to agree with their neighbours; a
   non-orientable mesh (Moebius strip) is refused;
7. refuse more than one connected component;
8. orient the whole mesh so that, for a closed mesh, the signed volume is
   positive (normals point outward); an open mesh keeps the winding that most
   of its area (in the file) already had.

Each step is a function of this module, run in the order of :data:`CLEANING_STEPS`
(``unreferenced``, ``weld``, ``degenerate``, ``edge-manifold``, ``vertex-manifold``,
``components``, ``orient``, ``fill-holes``, ``outward``) on one :class:`_Cleaning` state;
:attr:`MeshReport.steps` pairs each change with the step that made it.

``repair=True`` adds, each reported in :attr:`MeshReport.repairs`:

* remove slivers: faces with area below ``sliver_ratio`` x the median face area
  (before step 5);
* resolve non-manifold edges: on each edge with more than two faces keep the
  two faces that continue the surface most smoothly (their half-planes about
  the edge closest to opposite), drop the others;
* split pinched vertices: one copy of the vertex per fan of faces, each copy
  moved by ``SPLIT_OFFSET`` (1e-6) of the diagonal into its fan so that the
  result survives being saved and welded again;
* keep the largest connected component (by area), dropping the others, when it
  holds at least ``MIN_KEPT_AREA`` (a quarter) of the area; a mesh of many
  similar pieces (a triangle soup) is refused even then;
* fill small holes (after orienting): every boundary loop whose perimeter is
  below ``hole_perimeter`` (default ``HOLE_EDGES`` = 16 mean edge lengths, but at
  most ``HOLE_DIAGONAL`` = 0.1 of the bounding-box diagonal, so that a coarse CAD
  part's openings stay) gets the triangulation of its polygon with the least
  total area (dynamic programming over the loop), using no new vertex, no edge
  already in the mesh, no degenerate triangle and no triangle whose normal is
  more than 60 degrees from the mean normal of the faces around the hole; wound
  like those faces.  A hole with no such triangulation (a scan's fold-over, a
  loop twisted like a bow tie) stays open and is counted.  Larger loops (real
  openings, outer rims) are kept.  Note that a designed hole below the bound (a
  bolt hole on a finely meshed part) is filled too: pass ``hole_perimeter``.

Creases, adjacent faces whose normals have ``dot <= 0`` (a dihedral turn of 90
degrees or more), violate the paper's eq. (1).  They are *reported*
(:attr:`MeshReport.creases`), not refused: the operators still work across them
(exp map and transport unfold about the shared edge), but the surface normal,
and so the tool's z axis and the tangent plane a skill's forcing lives in,
jumps by 90 degrees or more there, and a closest-point projection near such an
edge may switch between the two faces.

Outcome on the public test meshes (``../shared/meshes``; sizes after cleaning):

=============================  ==========================  =============================================
file                           ``repair=False``            ``repair=True``
=============================  ==========================  =============================================
broken/gc_moebius.obj          NonOrientableError          NonOrientableError (no repair exists)
broken/gc_triple_vierbein.obj  NonManifoldError: 20        resolves the 20 edges (drops 20 faces), splits
                               edges in 3 faces            24 pinched vertices, keeps the largest of 14
                                                           components (67 % of the area; 54 of 108
                                                           faces), flips 3 faces
broken/gc_hourglass_ico.obj    NonManifoldError: 1         splits it, keeps one of the two equal cones
                               pinched vertex              (20 of 40 faces)
broken/trimesh_soup.stl        DisconnectedMeshError       DisconnectedMeshError: 100 equal pieces, the
                               (100 components)            largest holds 2 % < ``MIN_KEPT_AREA``
broken/trimesh_wallhole.obj    NonManifoldError: 6         welds 92 -> 35 vertices, drops 11 zero-area
                               pinched vertices (after     faces, splits 6 pinched vertices, keeps the
                               welding and dropping 11     largest of 2 components (95 %; 53 faces)
                               zero-area faces)
broken/trimesh_bunny.ply       NonManifoldError: 125       drops 87 duplicate faces, resolves 125 edges
                               edges in 3-5 faces (after   (drops 91 faces), splits 7 pinched vertices,
                               dropping 87 duplicates)     flips 2 faces, fills 8 of its 15 small holes
                                                           (16135 faces; 12 boundary loops left)
bench/noether_raw_mesh.ply     NonManifoldError: 65        removes 10 slivers, splits 64 pinched
                               pinched vertices            vertices, fills 409 of its 433 small holes
                                                           (931 faces; 24 fold over and stay open): one
                                                           sheet with 27 of its 436 boundary loops left
small/trimesh_torus.STL        welds 26100 -> 4350         same
small/c3d_spot.obj             welds 3225 -> 2930 (UVs)    same
other small/ and bench/ files  load unchanged              same
=============================  ==========================  =============================================

(``tests/unit/test_validate.py`` checks this table against the files.)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph
from scipy.spatial import cKDTree

from .errors import (
    DegenerateMeshError,
    DisconnectedMeshError,
    MeshTooLargeError,
    NonManifoldError,
    NonOrientableError,
)

__all__ = ["CLEANING_STEPS", "CREASE_NOTE", "MeshReport", "clean_mesh"]

#: welding distance, as a fraction of the bounding-box diagonal
WELD_TOLERANCE = 1e-9
#: welding bins vertices into cubes of the welding distance; fuller cubes are collapsed
WELD_CELL_CAP = 64
#: a copy made by splitting a pinched vertex moves this fraction of the diagonal into its fan
SPLIT_OFFSET = 1e-6
#: a face whose height is below this fraction of its longest edge has zero area
DEGENERATE_HEIGHT = 1e-12
#: with ``repair=True``, faces with area below this fraction of the median are slivers
SLIVER_RATIO = 1e-5
#: with ``repair=True``, the largest component must hold at least this fraction of
#: the area: keeping it is meant to remove debris, not to pick one of many pieces
MIN_KEPT_AREA = 0.25
#: with ``repair=True``, holes whose perimeter is below this many mean edge lengths...
HOLE_EDGES = 16.0
#: ...and below this fraction of the bounding-box diagonal are filled
HOLE_DIAGONAL = 0.1
#: a hole with more edges than this is never filled (the triangulation is O(k^3))
MAX_HOLE_EDGES = 400
#: a fill triangle must be at least this high, as a fraction of its longest edge...
FILL_HEIGHT = 1e-9
#: ...and its normal within 60 degrees of the mean normal of the faces around the hole
FILL_MIN_COS = 0.5
#: a boundary loop whose two neighbours of a vertex lie closer than this fraction of the
#: shorter of the two edges is a slit (two copies of one edge chain the weld did not join):
#: with ``repair=True`` it is zipped by merging the two neighbours
SLIT_GAP = 1e-3
#: coordinates beyond this magnitude are refused (their products would overflow)
MAX_COORDINATE = 1e100
#: how many offending indices an error message lists
N_LISTED = 5

REPAIR_HINT = "pass repair=True (CLI: --repair)"

CREASE_NOTE = (
    "adjacent faces whose normals have dot <= 0 violate eq. (1) of the paper; they are "
    "kept: log/exp maps and transport unfold across them, but the normal (tool z axis, "
    "tangent plane of the forcing) turns by 90 degrees or more there"
)


# --------------------------------------------------------------------------------------
# the report


@dataclass(frozen=True, eq=False)
class MeshReport:
    """What :func:`clean_mesh` did to a mesh and what it saw.

    Attributes
    ----------
    repairs : tuple of str
        One human-readable line per change made, in order
        (``"welded 26100 -> 4350 vertices ..."``). Empty for a clean mesh.
    n_boundary_loops : int
        Number of closed boundary curves (holes and outer rims) of the result.
    n_components : int
        Connected components seen before ``repair=True`` kept the largest one
        (the result always has one).
    creases : array of int64, shape (k, 2)
        Pairs of adjacent faces (indices into the *returned* faces) whose unit
        normals have ``dot <= 0``: violations of the paper's eq. (1). Read-only.
    source : str
        Where the arrays came from (a file name or ``"<arrays>"``).
    n_vertices_in, n_faces_in : int
        Sizes as given.
    n_vertices, n_faces : int
        Sizes of the result.
    n_boundary_edges : int
        Edges of the result with one face.
    n_flipped : int
        Faces whose winding differs from the input.
    euler_characteristic : int
        ``V - E + F`` of the result (2 for a sphere, 0 for a torus, 1 for a disc).
    bbox_diagonal : float
        Length of the bounding-box diagonal (mesh units).
    weld_tolerance : float
        Absolute welding distance used (mesh units).
    steps : tuple of (str, str)
        ``repairs`` with the pipeline step that made each change (a name of
        :data:`CLEANING_STEPS`): ``("weld", "welded 26100 -> 4350 vertices ...")``.
    """

    repairs: tuple[str, ...]
    n_boundary_loops: int
    n_components: int
    creases: np.ndarray
    source: str
    n_vertices_in: int
    n_faces_in: int
    n_vertices: int
    n_faces: int
    n_boundary_edges: int
    n_flipped: int
    euler_characteristic: int
    bbox_diagonal: float
    weld_tolerance: float
    steps: tuple[tuple[str, str], ...] = ()

    @property
    def closed(self) -> bool:
        """True when every edge has two faces (no boundary)."""
        return self.n_boundary_edges == 0

    @property
    def n_creases(self) -> int:
        """Number of adjacent face pairs violating eq. (1)."""
        return int(len(self.creases))

    def to_dict(self) -> dict:
        """JSON-able summary; creases as a count and the first pairs."""
        return {
            "source": self.source,
            "n_vertices_in": int(self.n_vertices_in),
            "n_faces_in": int(self.n_faces_in),
            "n_vertices": int(self.n_vertices),
            "n_faces": int(self.n_faces),
            "repairs": list(self.repairs),
            "n_components": int(self.n_components),
            "n_boundary_loops": int(self.n_boundary_loops),
            "n_boundary_edges": int(self.n_boundary_edges),
            "closed": bool(self.closed),
            "euler_characteristic": int(self.euler_characteristic),
            "n_flipped": int(self.n_flipped),
            "n_creases": self.n_creases,
            "creases_first": self.creases[:N_LISTED].tolist(),
            "bbox_diagonal": float(self.bbox_diagonal),
            "weld_tolerance": float(self.weld_tolerance),
            "steps": [list(s) for s in self.steps],
        }

    def summary(self) -> str:
        """A few lines for a person: sizes, topology, repairs, creases."""
        shape = "closed" if self.closed else f"open, {self.n_boundary_loops} boundary loop(s)"
        lines = [
            f"{self.source}: {self.n_vertices_in} -> {self.n_vertices} vertices, "
            f"{self.n_faces_in} -> {self.n_faces} faces; {shape}, "
            f"Euler characteristic {self.euler_characteristic}"
        ]
        if self.repairs:
            lines.append("repairs:")
            lines.extend(f"  - {r}" for r in self.repairs)
        else:
            lines.append("repairs: none needed")
        if self.n_creases:
            first = ", ".join(f"({a}, {b})" for a, b in self.creases[:N_LISTED].tolist())
            more = ", ..." if self.n_creases > N_LISTED else ""
            lines.append(
                f"creases: {self.n_creases} face pair(s) with normals 90 degrees or more "
                f"apart (faces {first}{more}); {CREASE_NOTE}"
            )
        else:
            lines.append("creases: none (eq. (1) of the paper holds)")
        return "\n".join(lines)


# --------------------------------------------------------------------------------------
# helpers


def _listed(idx, k: int = N_LISTED) -> str:
    """``[3, 7, 9, ...]``: the first ``k`` entries of ``idx``."""
    idx = np.asarray(idx).tolist()
    more = ", ..." if len(idx) > k else ""
    return "[" + ", ".join(str(i) for i in idx[:k]) + more + "]"


def _count(k: int, one: str, many: str) -> str:
    return f"{k} {one if k == 1 else many}"


def _face_geometry(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Face normals scaled by twice the area, shape (m, 3), and longest squared edge (m,)."""
    p0, p1, p2 = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    cross = np.cross(p1 - p0, p2 - p0)
    e2 = np.stack(
        [((p1 - p0) ** 2).sum(1), ((p2 - p1) ** 2).sum(1), ((p0 - p2) ** 2).sum(1)], axis=1
    )
    return cross, e2.max(axis=1)


def _areas(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    return 0.5 * np.linalg.norm(_face_geometry(V, F)[0], axis=1)


def _group_rows(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Group equal rows, numbering groups in order of first occurrence.

    Parameters
    ----------
    rows : array, shape (n, k)

    Returns
    -------
    group : array of int64, shape (n,)
        Group of each row, ``0..g-1`` in order of first occurrence.
    first : array of int64, shape (g,)
        Index of the first row of each group (increasing).
    """
    order = np.lexsort(rows.T[::-1])
    srt = rows[order]
    new = np.r_[True, (srt[1:] != srt[:-1]).any(axis=1)]
    first = order[new]  # lexsort is stable: the lowest index of each group
    rank = np.empty(len(first), dtype=np.int64)
    by_first = np.argsort(first)
    rank[by_first] = np.arange(len(first))
    group = np.empty(len(rows), dtype=np.int64)
    group[order] = rank[np.cumsum(new) - 1]
    return group, first[by_first]


class _Edges(NamedTuple):
    """Undirected edges of a face array and how its half-edges map onto them.

    Half-edge ``h = 3 f + k`` runs from ``F[f, k]`` to ``F[f, (k + 1) % 3]``.
    """

    edges: np.ndarray  # (E, 2) vertex pairs, lo < hi
    counts: np.ndarray  # (E,) faces per edge
    order: np.ndarray  # (3m,) half-edges sorted by edge
    starts: np.ndarray  # (E,) first position of each edge in ``order``
    h1: np.ndarray  # (I,) first half-edge of each edge with exactly two faces
    h2: np.ndarray  # (I,) second half-edge of it


def _edge_topology(F: np.ndarray, n: int) -> _Edges:
    he = F[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    lo = np.minimum(he[:, 0], he[:, 1])
    hi = np.maximum(he[:, 0], he[:, 1])
    key = lo * np.int64(n) + hi
    order = np.argsort(key)
    ks = key[order]
    starts = np.flatnonzero(np.r_[True, ks[1:] != ks[:-1]])
    counts = np.diff(np.r_[starts, len(ks)])
    first = order[starts]
    edges = np.stack([lo[first], hi[first]], axis=1)
    two = starts[counts == 2]
    return _Edges(edges, counts, order, starts, order[two], order[two + 1])


def _half_edge_ends(F: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Corner ids (``3 f + k``) at the start and the end of half-edges ``h``."""
    return h, 3 * (h // 3) + (h % 3 + 1) % 3


def _compact(V: np.ndarray, F: np.ndarray, vsrc: np.ndarray):
    """Drop unreferenced vertices; returns V, F, vsrc and how many were dropped."""
    used = np.zeros(len(V), dtype=bool)
    used[F.ravel()] = True
    if used.all():
        return V, F, vsrc, 0
    new = np.cumsum(used) - 1
    return V[used], new[F], vsrc[used], int(len(V) - used.sum())


def _components(m: int, a: np.ndarray, b: np.ndarray) -> tuple[int, np.ndarray]:
    graph = sparse.coo_matrix((np.ones(len(a), dtype=np.int8), (a, b)), shape=(m, m)).tocsr()
    return csgraph.connected_components(graph, directed=False)


# --------------------------------------------------------------------------------------
# the steps


def _as_arrays(vertices, faces, source: str) -> tuple[np.ndarray, np.ndarray]:
    """Validated float64 (n, 3) vertices and int64 (m, 3) faces with indices in range."""
    try:
        V = np.array(vertices, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise DegenerateMeshError(
            f"{source}: vertices are not an array of numbers ({exc}); pass an (n, 3) float array"
        ) from None
    if V.ndim != 2 or V.shape[1] != 3:
        raise DegenerateMeshError(
            f"{source}: vertices must have shape (n, 3), got {V.shape}; pass one xyz row per vertex"
        )
    try:
        F = np.asarray(faces)
    except (TypeError, ValueError) as exc:  # ragged lists
        raise DegenerateMeshError(
            f"{source}: faces are not an (m, 3) array ({exc}); triangulate polygons first"
        ) from None
    if F.size == 0:
        F = F.reshape(0, 3)
    if F.ndim != 2 or F.shape[1] != 3:
        raise DegenerateMeshError(
            f"{source}: faces must have shape (m, 3) (triangles), got {F.shape}; "
            "triangulate polygons first"
        )
    if F.dtype.kind == "f":
        with np.errstate(invalid="ignore"):
            bad = ~np.isfinite(F).all(axis=1) | (F != np.round(F)).any(axis=1)
        if bad.any():
            rows = np.flatnonzero(bad)
            raise DegenerateMeshError(
                f"{source}: {len(rows)} face(s) have non-integer vertex indices, first faces "
                f"{_listed(rows)}; faces must hold integer vertex indices"
            )
    elif F.dtype.kind not in "iu":
        raise DegenerateMeshError(
            f"{source}: faces must hold integer vertex indices, got dtype {F.dtype}"
        )
    n = len(V)
    out = (F < 0) | (F >= n)
    if out.any():
        rows = np.flatnonzero(out.any(axis=1))
        values = F[out][:N_LISTED].tolist()
        raise DegenerateMeshError(
            f"{source}: {len(rows)} face(s) refer to vertices outside 0..{n - 1}, first faces "
            f"{_listed(rows)} (indices {values}); the face array does not belong to this "
            "vertex array, or it is 1-based (subtract 1)"
        )
    return V, F.astype(np.int64)


def _check_finite(V: np.ndarray, vsrc: np.ndarray, source: str) -> None:
    with np.errstate(invalid="ignore"):
        bad = ~(np.abs(V) <= MAX_COORDINATE).all(axis=1)
    if bad.any():
        rows = vsrc[bad]
        raise DegenerateMeshError(
            f"{source}: non-finite or huge (> {MAX_COORDINATE:g}) coordinates at "
            f"{_count(len(rows), 'vertex', 'vertices')} used by faces, first vertices "
            f"{_listed(rows)}; fix or remove them (and their faces) before loading"
        )


def _weld(V: np.ndarray, F: np.ndarray, vsrc: np.ndarray, tol: float):
    """Merge vertices closer than ``tol`` (transitively); the first of each group survives.

    Exact duplicates are merged by sorting; pairs of the remaining distinct
    vertices within ``tol`` are found with a k-d tree.  To keep that linear, the
    vertices are binned into cubes of side ``tol`` first: a cube holding more
    than ``WELD_CELL_CAP`` distinct vertices (a pathological cluster) is
    collapsed onto its first vertex before the search,
    so each vertex has a bounded number of neighbours within ``tol``.
    """
    n = len(V)
    exact, first = _group_rows(V)  # exact duplicates first: a soup has many
    if tol > 0 and len(first) > 1:
        U = V[first]
        cells = np.floor((U - U.min(axis=0)) / tol).astype(np.int64)
        cell, first_in_cell = _group_rows(cells)
        crowded = np.bincount(cell)[cell] > WELD_CELL_CAP
        node = np.where(crowded, first_in_cell[cell], np.arange(len(U)))
        active = np.flatnonzero(node == np.arange(len(U)))
        pairs = cKDTree(U[active]).query_pairs(r=tol, output_type="ndarray")
        if len(pairs) or crowded.any():
            _, joined = _components(len(active), pairs[:, 0], pairs[:, 1])
            position = np.empty(len(U), dtype=np.int64)
            position[active] = np.arange(len(active))
            merged, keep = _group_rows(joined[position[node]][:, None])
            exact, first = merged[exact], first[keep]
    if len(first) == n:
        return V, F, vsrc
    return V[first], exact[F], vsrc[first]


def _degenerate(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Masks of faces with a repeated vertex index, and of faces with zero area."""
    repeated = (F[:, 0] == F[:, 1]) | (F[:, 1] == F[:, 2]) | (F[:, 2] == F[:, 0])
    cross, longest2 = _face_geometry(V, F)
    flat = np.linalg.norm(cross, axis=1) <= DEGENERATE_HEIGHT * longest2
    return repeated, flat & ~repeated


def _duplicates(F: np.ndarray) -> np.ndarray:
    """Mask of faces whose vertex set already appeared in an earlier face."""
    _, first = _group_rows(np.sort(F, axis=1))
    dup = np.ones(len(F), dtype=bool)
    dup[first] = False
    return dup


def _nonmanifold_drop(V: np.ndarray, F: np.ndarray, E: _Edges) -> tuple[np.ndarray, int]:
    """Faces to drop so no edge has more than two faces, and how many edges that fixes.

    On each edge with ``c > 2`` faces, keep the pair that agrees best: among the
    pairs that run the edge in opposite directions (consistent winding, if any),
    the one whose half-planes about the edge are closest to opposite (the
    smoothest continuation); drop the rest.
    """
    bad = np.flatnonzero(E.counts > 2)
    drop = []
    Fr = F.ravel()
    for c in np.unique(E.counts[bad]):
        sel = bad[E.counts[bad] == c]
        H = E.order[E.starts[sel][:, None] + np.arange(c)]  # (g, c) half-edges
        faces = H // 3
        opposite = Fr[3 * faces + (H % 3 + 2) % 3]
        lo, hi = E.edges[sel, 0], E.edges[sel, 1]
        d = V[hi] - V[lo]
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        w = V[opposite] - V[lo][:, None, :]
        u = w - np.einsum("gcd,gd->gc", w, d)[:, :, None] * d[:, None, :]
        u /= np.maximum(np.linalg.norm(u, axis=2, keepdims=True), 1e-300)
        dots = np.einsum("gid,gjd->gij", u, u)
        start = Fr[H]  # a pair agrees in winding when it runs the edge both ways
        dots += 2.0 * (start[:, :, None] == start[:, None, :])
        dots[:, np.arange(c), np.arange(c)] = np.inf
        best = np.argmin(dots.reshape(len(sel), -1), axis=1)
        keep = np.zeros((len(sel), c), dtype=bool)
        keep[np.arange(len(sel)), best // c] = True
        keep[np.arange(len(sel)), best % c] = True
        drop.append(faces[~keep])
    return np.unique(np.concatenate(drop)), len(bad)


def _fans(F: np.ndarray, E: _Edges, n: int):
    """Fans of faces around each vertex (needs every edge in at most two faces).

    Corners ``3 f + k`` of one vertex are joined when their faces share an edge
    at that vertex; each connected group of corners is a fan.

    Returns ``(n_fans (n,), fan_key (n_fan_total,) sorted, corner_fan (3m,))``
    where ``fan_key = vertex * n_groups + group`` and ``corner_fan`` indexes it.
    """
    Fr = F.ravel()
    s1, e1 = _half_edge_ends(F, E.h1)
    s2, e2 = _half_edge_ends(F, E.h2)
    opposite = Fr[s1] == Fr[e2]  # consistently wound pair
    a = np.concatenate([s1, e1])
    b = np.concatenate([np.where(opposite, e2, s2), np.where(opposite, s2, e2)])
    n_groups, group = _components(len(Fr), a, b)
    key = Fr * np.int64(n_groups) + group
    fan_key, corner_fan = np.unique(key, return_inverse=True)
    n_fans = np.bincount(fan_key // n_groups, minlength=n)
    return n_fans, fan_key // n_groups, corner_fan.ravel()


def _weld_pinches(F: np.ndarray, F_file: np.ndarray, n: int, n_fans, fan_vertex, corner_fan):
    """Pinched vertices that only the weld made, and a vertex for each of their fans.

    A pinched vertex qualifies when each of its fans is exactly one vertex of the
    file: the file held the fans apart, each on its own vertex (two sheets of a
    shell touching at a point), and only the weld joined them.  Where a fan is
    itself put together from several file vertices (a polygon soup, a seam
    through the point) the file does not say which fans belong together, and
    the pinch stays (it is reported, or split by ``repair=True``).

    Parameters
    ----------
    F : (m, 3) faces after welding; F_file : (m, 3) the same faces in the file's vertex numbering
    n : number of vertices after welding
    n_fans, fan_vertex, corner_fan : from :func:`_fans`

    Returns
    -------
    corner_vertex : array of int64, shape (3m,) or None
        Vertex of each corner (``n + j`` for the j-th new vertex), None when no
        pinched vertex qualifies.
    copied : array of int64, shape (k,)
        The welded vertex each new vertex comes from.
    file_vertex : array of int64, shape (k,)
        The file vertex of each new vertex.
    """
    none = np.empty(0, dtype=np.int64)
    # distinct (fan, file vertex) pairs at pinched vertices
    corners = np.flatnonzero((n_fans[fan_vertex] > 1)[corner_fan])
    if not len(corners):
        return None, none, none
    pairs = np.unique(np.stack([corner_fan[corners], F_file.ravel()[corners]], axis=1), axis=0)
    fan_files = np.bincount(pairs[:, 0], minlength=len(fan_vertex))  # file vertices per fan
    one = fan_files == 1
    # a file vertex in two fans is a pinch of the file itself: its welded vertex never qualifies
    pinched_in_file = np.zeros(n, dtype=bool)
    _, first, file_fans = np.unique(pairs[:, 1], return_index=True, return_counts=True)
    pinched_in_file[fan_vertex[pairs[first[file_fans > 1], 0]]] = True
    fans_of = np.bincount(fan_vertex[one], minlength=n)
    ok = (fans_of == n_fans) & (n_fans > 1) & ~pinched_in_file
    if not ok.any():
        return None, none, none
    fans = np.flatnonzero(ok[fan_vertex])  # fan_vertex is sorted: a vertex's fans are consecutive
    extra = fans[np.r_[False, fan_vertex[fans[1:]] == fan_vertex[fans[:-1]]]]
    new_id = fan_vertex.copy()
    new_id[extra] = n + np.arange(len(extra))
    corner_vertex = new_id[corner_fan]
    file_of_fan = np.zeros(len(fan_vertex), dtype=np.int64)
    file_of_fan[pairs[:, 0]] = pairs[:, 1]
    return corner_vertex, fan_vertex[extra], file_of_fan[extra]


def _split_pinched(V, F, vsrc, fan_vertex, corner_fan, step: float):
    """One vertex per fan: the first fan keeps the index, the others get new ones.

    Each new copy is moved by ``step`` (at most 1 % of its shortest edge) towards
    the mean of its fan's other vertices, so that welding the result again (when
    it is saved and re-loaded) does not pinch it back together.
    """
    first_of_vertex = np.r_[True, fan_vertex[1:] != fan_vertex[:-1]]
    extra = ~first_of_vertex
    new_id = fan_vertex.copy()
    new_id[extra] = len(V) + np.arange(extra.sum())
    corners = np.arange(F.size)
    Fr = F.ravel()
    k = len(fan_vertex)
    moved = V[fan_vertex[extra]]
    target = np.zeros((k, 3))
    shortest = np.full(k, np.inf)
    for off in (1, 2):  # the two other vertices of each corner's face
        other = V[Fr[3 * (corners // 3) + (corners % 3 + off) % 3]]
        for axis in range(3):
            target[:, axis] += np.bincount(corner_fan, weights=other[:, axis], minlength=k)
        np.minimum.at(shortest, corner_fan, np.linalg.norm(other - V[Fr], axis=1))
    direction = target[extra] / (2 * np.bincount(corner_fan, minlength=k)[extra, None]) - moved
    length = np.linalg.norm(direction, axis=1, keepdims=True)
    shift = np.minimum(step, 0.01 * shortest[extra])[:, None]
    moved = moved + np.where(length > 0, direction / np.maximum(length, 1e-300) * shift, 0.0)
    F = new_id[corner_fan].reshape(-1, 3)
    V = np.vstack([V, moved])
    vsrc = np.r_[vsrc, vsrc[fan_vertex[extra]]]
    return V, F, vsrc, int(extra.sum())


def _boundary_loops(F: np.ndarray, E: _Edges) -> list[np.ndarray]:
    """The boundary loops of a vertex-manifold, consistently oriented mesh.

    Each loop lists its vertices in the direction of the boundary half-edges
    (``loop[i] -> loop[i + 1]`` is a half-edge of an existing face).
    """
    h = E.order[E.starts[E.counts == 1]]
    s, e = _half_edge_ends(F, h)
    Fr = F.ravel()
    nxt = dict(zip(Fr[s].tolist(), Fr[e].tolist()))  # one outgoing boundary half-edge per vertex
    loops, seen = [], set()
    for v in Fr[s].tolist():
        if v in seen:
            continue
        loop = [v]
        seen.add(v)
        w = nxt[v]
        while w != v:
            loop.append(w)
            seen.add(w)
            w = nxt[w]
        loops.append(np.array(loop, dtype=np.int64))
    return loops


def _min_area_fill(V: np.ndarray, loop: np.ndarray, normal: np.ndarray, is_edge) -> np.ndarray | None:
    """The triangulation of a hole of least total area, wound like the faces around it.

    Dynamic programming over the loop's polygon (``W[i, j]`` = least area of
    the polygon ``loop[i..j]``, split at the ``m`` that minimises
    ``W[i, m] + W[m, j] + area(i, m, j)``); a triangle is not allowed when it
    is degenerate (height below ``FILL_HEIGHT`` of its longest edge), folded
    (its normal more than 60 degrees from ``normal``, the mean normal of the
    faces around the hole: ``FILL_MIN_COS``), or when one of its diagonals is
    already an edge of the mesh (that would put it in three faces).  Returns
    the faces (k - 2, 3) or None when no such triangulation exists.
    """
    k = len(loop)
    P = V[loop]
    i, j = np.triu_indices(k, 2)
    blocked = np.zeros((k, k), dtype=bool)
    blocked[i, j] = is_edge(loop[i], loop[j])
    blocked[0, k - 1] = False  # the loop's own closing edge
    W = np.full((k, k), np.inf)
    W[np.arange(k - 1), np.arange(1, k)] = 0.0
    split = np.zeros((k, k), dtype=np.int64)
    for span in range(2, k):
        ii = np.arange(k - span)[:, None]
        jj = ii + span
        ms = ii + np.arange(1, span)[None, :]
        a, b, c = P[ii], P[ms], P[jj]  # (n, 1, 3), (n, span - 1, 3), (n, 1, 3)
        cross = np.cross(b - c, a - c)  # the normal of the face (c, b, a) as it is wound
        twice = np.linalg.norm(cross, axis=2)
        longest = np.maximum(np.maximum(np.sum((b - a) ** 2, axis=2), np.sum((c - b) ** 2, axis=2)),
                             np.sum((c - a) ** 2, axis=2))
        ok = (twice > FILL_HEIGHT * longest) & (cross @ normal > FILL_MIN_COS * twice)
        area = np.where(ok, 0.5 * twice, np.inf)
        cost = W[ii, ms] + W[ms, jj] + area
        best = np.argmin(cost, axis=1)
        rows = np.arange(len(ii))
        W[ii[:, 0], jj[:, 0]] = np.where(blocked[ii[:, 0], jj[:, 0]], np.inf, cost[rows, best])
        split[ii[:, 0], jj[:, 0]] = ms[rows, best]
    if not np.isfinite(W[0, k - 1]):
        return None
    faces, todo = [], [(0, k - 1)]
    while todo:
        a, b = todo.pop()
        if b - a < 2:
            continue
        m = int(split[a, b])
        faces.append([loop[b], loop[m], loop[a]])  # reversed: loop[a] -> loop[a + 1] is taken
        todo += [(a, m), (m, b)]
    return np.array(faces, dtype=np.int64)


def _zip_slits(V: np.ndarray, F: np.ndarray, E: _Edges) -> tuple[np.ndarray, int]:
    """Close the slits of the boundary: where a boundary loop turns back on itself at a vertex
    ``v`` (its neighbours ``p`` and ``n`` closer than ``SLIT_GAP`` of the shorter edge ``v-p``,
    ``v-n``), ``n`` is merged into ``p`` so that the two copies of the edge become one interior
    edge; repeated from the new tip until the slit is closed.  A slit has no area: no
    triangulation fills it (:func:`_min_area_fill` refuses degenerate triangles), and a geodesic
    goes round it.  A merge that would put ``p`` and ``n`` in one face or join an existing edge
    is not made.  Returns the faces (same rows, the merged vertices renumbered; vertices left
    unused are dropped later) and how many vertex pairs were merged."""
    F = F.copy()
    merged = 0
    while True:
        loops = _boundary_loops(F, E)
        alias: dict[int, int] = {}
        for loop in loops:
            k = len(loop)
            if k < 3:
                continue
            P = V[loop]
            prev_, next_ = np.roll(np.arange(k), 1), np.roll(np.arange(k), -1)
            gap = np.linalg.norm(P[prev_] - P[next_], axis=1)
            arm = np.minimum(np.linalg.norm(P - P[prev_], axis=1), np.linalg.norm(P - P[next_], axis=1))
            for i in np.flatnonzero(gap < SLIT_GAP * arm):
                p, n = int(loop[prev_[i]]), int(loop[next_[i]])
                if p in alias or n in alias or p in alias.values() or n in alias.values():
                    continue
                alias[n] = p
                break  # one merge per loop and pass: the next tip is found on the new loop
        ok: dict[int, int] = {}
        for n, p in alias.items():
            faces_p = np.flatnonzero((F == p).any(axis=1))
            faces_n = np.flatnonzero((F == n).any(axis=1))
            around_p = set(F[faces_p].ravel().tolist()) - {p}
            around_n = set(F[faces_n].ravel().tolist()) - {n}
            # the tip v and the slit's far side are the only vertices both may see
            if n not in around_p and len(around_p & around_n) <= 2:
                ok[n] = p
        if not ok:
            return F, merged
        before = F.copy()
        for n, p in ok.items():
            F[F == n] = p
        E = _edge_topology(F, len(V))
        if (E.counts > 2).any():  # not a slit after all: leave this pass's loops open
            return before, merged
        merged += len(ok)


def _fill_holes(V: np.ndarray, F: np.ndarray, E: _Edges, bound: float) -> tuple[np.ndarray, str]:
    """Faces that fill every boundary loop with a perimeter below ``bound``, and a report line
    (with ``{bound}`` to be filled in by the caller; empty when there is no hole to fill)."""
    loops = _boundary_loops(F, E)
    if not loops:
        return np.empty((0, 3), dtype=np.int64), ""
    h = E.order[E.starts[E.counts == 1]]  # the face on each boundary half-edge, by its start vertex
    owner = np.zeros(len(V), dtype=np.int64)
    owner[F.ravel()[h]] = h // 3
    scaled = _face_geometry(V, F)[0]  # normals scaled by twice the area
    key = np.sort(E.edges[:, 0] * np.int64(len(V)) + E.edges[:, 1])

    def is_edge(a, b):
        q = np.minimum(a, b) * np.int64(len(V)) + np.maximum(a, b)
        at = np.minimum(np.searchsorted(key, q), len(key) - 1)
        return key[at] == q

    added, sizes, unfilled = [], [], 0
    for loop in loops:
        perimeter = float(np.linalg.norm(V[loop] - V[np.roll(loop, -1)], axis=1).sum())
        if perimeter >= bound:
            continue
        n = scaled[owner[loop]].sum(axis=0)
        n /= max(float(np.linalg.norm(n)), 1e-300)
        faces = _min_area_fill(V, loop, n, is_edge) if len(loop) <= MAX_HOLE_EDGES else None
        if faces is None:
            unfilled += 1
            continue
        added.append(faces)
        sizes.append((perimeter, len(loop)))
    if not sizes and not unfilled:
        return np.empty((0, 3), dtype=np.int64), ""
    kept = len(loops) - len(sizes) - unfilled
    line = f"filled {_count(len(sizes), 'hole', 'holes')} (perimeter below {{bound}})"
    if sizes:
        p, k = max(sizes)
        line += (f" with {sum(len(a) for a in added)} faces, the largest of perimeter {p:.3g} "
                 f"({k} edges); median perimeter {float(np.median([s[0] for s in sizes])):.3g}")
    if unfilled:
        line += (f"; left {unfilled} small one(s) open (every triangulation would fold over the faces "
                 "around, be degenerate or repeat an edge of the mesh)")
    line += f"; kept {_count(kept, 'larger opening', 'larger openings')}"
    return (np.vstack(added) if added else np.empty((0, 3), dtype=np.int64)), line


def _orientation_flips(F: np.ndarray, E: _Edges, labels: np.ndarray):
    """Which faces to flip so neighbours agree; None-safe for non-orientable parts.

    Builds the orientation double cover (face ``f`` kept = node ``f``, flipped =
    node ``f + m``; a consistently wound neighbour pair joins ``f-g`` and
    ``f+m - g+m``, an inconsistent one ``f - g+m`` and ``f+m - g``) and finds its
    connected components, i.e. a breadth-first search that propagates the
    orientation of a seed face.  The surface is orientable iff no face lies in
    the same component as its own flip.

    Returns ``(flip (m,) bool, bad (m,) bool)`` where ``bad`` marks faces of
    non-orientable components; ``flip`` is relative to the lowest face of each
    component.
    """
    m = len(F)
    Fr = F.ravel()
    s1, _ = _half_edge_ends(F, E.h1)
    _, e2 = _half_edge_ends(F, E.h2)
    f1, f2 = E.h1 // 3, E.h2 // 3
    same = Fr[s1] == Fr[e2]
    a = np.concatenate([f1, f1 + m])
    b = np.concatenate([np.where(same, f2, f2 + m), np.where(same, f2 + m, f2)])
    _, cover = _components(2 * m, a, b)
    bad = cover[:m] == cover[m:]
    _, root = np.unique(labels, return_index=True)  # lowest face of each component
    flip = cover[:m] != cover[root[labels]]
    return flip, bad


def _signed_volume(V: np.ndarray, F: np.ndarray) -> float:
    c = V.mean(axis=0)
    p0, p1, p2 = V[F[:, 0]] - c, V[F[:, 1]] - c, V[F[:, 2]] - c
    return float(np.einsum("ij,ij->i", p0, np.cross(p1, p2)).sum() / 6.0)


# --------------------------------------------------------------------------------------
# the pipeline


# --------------------------------------------------------------------------------------
# the pipeline: one function per step, each reading and updating a _Cleaning


@dataclass
class _Cleaning:
    """The mesh between two steps of :func:`clean_mesh`, and what the steps did so far.

    ``V`` (n, 3), ``F`` (m, 3) the current arrays; ``vsrc`` (n,) / ``fsrc`` (m,) each
    vertex's / face's index in the input (for messages); ``F_file`` (m_in, 3) the input's
    faces in the file's vertex numbering; ``E`` the current edge topology (kept up to date by
    the steps that change ``F``); ``notes`` the ``(step, line)`` pairs of the report.
    """

    V: np.ndarray
    F: np.ndarray
    source: str
    repair: bool
    n_in: int
    m_in: int
    vsrc: np.ndarray
    fsrc: np.ndarray
    diag: float = 0.0
    tol: float = 0.0
    F_file: np.ndarray | None = None
    E: _Edges | None = None
    notes: list[list[str]] = field(default_factory=list)
    unused: int = 0
    n_unwelded: int = 0  # vertices before welding
    n_welded: int = 0  # vertices after welding
    weld_note: int = -1  # index of the weld's note in ``notes``
    n_components: int = 1
    labels: np.ndarray | None = None
    n_flipped: int = 0

    def note(self, step: str, line: str) -> None:
        self.notes.append([step, line])

    def drop_faces(self, step: str, mask: np.ndarray, what: str) -> None:
        """Drop the faces ``mask`` (m,) marks, noted as ``what``; nothing left is an error."""
        if mask.any():
            self.note(step, f"{what}: dropped {int(mask.sum())} faces, first {_listed(self.fsrc[mask])}")
            self.F, self.fsrc = self.F[~mask], self.fsrc[~mask]
        if len(self.F) == 0:
            raise DegenerateMeshError(
                f"{self.source}: nothing is left after cleaning ({'; '.join(n[1] for n in self.notes)}); "
                "the file holds no usable surface"
            )

    def compact(self) -> int:
        """Drop the vertices no face uses; returns how many."""
        self.V, self.F, self.vsrc, k = _compact(self.V, self.F, self.vsrc)
        return k

    def topology(self) -> _Edges:
        self.E = _edge_topology(self.F, len(self.V))
        return self.E


@dataclass(frozen=True)
class _Limits:
    max_vertices: int
    max_faces: int
    weld_tolerance: float
    sliver_ratio: float
    hole_perimeter: float | None


def _step_unreferenced(c: _Cleaning, lim: _Limits) -> None:
    """Step 2: drop the vertices no face uses, then refuse non-finite (or absurdly large)
    coordinates among the others."""
    k = c.compact()
    if k:
        c.note("unreferenced", f"dropped {k} unreferenced vertices")
    _check_finite(c.V, c.vsrc, c.source)


def _step_weld(c: _Cleaning, lim: _Limits) -> None:
    """Step 3: weld vertices closer than ``weld_tolerance`` x the bounding-box diagonal (a
    pinch the weld makes is undone by :func:`_step_vertex_manifold`)."""
    c.diag = float(np.linalg.norm(np.ptp(c.V, axis=0)))
    c.tol = lim.weld_tolerance * c.diag
    c.n_unwelded = len(c.V)
    c.F_file = c.vsrc[c.F]  # the faces in the file's numbering (rows follow fsrc)
    c.V, c.F, c.vsrc = _weld(c.V, c.F, c.vsrc, c.tol)
    c.n_welded, c.weld_note = len(c.V), len(c.notes)
    if len(c.V) < c.n_unwelded:
        c.note("weld", f"welded {c.n_unwelded} -> {len(c.V)} vertices (closer than {c.tol:.3g})")


def _step_degenerate(c: _Cleaning, lim: _Limits) -> None:
    """Step 4: drop faces with a repeated vertex, of zero area, duplicated (any winding) and,
    with ``repair``, slivers; then the vertices left unused, and check the size limit."""
    repeated, flat = _degenerate(c.V, c.F)
    c.drop_faces("degenerate", repeated, "degenerate faces (a repeated vertex)")
    c.drop_faces("degenerate", flat[~repeated], "degenerate faces (zero area)")
    c.drop_faces("degenerate", _duplicates(c.F), "duplicate faces (same three vertices)")
    if c.repair:
        area = _areas(c.V, c.F)
        sliver = area < lim.sliver_ratio * np.median(area)
        c.drop_faces("slivers", sliver, f"slivers (area < {lim.sliver_ratio:g} x median)")
    c.unused += c.compact()
    if len(c.V) > lim.max_vertices:
        raise MeshTooLargeError(
            f"{c.source}: {len(c.V)} vertices after welding exceed max_vertices={lim.max_vertices}; "
            "decimate the mesh or raise the limit"
        )
    if len(c.F) > lim.max_faces:  # pragma: no cover - guarded above already
        raise MeshTooLargeError(f"{c.source}: {len(c.F)} faces exceed max_faces={lim.max_faces}")


def _step_edge_manifold(c: _Cleaning, lim: _Limits) -> None:
    """Step 5a: no edge in more than two faces; with ``repair`` keep the two faces that
    continue the surface most smoothly on each such edge."""
    E = c.topology()
    if not (E.counts > 2).any():
        return
    bad = np.flatnonzero(E.counts > 2)
    if not c.repair:
        pairs = c.vsrc[E.edges[bad[:N_LISTED]]].tolist()
        faces_on = np.unique(c.fsrc[E.order[E.starts[bad[0]] + np.arange(E.counts[bad[0]])] // 3])
        raise NonManifoldError(
            f"{c.source}: {len(bad)} edge(s) are shared by more than two faces (up to "
            f"{int(E.counts.max())}), first edges (vertex pairs) {pairs}, the first one in "
            "faces "
            f"{_listed(faces_on)}; a surface has at most two faces per edge (paper §II). "
            f"Fix the model, or {REPAIR_HINT} to keep the two faces that continue the "
            "surface best on each such edge and drop the others"
        )
    dropped, n_edges = _nonmanifold_drop(c.V, c.F, E)
    mask = np.zeros(len(c.F), dtype=bool)
    mask[dropped] = True
    what = f"resolved {n_edges} non-manifold edges (kept the two smoothest faces on each)"
    c.drop_faces("edge-manifold", mask, what)
    c.unused += c.compact()
    c.topology()


def _step_vertex_manifold(c: _Cleaning, lim: _Limits) -> None:
    """Step 5b: the faces around every vertex form one fan.  Fans the weld joined that the file
    held apart are kept apart (the weld's note says so); with ``repair`` a pinched vertex is
    split into one copy per fan, moved ``SPLIT_OFFSET`` of the diagonal into its fan."""
    assert c.E is not None and c.F_file is not None
    n_fans, fan_vertex, corner_fan = _fans(c.F, c.E, len(c.V))
    corner_vertex, copied, file_vertex = _weld_pinches(c.F, c.F_file[c.fsrc], len(c.V), n_fans, fan_vertex,
                                                       corner_fan)
    if corner_vertex is not None:  # the weld pinched fans the file held apart: keep them apart
        note = (f"kept {_count(len(copied), 'vertex', 'vertices')} apart that coincide with "
                f"{_listed(c.vsrc[copied])} (welding would pinch the surface: their faces form "
                f"separate fans), first {_listed(file_vertex)}")
        welded = c.n_welded + len(copied)
        if welded < c.n_unwelded:
            c.notes[c.weld_note] = ["weld", f"welded {c.n_unwelded} -> {welded} vertices (closer than "
                                            f"{c.tol:.3g}); {note}"]
        else:  # nothing welded in the end: nothing changed
            del c.notes[c.weld_note]
        c.V, c.F, c.vsrc = np.vstack([c.V, c.V[copied]]), corner_vertex.reshape(-1, 3), np.r_[c.vsrc, file_vertex]
        E = c.topology()
        n_fans, fan_vertex, corner_fan = _fans(c.F, E, len(c.V))
    pinched = np.flatnonzero(n_fans > 1)
    if not len(pinched):
        return
    if not c.repair:
        raise NonManifoldError(
            f"{c.source}: {_count(len(pinched), 'pinched vertex', 'pinched vertices')} (the "
            "faces around each form "
            f"{int(n_fans[pinched].sum())} separate fans instead of one), first vertices "
            f"{_listed(c.vsrc[pinched])} at {np.round(c.V[pinched[0]], 6).tolist()}; the surface "
            f"must be a manifold at every vertex (paper §II). {REPAIR_HINT} to split each "
            "pinched vertex into one copy per fan"
        )
    step = SPLIT_OFFSET * c.diag
    c.V, c.F, c.vsrc, extra = _split_pinched(c.V, c.F, c.vsrc, fan_vertex, corner_fan, step)
    c.note("vertex-manifold",
           f"split {_count(len(pinched), 'pinched vertex', 'pinched vertices')} into "
           f"{len(pinched) + extra} (one per fan; "
           f"copies moved by <= {step:.3g} into their fans), first {_listed(c.vsrc[pinched])}")
    c.topology()


def _step_components(c: _Cleaning, lim: _Limits) -> None:
    """Step 7 (counted here, refused after orienting): the connected components; with
    ``repair`` keep the largest by area when it holds at least ``MIN_KEPT_AREA`` of it."""
    assert c.E is not None
    c.n_components, c.labels = _components(len(c.F), c.E.h1 // 3, c.E.h2 // 3)
    if not (c.repair and c.n_components > 1):
        return
    area = np.bincount(c.labels, weights=_areas(c.V, c.F), minlength=c.n_components)
    keep = int(np.argmax(area))
    share = area[keep] / area.sum()
    if share < MIN_KEPT_AREA:
        sizes = np.sort(np.bincount(c.labels))[::-1]
        raise DisconnectedMeshError(
            f"{c.source}: {c.n_components} connected components and the largest holds only "
            f"{100 * share:.1f} % of the area (faces per component, largest first: "
            f"{_listed(sizes)}); this is a collection of pieces, not one surface with debris, "
            f"so repair=True does not pick one. Split the file into its parts"
        )
    mask = c.labels != keep
    c.note("components", f"kept the largest of {c.n_components} connected components "
                         f"({100 * share:.1f} % of the area)")
    c.drop_faces("components", mask, "other components")
    c.unused += c.compact()
    c.topology()
    c.labels = np.zeros(len(c.F), dtype=np.int64)


def _step_orient(c: _Cleaning, lim: _Limits) -> None:
    """Steps 6-7: flip faces to agree with their neighbours (refusing a non-orientable
    surface), refuse more than one component without ``repair``, and keep the winding most
    of the area had."""
    assert c.E is not None and c.labels is not None
    flip, bad = _orientation_flips(c.F, c.E, c.labels)
    if bad.any():
        where = np.flatnonzero(bad)
        also = (
            f" (the mesh has {c.n_components} components; {REPAIR_HINT} keeps only the largest)"
            if c.n_components > 1 and not c.repair
            else ""
        )
        raise NonOrientableError(
            f"{c.source}: the surface is not orientable (like a Moebius strip): no choice of "
            f"face windings makes all {len(where)} faces of the affected part agree, first "
            f"faces {_listed(c.fsrc[where])}{also}; MeshDMP needs a consistent normal field "
            "(paper §II). Use an orientable surface (cut the strip open)"
        )
    if c.n_components > 1 and not c.repair:
        sizes = np.sort(np.bincount(c.labels))[::-1]
        raise DisconnectedMeshError(
            f"{c.source}: {c.n_components} connected components (faces per component, largest "
            f"first: {_listed(sizes)}); geodesics need one connected surface. Split the file, "
            f"or {REPAIR_HINT} to keep the largest component"
        )
    area = _areas(c.V, c.F)
    if area[flip].sum() > area[~flip].sum():  # keep the winding most of the area had
        flip = ~flip
    if flip.any():
        c.F[flip] = c.F[flip][:, ::-1]
        c.note("orient", f"flipped {int(flip.sum())} faces to agree with their neighbours, first "
                         f"{_listed(c.fsrc[flip])}")
        c.topology()
    c.n_flipped = int(flip.sum())


def _step_fill_holes(c: _Cleaning, lim: _Limits) -> None:
    """With ``repair``: fill the boundary loops shorter than ``hole_perimeter`` (default
    ``HOLE_EDGES`` mean edges, at most ``HOLE_DIAGONAL`` of the diagonal) by their
    least-area triangulation (:func:`_fill_holes`)."""
    if not (c.repair and (lim.hole_perimeter is None or lim.hole_perimeter > 0)):
        return
    assert c.E is not None
    F, zipped = _zip_slits(c.V, c.F, c.E)
    if zipped:
        c.F = F
        c.note("fill-holes", f"zipped {_count(zipped, 'slit vertex', 'slit vertices')} (a boundary loop "
                             f"turning back on itself: neighbours closer than {SLIT_GAP:g} of their edges)")
        c.unused += c.compact()
        c.topology()
    mean_edge = float(np.linalg.norm(c.V[c.F] - c.V[np.roll(c.F, -1, axis=1)], axis=2).mean())
    bound = (min(HOLE_EDGES * mean_edge, HOLE_DIAGONAL * c.diag) if lim.hole_perimeter is None
             else float(lim.hole_perimeter))
    added, line = _fill_holes(c.V, c.F, c.E, bound)
    if len(added):
        c.F = np.vstack([c.F, added])
        c.topology()
    if line:
        how = (f"{HOLE_EDGES:g} mean edge lengths, at most {HOLE_DIAGONAL:g} of the diagonal"
               if lim.hole_perimeter is None else "hole_perimeter")
        c.note("fill-holes", line.replace("{bound}", f"{bound:.3g}: {how}"))


def _step_outward(c: _Cleaning, lim: _Limits) -> None:
    """Step 8: a closed mesh's normals point outward (signed volume > 0)."""
    assert c.E is not None
    if int((c.E.counts == 1).sum()) == 0 and _signed_volume(c.V, c.F) < 0:
        c.F = c.F[:, ::-1].copy()
        c.n_flipped = len(c.F) - c.n_flipped
        c.note("outward", "reversed all faces so that normals point outward (signed volume > 0)")
        c.topology()
    if c.unused:
        c.note("unreferenced", f"dropped {c.unused} vertices no longer used by any face")


#: the steps of :func:`clean_mesh`, in order (the names the report's ``steps`` uses; the
#: input checks come first, the diagnostics last)
CLEANING_STEPS = (
    ("unreferenced", _step_unreferenced),
    ("weld", _step_weld),
    ("degenerate", _step_degenerate),
    ("edge-manifold", _step_edge_manifold),
    ("vertex-manifold", _step_vertex_manifold),
    ("components", _step_components),
    ("orient", _step_orient),
    ("fill-holes", _step_fill_holes),
    ("outward", _step_outward),
)


def _check_input(vertices, faces, source: str, lim: _Limits) -> tuple[np.ndarray, np.ndarray]:
    """Step 1: shapes, dtypes and indices (:func:`_as_arrays`), the options, the raw size
    limits, at least one face."""
    V, F = _as_arrays(vertices, faces, source)
    hp = lim.hole_perimeter
    if hp is not None and not (np.isfinite(hp) and hp >= 0):
        raise ValueError(f"hole_perimeter must be a number >= 0 (mesh units), got {hp!r}")
    n_in, m_in = len(V), len(F)
    if m_in > lim.max_faces or n_in > max(lim.max_vertices, 3 * lim.max_faces):
        raise MeshTooLargeError(
            f"{source}: {n_in} vertices and {m_in} faces exceed the limit of {lim.max_faces} faces "
            f"({max(lim.max_vertices, 3 * lim.max_faces)} raw vertices); decimate the mesh (e.g. quadric "
            "edge collapse in MeshLab or Open3D) or raise max_faces/max_vertices"
        )
    if m_in == 0:
        raise DegenerateMeshError(f"{source}: the mesh has no faces; a triangle mesh is needed")
    return V, F


def _diagnose(c: _Cleaning) -> MeshReport:
    """Last: what the result is (boundary loops, creases, sizes) and what the steps did."""
    assert c.E is not None
    E = c.E
    rim = E.edges[E.counts == 1]
    n_loops = 0
    if len(rim):
        on_rim = np.unique(rim)
        idx = np.searchsorted(on_rim, rim)
        n_loops, _ = _components(len(on_rim), idx[:, 0], idx[:, 1])
    normals = _face_geometry(c.V, c.F)[0]
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    f1, f2 = E.h1 // 3, E.h2 // 3
    crease = np.einsum("ij,ij->i", normals[f1], normals[f2]) <= 0
    creases = np.stack([f1[crease], f2[crease]], axis=1).astype(np.int64)
    creases.setflags(write=False)
    return MeshReport(
        repairs=tuple(line for _, line in c.notes),
        n_boundary_loops=int(n_loops),
        n_components=int(c.n_components),
        creases=creases,
        source=c.source,
        n_vertices_in=c.n_in,
        n_faces_in=c.m_in,
        n_vertices=len(c.V),
        n_faces=len(c.F),
        n_boundary_edges=int((E.counts == 1).sum()),
        n_flipped=c.n_flipped,
        euler_characteristic=int(len(c.V) - len(E.edges) + len(c.F)),
        bbox_diagonal=c.diag,
        weld_tolerance=c.tol,
        steps=tuple((step, line) for step, line in c.notes),
    )


def clean_mesh(
    vertices,
    faces,
    *,
    repair: bool = False,
    max_vertices: int = 2_000_000,
    max_faces: int = 4_000_000,
    source: str = "<arrays>",
    weld_tolerance: float = WELD_TOLERANCE,
    sliver_ratio: float = SLIVER_RATIO,
    hole_perimeter: float | None = None,
) -> tuple[np.ndarray, np.ndarray, MeshReport]:
    """Clean, check and orient a triangle mesh (see the module docstring).

    Parameters
    ----------
    vertices : array_like, shape (n, 3)
        Vertex positions (mesh units, usually metres).
    faces : array_like of int, shape (m, 3)
        Vertex indices of each triangle (0-based).
    repair : bool
        Also remove slivers, resolve non-manifold edges, split pinched vertices
        and keep the largest connected component.
    max_vertices, max_faces : int
        Size limits of the result. The raw input may hold up to
        ``max(max_vertices, 3 * max_faces)`` vertices (an STL soup has three
        per face) and ``max_faces`` faces.
    source : str
        Name used in messages (a file name).
    weld_tolerance : float
        Welding distance as a fraction of the bounding-box diagonal.
    sliver_ratio : float
        With ``repair=True``: faces with area below ``sliver_ratio`` times the
        median face area are removed.
    hole_perimeter : float, optional
        With ``repair=True``: holes (boundary loops) with a perimeter below this
        (mesh units) are filled; default ``HOLE_EDGES`` (16) mean edge lengths,
        but at most ``HOLE_DIAGONAL`` (0.1) of the bounding-box diagonal. ``0``
        fills none.

    Returns
    -------
    vertices : array of float64, shape (n', 3)
    faces : array of int64, shape (m', 3)
        Consistently oriented; outward for a closed mesh (signed volume > 0).
    report : MeshReport

    Raises
    ------
    DegenerateMeshError
        Bad shapes, indices out of range, non-finite coordinates, nothing left.
    NonManifoldError
        An edge in more than two faces, or a pinched vertex (``repair=False``).
    NonOrientableError
        No consistent orientation exists (Moebius strip), with or without repair.
    DisconnectedMeshError
        More than one connected component (``repair=False``).
    MeshTooLargeError
        Over ``max_vertices`` / ``max_faces``.
    """
    lim = _Limits(max_vertices, max_faces, weld_tolerance, sliver_ratio, hole_perimeter)
    V, F = _check_input(vertices, faces, source, lim)
    c = _Cleaning(V, F, source, repair, len(V), len(F), np.arange(len(V)), np.arange(len(F)))
    for _, step in CLEANING_STEPS:
        step(c, lim)
    report = _diagnose(c)
    return np.ascontiguousarray(c.V, dtype=np.float64), np.ascontiguousarray(c.F, dtype=np.int64), report
