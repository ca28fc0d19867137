"""The log map is the exact polyhedral shortest geodesic inside faces (issue 12).

Reference: Kirsanov's exact MMP (``tvb-gdist``) with both end points inserted as mesh
vertices (their faces split), on the mesh cropped to a Euclidean ball around the
centre that holds every path of the length asked (a geodesic of length L stays in
the ball of radius L: the cropped distances are exact).  The direction at ``y`` is
checked against the reference distance field: central differences at ``y +- eps e``
(two in-plane axes) give its gradient where it is smooth, and ``d(y + eps u) =
d(y) - eps`` along our direction ``u`` holds even on the cut locus.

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
#: pairs per mesh: centres x points per centre
N_CENTRES = 4
N_POINTS = 50
#: distances drawn from this share of the bounding-box diagonal
SHARE = (0.02, 0.15)


def _split_face(P2: np.ndarray) -> np.ndarray:
    """Triangles (k, 3) over 2-D points whose first three are a triangle's corners and
    the rest inside it (Delaunay; the hull is the triangle)."""
    from scipy.spatial import Delaunay

    return Delaunay(P2).simplices


def reference(mesh: Mesh, g, ys, directions, radius: float):
    """Exact distances from ``g`` to each of ``ys`` and to points around them, by MMP.

    Every point is inserted as a vertex (``g``'s face split in three, each ``y``'s face
    re-triangulated around ``y``, ``y +- eps e1``, ``y +- eps e2`` and ``y + eps u``),
    on the faces meeting the ball of ``radius`` around ``g``.

    Returns
    -------
    d (k,), grad (k, 3) in the face plane, d_along (k,) at ``y + eps u``, eps (k,)
    """
    import gdist

    V, F = mesh.vertices, mesh.faces
    sub = np.flatnonzero(np.linalg.norm(mesh.face_centroids - g.position, axis=1) - mesh.face_circumradii < radius)
    faces_y = [y.face for y in ys]
    assert len(set(faces_y)) == len(faces_y) and g.face not in faces_y
    assert np.isin(faces_y, sub).all()
    verts = [V]
    n = len(V)
    gi = n
    verts.append(g.position[None])
    n += 1
    a, b, c = F[g.face]
    new_faces = [(a, b, gi), (b, c, gi), (c, a, gi)]
    probes, eps_all = [], []
    FX = mesh.face_frames
    for y, u in zip(ys, directions):
        f = y.face
        corners = V[F[f]]
        # eps: well inside the face
        e_in = 0.05 * min(np.linalg.norm(np.cross(corners[(j + 2) % 3] - corners[(j + 1) % 3], y.position - corners[(j + 1) % 3]))
                          / np.linalg.norm(corners[(j + 2) % 3] - corners[(j + 1) % 3]) for j in range(3))
        e1, e2 = FX[f]
        pts = np.array([y.position, y.position + e_in * e1, y.position - e_in * e1, y.position + e_in * e2,
                        y.position - e_in * e2, y.position + e_in * u])
        P2 = np.array([[(p - corners[0]) @ e1, (p - corners[0]) @ e2] for p in np.vstack([corners, pts])])
        ids = np.concatenate([F[f], n + np.arange(len(pts))])
        for t in _split_face(P2):  # counter-clockwise in the face frame: the face's orientation
            p0, p1, p2 = P2[t]
            if (p1[0] - p0[0]) * (p2[1] - p0[1]) - (p1[1] - p0[1]) * (p2[0] - p0[0]) < 0:
                t = t[[0, 2, 1]]
            new_faces.append(tuple(ids[t]))
        probes.append(n + np.arange(len(pts)))
        eps_all.append(e_in)
        verts.append(pts)
        n += len(pts)
    keep = sub[~np.isin(sub, faces_y + [g.face])]
    allF = np.vstack([F[keep], np.array(new_faces)]).astype(np.int32)
    allV = np.vstack(verts)
    used, inv = np.unique(allF, return_inverse=True)
    d = gdist.compute_gdist(
        np.ascontiguousarray(allV[used]), inv.reshape(-1, 3).astype(np.int32),
        source_indices=np.array([np.searchsorted(used, gi)], dtype=np.int32),
        target_indices=np.searchsorted(used, np.concatenate(probes)).astype(np.int32),
    ).reshape(len(ys), 6)
    eps = np.array(eps_all)
    e1, e2 = FX[faces_y, 0], FX[faces_y, 1]
    grad = ((d[:, 1] - d[:, 2]) / (2 * eps))[:, None] * e1 + ((d[:, 3] - d[:, 4]) / (2 * eps))[:, None] * e2
    return d[:, 0], grad, d[:, 5], eps


def _pairs(mesh: Mesh, rng, n_centres=N_CENTRES, n_points=N_POINTS):
    """Random (centre, points) with both inside faces, distances in SHARE of the diagonal."""
    lo, hi = SHARE[0] * mesh.diagonal, SHARE[1] * mesh.diagonal
    out = []
    while len(out) < n_centres:
        g = mesh.point(int(rng.integers(len(mesh.faces))), np.clip(rng.dirichlet(np.ones(3)), 0.05, None))
        g = mesh.point(g.face, g.bary / g.bary.sum())
        s = mesh.cache.get(g, 1.1 * hi)
        D = s.vertex_distance[mesh.faces]
        longest = np.linalg.norm(mesh.vertices[mesh.faces] - mesh.vertices[np.roll(mesh.faces, 1, axis=1)], axis=2).max(axis=1)
        ok = np.flatnonzero((D.min(axis=1) - longest > lo) & (D.max(axis=1) < hi) & s.covered)  # |d(y) - D(v)| <= |y - v|
        ok = ok[ok != g.face]
        if len(ok) < n_points:
            continue
        ys = []
        for f in rng.choice(ok, n_points, replace=False):
            b = np.clip(rng.dirichlet(np.ones(3)), 0.05, None)
            ys.append(mesh.point(int(f), b / b.sum()))
        out.append((g, ys))
    return out


def measure(mesh: Mesh, rng):
    """Errors of ``mesh.log`` / ``mesh.transport`` against the reference on random pairs.

    Returns a dict of arrays: rel (length relative error), angle (deg, through
    the reference distance field along our direction), plane and norm (transport errors),
    flagged (queries that raised), and the pairs' distances as a share of the diagonal;
    gradient_angle (deg) against the central-difference gradient, for information (it
    is off where the probes straddle a kink of the field).
    """
    from meshdmp.errors import GeodesicError

    rel, angle, gradient_angle, plane, norm, share = [], [], [], [], [], []
    flagged = 0
    for g, ys in _pairs(mesh, rng):
        logs, kept = [], []
        for y in ys:
            try:
                logs.append(mesh.log(y, g))
                kept.append(y)
            except GeodesicError:
                flagged += 1
        L = np.array(logs)
        dist = np.linalg.norm(L, axis=1)
        u = L / dist[:, None]
        d, grad, d_along, eps = reference(mesh, g, kept, u, 1.05 * dist.max() + 3 * mesh.max_edge_length)
        rel.append(np.abs(dist - d) / d)
        share.append(d / mesh.diagonal)
        # d(y + eps u) = d(y) - eps cos(angle to the true direction) + O(eps^2): exact along a
        # shortest path even where two tie; the central-difference gradient agrees where the
        # field is smooth (reported beside it)
        angle.append(np.degrees(np.arccos(np.clip((d - d_along) / eps, -1, 1))))
        gn = np.linalg.norm(grad, axis=1)
        gradient_angle.append(np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", u, -grad / gn[:, None]), -1, 1))))
        n_g = mesh.face_normals[g.face]
        for y in kept:
            w = mesh.to_tangent(y, rng.normal(size=3))
            t = mesh.transport(y, g, w)
            plane.append(abs(t @ n_g) / np.linalg.norm(w))
            norm.append(abs(np.linalg.norm(t) - np.linalg.norm(w)) / np.linalg.norm(w))
    cat = np.concatenate
    return dict(rel=cat(rel), angle=cat(angle), gradient_angle=cat(gradient_angle), plane=np.array(plane),
                norm=np.array(norm), flagged=flagged, share=cat(share))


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
    assert n >= N_CENTRES * N_POINTS
    assert r["flagged"] == 0
    assert r["share"].min() >= SHARE[0] and r["share"].max() <= SHARE[1]
    assert r["rel"].max() <= 1e-6, f"length error {r['rel'].max():.2e}"
    assert r["angle"].max() <= 0.05, f"direction error {r['angle'].max():.3g} deg"
    assert r["plane"].max() <= 1e-12 and r["norm"].max() <= 1e-12


def table(root: Path) -> str:
    rows = ["| mesh | vertices | pairs | max length error (relative) | max direction error | median angle to the central-difference gradient | "
            "flagged | transport: off the plane / length change |", "|---|---|---|---|---|---|---|---|"]
    for name, _ in MESHES:
        mesh = _load(name, root)
        r = measure(mesh, np.random.default_rng(2235))
        rows.append(
            f"| {name} | {len(mesh.vertices)} | {len(r['rel'])} | {r['rel'].max():.1e} | {r['angle'].max():.1e}° | {np.median(r['gradient_angle']):.1e}° | "
            f"{r['flagged']} | {r['plane'].max():.0e} / {r['norm'].max():.0e} |"
        )
    rows.append(
        f"\n{N_CENTRES} centres x {N_POINTS} points per mesh, both inside faces, distances {SHARE[0]:.0%}-{SHARE[1]:.0%} "
        "of the diagonal; reference: exact MMP (tvb-gdist) with both points inserted as vertices, on the mesh cropped "
        "to a ball around the centre; direction error through the reference distance field, "
        "d(y + eps u) = d(y) - eps cos(error); the gradient column is a cross-check (its maximum is large only where "
        "the probes at y +- eps straddle a kink of the field)."
    )
    return "\n".join(rows)


if __name__ == "__main__":  # pragma: no cover
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from conftest import SHARED_MESHES

    print(table(SHARED_MESHES))
