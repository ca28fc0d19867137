"""The log map is the exact polyhedral shortest geodesic inside faces (issue 12; bounds issue 18).

Reference: Kirsanov's exact MMP (``tvb-gdist``) with the end points inserted as mesh vertices
(their faces split; a centre on an edge splits its two faces, a centre on a vertex is that
vertex), on the mesh cropped to a Euclidean ball around the centre that holds every path of the
length asked (a geodesic of length L stays in the ball of radius L: the cropped distances are
exact).  Centres inside faces, on edges and on vertices; query points inside faces, 1e-9..1e-4
(barycentric) from an edge or a vertex, and next to the centre, chosen by Euclidean distance (not
by anything the log map computes).  The direction at ``y`` is checked against the reference
distance field: ``d(y + h u) = d(y) - h`` along our direction ``u`` holds even on the cut locus.
The transport of ``log(y, g)`` to ``g`` is checked against the geodesic's own arrival tangent
``-log(g, y)``.

``python tests/unit/test_exact_log.py`` prints the table the README shows.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from meshdmp import Mesh, load_mesh, surfaces

#: (name, loader) of the meshes of the acceptance table; shared ones read ../shared/meshes
MESHES = (
    ("small/paper_bunny_simple", lambda root: load_mesh(root / "small" / "paper_bunny_simple.off")),
    ("small/igl_bunny", lambda root: load_mesh(root / "small" / "igl_bunny.off")),
    ("small/c3d_spot", lambda root: load_mesh(root / "small" / "c3d_spot.obj")),
    ("bench/c3d_stanford-bunny", lambda root: load_mesh(root / "bench" / "c3d_stanford-bunny.obj")),
    ("bench/noether_raw_mesh (repaired)", lambda root: load_mesh(root / "bench" / "noether_raw_mesh.ply", repair=True)),
    ("torus 48x24", lambda root: surfaces.torus(n_major=48, n_minor=24)),
    ("icosphere", lambda root: surfaces.sphere()),
)
#: centres per mesh: inside a face, inside a face, on an edge, on a vertex
CENTRES = ("face", "face", "edge", "vertex")
#: query points per centre and kind: inside a face (barycentric >= 0.05), 1e-9..1e-4
#: (barycentric) from an edge, the same from a vertex, and in faces next to the centre's
KINDS = {"interior": 36, "near edge": 4, "near vertex": 4, "near centre": 6}
#: the kinds whose reference is a second MMP run: a vertex inserted 1e-9 from an edge makes sliver
#: faces, which cost MMP up to 1e-10 of the distances to every other target
ALONE = ("near edge", "near vertex")
N_CENTRES, N_POINTS = len(CENTRES), sum(KINDS.values())
#: distances (Euclidean, centre to the query's face) drawn from this share of the diagonal
SHARE = (0.02, 0.15)
#: bounds, 4-8x the largest value ``python tests/unit/test_exact_log.py`` measures (the README's
#: table) over the 7 meshes: length (relative) for queries inside faces or next to the centre
#: (measured <= 2.3e-12) ...
LENGTH_BOUND = 1e-11
#: ... and 1e-9..1e-4 from an edge or a vertex (measured <= 5e-9: the reference then holds a
#: sliver face; which side the difference is on is not resolved)
LENGTH_BOUND_NEAR = 2e-8
#: direction at y (deg) through the reference field: measured <= 1.4e-3 inside faces and next to
#: the centre; <= 4.2e-2 by an edge or a vertex, where the reference's ~1e-9 length noise over the
#: probe step already gives ~1e-2 deg through the arccos
DIRECTION_BOUND_DEG = 5e-3
DIRECTION_BOUND_NEAR_DEG = 0.2
#: transport of log(y, g) to g against the arrival tangent -log(g, y) (deg; measured <= 1.2e-6,
#: one rounding of the arccos): for a centre on a vertex, against 0 or the vertex's angle defect
#: (the cone has no single tangent plane: transport and log unfold round it in opposite senses)
ARRIVAL_BOUND_DEG = 1e-5


def _insert(P2: np.ndarray, ids: list, tris: list, q: np.ndarray, qid: int) -> None:
    """Split the triangle of ``tris`` (2-D corners ``P2[ids.index(v)]``) holding ``q`` into three
    around it (counter-clockwise triangles stay counter-clockwise)."""
    pos = {v: k for k, v in enumerate(ids)}
    best, where = -np.inf, 0
    for k, (a, b, c) in enumerate(tris):  # the triangle where q's smallest barycentric is largest
        A, B, C = P2[pos[a]], P2[pos[b]], P2[pos[c]]
        l1, l2 = np.linalg.solve(np.column_stack([B - A, C - A]), q - A)
        m = min(1 - l1 - l2, l1, l2)
        if m > best:
            best, where = m, k
    a, b, c = tris.pop(where)
    tris += [(a, b, qid), (b, c, qid), (c, a, qid)]


def reference(mesh: Mesh, g, points, radius: float) -> np.ndarray:
    """Exact distances from ``g`` to each of ``points`` (surface points, none on a face of ``g``'s
    support), by MMP.

    Every point is inserted as a vertex (each face holding points split around them; ``g``
    splits its face in three, or the two faces of its edge in two each, or is its vertex), on the
    faces meeting the ball of ``radius`` around ``g``.
    """
    import gdist

    V, F = mesh.vertices, mesh.faces
    sub = np.flatnonzero(np.linalg.norm(mesh.face_centroids - g.position, axis=1) - mesh.face_circumradii < radius)
    corners = F[g.face][g.bary > 0]
    new_faces: list = []
    if len(corners) == 1:  # a vertex: the source is the vertex itself
        g_faces, gi = [], int(corners[0])
    else:
        gi = len(V)
        if len(corners) == 3:
            g_faces = [g.face]
        else:  # an edge: the two faces that have it
            g_faces = np.flatnonzero((F == corners[0]).any(axis=1) & (F == corners[1]).any(axis=1)).tolist()
        for f in g_faces:
            for k in range(3):
                a, b = F[f, k], F[f, (k + 1) % 3]
                if not (len(corners) == 2 and {int(a), int(b)} == set(corners.tolist())):
                    new_faces.append((a, b, gi))
    faces = sorted({p.face for p in points})
    assert not set(faces) & set(g_faces) and np.isin(faces, sub).all()
    verts = [V] + ([g.position[None]] if gi == len(V) else [])
    n = len(V) + int(gi == len(V))
    FX = mesh.face_frames
    index = np.empty(len(points), dtype=np.int64)
    for f in faces:
        mine = [i for i, p in enumerate(points) if p.face == f]
        e1, e2 = FX[f]
        pts = np.array([points[i].position for i in mine])
        P2 = np.array([[(p - V[F[f, 0]]) @ e1, (p - V[F[f, 0]]) @ e2] for p in np.vstack([V[F[f]], pts])])
        ids = list(F[f]) + list(n + np.arange(len(pts)))
        a, b, c = P2[:3]  # counter-clockwise in the face frame: the face's orientation
        assert (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]) > 0
        tris = [tuple(F[f])]
        for k in range(len(pts)):
            _insert(P2, ids, tris, P2[3 + k], n + k)
        new_faces += tris
        index[mine] = n + np.arange(len(pts))
        verts.append(pts)
        n += len(pts)
    keep = sub[~np.isin(sub, faces + g_faces)]
    allF = np.vstack([F[keep], np.array(new_faces)]).astype(np.int32)
    allV = np.vstack(verts)
    used, inv = np.unique(allF, return_inverse=True)
    return gdist.compute_gdist(
        np.ascontiguousarray(allV[used]), inv.reshape(-1, 3).astype(np.int32),
        source_indices=np.array([np.searchsorted(used, gi)], dtype=np.int32),
        target_indices=np.searchsorted(used, index).astype(np.int32),
    )


def _bary(rng, kind: str) -> np.ndarray:
    """Barycentric coordinates of a query point of ``kind``."""
    if kind in ("interior", "near centre"):
        b = np.clip(rng.dirichlet(np.ones(3)), 0.05, None)
    elif kind == "near edge":
        b = np.r_[10.0 ** rng.uniform(-9, -4), rng.uniform(0.2, 0.8)]
        b = np.r_[b, 1.0 - b.sum()]
    else:  # near a vertex
        b = 10.0 ** rng.uniform(-9, -4, 2)
        b = np.r_[b, 1.0 - b.sum()]
    return rng.permutation(b / b.sum())


def _centre(mesh: Mesh, rng, kind: str):
    f = int(rng.integers(len(mesh.faces)))
    if kind == "face":
        b = np.clip(rng.dirichlet(np.ones(3)), 0.05, None)
    elif kind == "edge":
        t = rng.uniform(0.2, 0.8)
        b = rng.permutation(np.array([t, 1.0 - t, 0.0]))
    else:
        b = rng.permutation(np.array([1.0, 0.0, 0.0]))
    return mesh.point(f, b / b.sum())


def _angle_defect(mesh: Mesh, g) -> float:
    """|2 pi - the angles of the faces around g| (deg) for a centre on a vertex, else 0."""
    if (g.bary > 0).sum() != 1:
        return 0.0
    v = int(mesh.faces[g.face][np.argmax(g.bary)])
    total = 0.0
    for f in np.flatnonzero((mesh.faces == v).any(axis=1)):
        k = int(np.flatnonzero(mesh.faces[f] == v)[0])
        a, b, c = mesh.vertices[mesh.faces[f][[k, (k + 1) % 3, (k + 2) % 3]]]
        x, y = b - a, c - a
        total += np.arctan2(np.linalg.norm(np.cross(x, y)), x @ y)
    return float(np.degrees(abs(2 * np.pi - total)))


def _on_boundary(mesh: Mesh, corners) -> bool:
    return bool(len(mesh.boundary_edges)) and bool(np.isin(corners, mesh.boundary_edges).any())


def _pairs(mesh: Mesh, rng):
    """(centre, points, kinds): centres of ``CENTRES``, points of ``KINDS``; the query faces are
    chosen by their Euclidean distance from the centre (a lower bound of the geodesic one), not by
    anything the log map computes."""
    lo, hi = SHARE[0] * mesh.diagonal, SHARE[1] * mesh.diagonal
    V, F = mesh.vertices, mesh.faces
    n_near = KINDS["near centre"]
    kinds = [k for k, m in KINDS.items() if k != "near centre" for _ in range(m)] + ["near centre"] * n_near
    out = []
    for kind in CENTRES:
        while True:
            g = _centre(mesh, rng, kind)
            corners = F[g.face][g.bary > 0]
            touching = np.flatnonzero(np.isin(F, corners).any(axis=1))  # faces at g's support
            D = np.linalg.norm(V[F] - g.position, axis=2)
            far = np.flatnonzero((D.min(axis=1) > lo) & (D.max(axis=1) < hi / 1.2))
            order = np.argsort(np.linalg.norm(mesh.face_centroids - g.position, axis=1))[:40]
            near = order[~np.isin(order, touching) & ~np.isin(order, far)]
            closer = far[D[far].max(axis=1) < hi / 2.4]
            if len(far) >= 2 * N_POINTS and len(closer) >= 2 * sum(KINDS[k] for k in ALONE) \
                    and len(near) >= n_near and not _on_boundary(mesh, corners):
                break
        # the queries by an edge or a vertex within half the distance (a smaller ball for their MMP run)
        n_alone = sum(KINDS[k] for k in ALONE)
        closer = far[D[far].max(axis=1) < hi / 2.4]
        pick = rng.choice(closer, n_alone, replace=False)
        rest = rng.choice(np.setdiff1d(far, pick), N_POINTS - n_near - n_alone, replace=False)
        faces = list(rest) + list(pick) + list(rng.choice(near, n_near, replace=False))
        out.append((g, [mesh.point(int(f), _bary(rng, k)) for f, k in zip(faces, kinds)], kinds))
    return out


def measure(mesh: Mesh, rng):
    """Errors of ``mesh.log`` / ``mesh.transport`` against the reference on random pairs.

    Returns a dict of arrays (one entry per pair): kind and centre (what was sampled), rel (length
    relative error), angle (deg, through the reference distance field along our direction:
    ``d(y + h u) = d(y) - h cos(angle)``, the probe ``y + h u`` inside ``y``'s face, ``h`` of
    either sign), arrival (deg, the transport of ``log(y, g)`` to ``g`` against the geodesic's
    arrival tangent ``-log(g, y)``), plane and norm (transport of a random vector: off the plane at
    ``g``, length change), share (distance / diagonal); and flagged (queries that raised).
    """
    from meshdmp.errors import GeodesicError

    cols: dict = {k: [] for k in ("kind", "centre", "rel", "angle", "arrival", "plane", "norm", "share", "defect")}
    flagged = 0
    for (g, ys, kinds), ckind in zip(_pairs(mesh, rng), CENTRES):
        logs, kept = [], []
        for y, k in zip(ys, kinds):
            try:
                logs.append(mesh.log(y, g))
                kept.append((y, k))
            except GeodesicError:
                flagged += 1
        L = np.array(logs)
        dist = np.linalg.norm(L, axis=1)
        u = L / dist[:, None]
        # the probe: Exp_y(h u), h = 0.05 of the face's size, towards g (a shortest path's piece is
        # shortest, also on the cut locus where two tie); across an edge into the next face where
        # y is by one (the walk unfolds it)
        steps = np.array([0.05 * np.sqrt(2 * mesh.face_areas[y.face]) for y, _ in kept])
        probes = [mesh.exp(y, h * uk) for (y, _), uk, h in zip(kept, u, steps)]
        # a walk that met the boundary or ends on the centre's faces is no probe: not counted (nan)
        g_support = set(np.flatnonzero(np.isin(mesh.faces, mesh.faces[g.face][g.bary > 0]).any(axis=1)).tolist())
        ok = np.array([not p.hit_boundary and abs(p.travelled - h) <= 1e-12 * h and p.face not in g_support
                       for p, h in zip(probes, steps)])
        # two MMP runs per centre, each on the ball its own queries need: the queries by an edge
        # or a vertex apart (the sliver faces they insert cost MMP up to 1e-10 of the distances
        # to every other target)
        d, d_probe = np.empty(len(kept)), np.full(len(kept), np.nan)
        for group in (False, True):
            idx = [i for i, (_, k) in enumerate(kept) if (k in ALONE) == group]
            pidx = [i for i in idx if ok[i]]
            radius = 1.05 * dist[idx].max() + 3 * mesh.max_edge_length
            r = reference(mesh, g, [kept[i][0] for i in idx] + [probes[i] for i in pidx], radius)
            d[idx], d_probe[pidx] = r[:len(idx)], r[len(idx):]
        cols["rel"].append(np.abs(dist - d) / d)
        cols["share"].append(d / mesh.diagonal)
        # d(y + h u) = d(y) - h cos(angle) + O(h^2 / d): exact along a shortest path even where two tie
        cols["angle"].append(np.degrees(np.arccos(np.clip((d - d_probe) / steps, -1, 1))))
        n_g = mesh.face_normals[g.face]
        seen: set = set()
        for (y, k), lk in zip(kept, L):
            w = mesh.to_tangent(y, rng.normal(size=3))
            t = mesh.transport(y, g, w)
            cols["plane"].append(abs(t @ n_g) / np.linalg.norm(w))
            cols["norm"].append(abs(np.linalg.norm(t) - np.linalg.norm(w)) / np.linalg.norm(w))
            # -log(g, y) builds a structure around y: one query of each kind per centre
            if k in seen:
                cols["arrival"].append(np.nan)
            else:
                seen.add(k)
                arrive, back = mesh.transport(y, g, lk), -mesh.log(g, y)
                c = arrive @ back / (np.linalg.norm(arrive) * np.linalg.norm(back))
                cols["arrival"].append(np.degrees(np.arccos(np.clip(c, -1, 1))))
            cols["kind"].append(k)
            cols["centre"].append(ckind)
            cols["defect"].append(_angle_defect(mesh, g))
    out = {k: (np.concatenate(v) if k in ("rel", "angle", "share") else np.array(v)) for k, v in cols.items()}
    out["flagged"] = flagged
    return out


def _load(name, root):
    return dict(MESHES)[name](root)


#: the meshes built in code (the others are files in ../shared/meshes)
BUILT_IN = ("torus 48x24", "icosphere")


@pytest.mark.parametrize("name", [
    m[0] if m[0] in BUILT_IN else pytest.param(m[0], marks=pytest.mark.shared_meshes)
    for m in MESHES])
def test_log_is_the_exact_shortest_geodesic_inside_faces(name, request):
    # the built-in surfaces run on a clone without ../shared; the files skip with the reason
    root = None if name in BUILT_IN else request.getfixturevalue("shared_meshes")
    mesh = _load(name, root)
    r = measure(mesh, np.random.default_rng(2235))
    n = len(r["rel"]) + r["flagged"]
    assert n == N_CENTRES * N_POINTS and r["flagged"] == 0
    far = r["kind"] == "interior"
    assert r["share"][far].min() >= SHARE[0]
    near = np.isin(r["kind"], ALONE)
    assert r["rel"][~near].max() <= LENGTH_BOUND, f"length error {r['rel'][~near].max():.2e}"
    assert r["rel"][near].max() <= LENGTH_BOUND_NEAR, f"length error by an edge/vertex {r['rel'][near].max():.2e}"
    checked = np.isfinite(r["angle"])
    assert (checked & ~near).sum() >= 0.95 * (~near).sum() and (checked & near).sum() >= 0.6 * near.sum()
    inside, by = r["angle"][checked & ~near], r["angle"][checked & near]
    assert inside.max() <= DIRECTION_BOUND_DEG, f"direction error {inside.max():.3g} deg"
    assert by.max() <= DIRECTION_BOUND_NEAR_DEG, f"direction error by an edge/vertex {by.max():.3g} deg"
    arrival = np.where(r["centre"] == "vertex", np.minimum(r["arrival"], np.abs(r["arrival"] - r["defect"])), r["arrival"])
    arrival = arrival[np.isfinite(arrival)]
    assert len(arrival) == N_CENTRES * len(KINDS)
    assert arrival.max() <= ARRIVAL_BOUND_DEG, f"transport vs arrival tangent {arrival.max():.3g} deg"
    assert r["plane"].max() <= 1e-14 and r["norm"].max() <= 1e-14  # measured 1.5e-16 / 1.6e-15


def table(root: Path) -> str:
    rows = ["| mesh | vertices | pairs | max length error (relative): inside faces / by an edge or vertex | "
            "max direction error: inside / by an edge or vertex (pairs checked) | transport vs arrival tangent: "
            "face and edge centres / vertex centre (its angle defect) | flagged | transport: off the plane / "
            "length change |", "|---|---|---|---|---|---|---|---|"]
    for name, _ in MESHES:
        mesh = _load(name, root)
        r = measure(mesh, np.random.default_rng(2235))
        near = np.isin(r["kind"], ALONE)
        ok = np.isfinite(r["angle"])
        at_v = r["centre"] == "vertex"
        rows.append(
            f"| {name} | {len(mesh.vertices)} | {len(r['rel'])} | {r['rel'][~near].max():.1e} / {r['rel'][near].max():.1e} | "
            f"{r['angle'][ok & ~near].max():.1e}° / {r['angle'][ok & near].max():.1e}° ({ok.sum()}) | "
            f"{np.nanmax(r['arrival'][~at_v]):.1e}° / {np.nanmax(r['arrival'][at_v]):.3g}° ({r['defect'][at_v].max():.3g}°) | "
            f"{r['flagged']} | {r['plane'].max():.0e} / {r['norm'].max():.0e} |"
        )
    rows.append(
        f"\nPer mesh {N_CENTRES} centres (two inside faces, one on an edge, one on a vertex) x {N_POINTS} points: "
        f"{KINDS['interior']} inside faces {SHARE[0]:.0%}-{SHARE[1]:.0%} of the diagonal away, {KINDS['near edge']} and "
        f"{KINDS['near vertex']} at 1e-9..1e-4 (barycentric) from an edge / a vertex, {KINDS['near centre']} in faces "
        "next to the centre's; reference: exact MMP (tvb-gdist) with the points inserted as vertices, on the mesh "
        "cropped to a ball around the centre (the queries by an edge or a vertex in a second run: their sliver faces "
        "cost MMP accuracy elsewhere); direction error through the reference distance field, "
        "d(Exp_y(h u)) = d(y) - h cos(error), h = 0.05 of the face's size (a probe walk that meets the boundary or "
        "the centre's faces is not counted); for one query of each kind per centre, "
        "the transported log(y, g) against the geodesic's arrival tangent -log(g, y): on a vertex centre it differs "
        "by 0 or the vertex's angle defect (the cone has no one tangent plane)."
    )
    return "\n".join(rows)


if __name__ == "__main__":  # pragma: no cover
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from conftest import SHARED_MESHES

    print(table(SHARED_MESHES))
