"""Cleaning and validation of triangle meshes (paper §II): the pipeline, :func:`clean_mesh`.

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

(``tests/unit/test_cleaning_shared_meshes.py`` checks this table against the files.)

Where each job lives: this module runs the steps (input checks, the :data:`CLEANING_STEPS`,
the final diagnosis); the work is done by :mod:`._weld` (welding and the pinches it would
make), :mod:`._manifold` (degenerate and duplicate faces, non-manifold edges, pinched
vertices), :mod:`._winding` (consistent orientation, signed volume), :mod:`._hole_filling`
(slit zip, least-area hole filling), on the arrays of :mod:`._mesh_topology`; the result is
described by :class:`~meshdmp._mesh_report.MeshReport` (:mod:`._mesh_report`).
"""


from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import (
    DegenerateMeshError,
    DisconnectedMeshError,
    MeshTooLargeError,
    NonManifoldError,
    NonOrientableError,
)
from ._hole_filling import HOLE_DIAGONAL, HOLE_EDGES, SLIT_GAP, fill_holes, zip_slits
from ._manifold import (
    SPLIT_OFFSET,
    degenerate_faces,
    duplicate_faces,
    nonmanifold_drop,
    split_pinched,
    vertex_fans,
)
from ._mesh_input import as_arrays, check_finite
from ._mesh_report import CREASE_NOTE, N_LISTED, MeshReport, counted, listed
from ._mesh_topology import (
    Edges,
    drop_unreferenced,
    edge_topology,
    face_areas,
    face_geometry,
    label_components,
)
from ._weld import WELD_TOLERANCE, weld, weld_pinches
from ._winding import orientation_flips, signed_volume

__all__ = ["CLEANING_STEPS", "CREASE_NOTE", "MIN_KEPT_AREA", "MeshReport", "clean_mesh"]

#: with ``repair=True``, faces with area below this fraction of the median are slivers
SLIVER_RATIO = 1e-5
#: with ``repair=True``, the largest component must hold at least this fraction of
#: the area: keeping it is meant to remove debris, not to pick one of many pieces
MIN_KEPT_AREA = 0.25

REPAIR_HINT = "pass repair=True (CLI: --repair)"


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
    E: Edges | None = None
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
            self.note(step, f"{what}: dropped {int(mask.sum())} faces, first {listed(self.fsrc[mask])}")
            self.F, self.fsrc = self.F[~mask], self.fsrc[~mask]
        if len(self.F) == 0:
            raise DegenerateMeshError(
                f"{self.source}: nothing is left after cleaning ({'; '.join(n[1] for n in self.notes)}); "
                "the file holds no usable surface"
            )

    def compact(self) -> int:
        """Drop the vertices no face uses; returns how many."""
        self.V, self.F, self.vsrc, k = drop_unreferenced(self.V, self.F, self.vsrc)
        return k

    def topology(self) -> Edges:
        self.E = edge_topology(self.F, len(self.V))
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
    check_finite(c.V, c.vsrc, c.source)


def _step_weld(c: _Cleaning, lim: _Limits) -> None:
    """Step 3: weld vertices closer than ``weld_tolerance`` x the bounding-box diagonal (a
    pinch the weld makes is undone by :func:`_step_vertex_manifold`)."""
    c.diag = float(np.linalg.norm(np.ptp(c.V, axis=0)))
    c.tol = lim.weld_tolerance * c.diag
    c.n_unwelded = len(c.V)
    c.F_file = c.vsrc[c.F]  # the faces in the file's numbering (rows follow fsrc)
    c.V, c.F, c.vsrc = weld(c.V, c.F, c.vsrc, c.tol)
    c.n_welded, c.weld_note = len(c.V), len(c.notes)
    if len(c.V) < c.n_unwelded:
        c.note("weld", f"welded {c.n_unwelded} -> {len(c.V)} vertices (closer than {c.tol:.3g})")


def _step_degenerate(c: _Cleaning, lim: _Limits) -> None:
    """Step 4: drop faces with a repeated vertex, of zero area, duplicated (any winding) and,
    with ``repair``, slivers; then the vertices left unused, and check the size limit."""
    repeated, flat = degenerate_faces(c.V, c.F)
    c.drop_faces("degenerate", repeated, "degenerate faces (a repeated vertex)")
    c.drop_faces("degenerate", flat[~repeated], "degenerate faces (zero area)")
    c.drop_faces("degenerate", duplicate_faces(c.F), "duplicate faces (same three vertices)")
    if c.repair:
        area = face_areas(c.V, c.F)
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
            f"{listed(faces_on)}; a surface has at most two faces per edge (paper §II). "
            f"Fix the model, or {REPAIR_HINT} to keep the two faces that continue the "
            "surface best on each such edge and drop the others"
        )
    dropped, n_edges = nonmanifold_drop(c.V, c.F, E)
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
    n_fans, fan_vertex, corner_fan = vertex_fans(c.F, c.E, len(c.V))
    corner_vertex, copied, file_vertex = weld_pinches(c.F, c.F_file[c.fsrc], len(c.V), n_fans, fan_vertex,
                                                       corner_fan)
    if corner_vertex is not None:  # the weld pinched fans the file held apart: keep them apart
        note = (f"kept {counted(len(copied), 'vertex', 'vertices')} apart that coincide with "
                f"{listed(c.vsrc[copied])} (welding would pinch the surface: their faces form "
                f"separate fans), first {listed(file_vertex)}")
        welded = c.n_welded + len(copied)
        if welded < c.n_unwelded:
            c.notes[c.weld_note] = ["weld", f"welded {c.n_unwelded} -> {welded} vertices (closer than "
                                            f"{c.tol:.3g}); {note}"]
        else:  # nothing welded in the end: nothing changed
            del c.notes[c.weld_note]
        c.V, c.F, c.vsrc = np.vstack([c.V, c.V[copied]]), corner_vertex.reshape(-1, 3), np.r_[c.vsrc, file_vertex]
        E = c.topology()
        n_fans, fan_vertex, corner_fan = vertex_fans(c.F, E, len(c.V))
    pinched = np.flatnonzero(n_fans > 1)
    if not len(pinched):
        return
    if not c.repair:
        raise NonManifoldError(
            f"{c.source}: {counted(len(pinched), 'pinched vertex', 'pinched vertices')} (the "
            "faces around each form "
            f"{int(n_fans[pinched].sum())} separate fans instead of one), first vertices "
            f"{listed(c.vsrc[pinched])} at {np.round(c.V[pinched[0]], 6).tolist()}; the surface "
            f"must be a manifold at every vertex (paper §II). {REPAIR_HINT} to split each "
            "pinched vertex into one copy per fan"
        )
    step = SPLIT_OFFSET * c.diag
    c.V, c.F, c.vsrc, extra = split_pinched(c.V, c.F, c.vsrc, fan_vertex, corner_fan, step)
    c.note("vertex-manifold",
           f"split {counted(len(pinched), 'pinched vertex', 'pinched vertices')} into "
           f"{len(pinched) + extra} (one per fan; "
           f"copies moved by <= {step:.3g} into their fans), first {listed(c.vsrc[pinched])}")
    c.topology()


def _step_components(c: _Cleaning, lim: _Limits) -> None:
    """Step 7 (counted here, refused after orienting): the connected components; with
    ``repair`` keep the largest by area when it holds at least ``MIN_KEPT_AREA`` of it."""
    assert c.E is not None
    c.n_components, c.labels = label_components(len(c.F), c.E.h1 // 3, c.E.h2 // 3)
    if not (c.repair and c.n_components > 1):
        return
    area = np.bincount(c.labels, weights=face_areas(c.V, c.F), minlength=c.n_components)
    keep = int(np.argmax(area))
    share = area[keep] / area.sum()
    if share < MIN_KEPT_AREA:
        sizes = np.sort(np.bincount(c.labels))[::-1]
        raise DisconnectedMeshError(
            f"{c.source}: {c.n_components} connected components and the largest holds only "
            f"{100 * share:.1f} % of the area (faces per component, largest first: "
            f"{listed(sizes)}); this is a collection of pieces, not one surface with debris, "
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
    flip, bad = orientation_flips(c.F, c.E, c.labels)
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
            f"faces {listed(c.fsrc[where])}{also}; MeshDMP needs a consistent normal field "
            "(paper §II). Use an orientable surface (cut the strip open)"
        )
    if c.n_components > 1 and not c.repair:
        sizes = np.sort(np.bincount(c.labels))[::-1]
        raise DisconnectedMeshError(
            f"{c.source}: {c.n_components} connected components (faces per component, largest "
            f"first: {listed(sizes)}); geodesics need one connected surface. Split the file, "
            f"or {REPAIR_HINT} to keep the largest component"
        )
    area = face_areas(c.V, c.F)
    if area[flip].sum() > area[~flip].sum():  # keep the winding most of the area had
        flip = ~flip
    if flip.any():
        c.F[flip] = c.F[flip][:, ::-1]
        c.note("orient", f"flipped {int(flip.sum())} faces to agree with their neighbours, first "
                         f"{listed(c.fsrc[flip])}")
        c.topology()
    c.n_flipped = int(flip.sum())


def _step_fill_holes(c: _Cleaning, lim: _Limits) -> None:
    """With ``repair``: fill the boundary loops shorter than ``hole_perimeter`` (default
    ``HOLE_EDGES`` mean edges, at most ``HOLE_DIAGONAL`` of the diagonal) by their
    least-area triangulation (:func:`fill_holes`)."""
    if not (c.repair and (lim.hole_perimeter is None or lim.hole_perimeter > 0)):
        return
    assert c.E is not None
    F, zipped = zip_slits(c.V, c.F, c.E)
    if zipped:
        c.F = F
        c.note("fill-holes", f"zipped {counted(zipped, 'slit vertex', 'slit vertices')} (a boundary loop "
                             f"turning back on itself: neighbours closer than {SLIT_GAP:g} of their edges)")
        c.unused += c.compact()
        c.topology()
    mean_edge = float(np.linalg.norm(c.V[c.F] - c.V[np.roll(c.F, -1, axis=1)], axis=2).mean())
    bound = (min(HOLE_EDGES * mean_edge, HOLE_DIAGONAL * c.diag) if lim.hole_perimeter is None
             else float(lim.hole_perimeter))
    added, line = fill_holes(c.V, c.F, c.E, bound)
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
    if int((c.E.counts == 1).sum()) == 0 and signed_volume(c.V, c.F) < 0:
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
    """Step 1: shapes, dtypes and indices (:func:`~meshdmp._mesh_input.as_arrays`), the
    options, the raw size limits, at least one face."""
    V, F = as_arrays(vertices, faces, source)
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
        n_loops, _ = label_components(len(on_rim), idx[:, 0], idx[:, 1])
    normals = face_geometry(c.V, c.F)[0]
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
