"""Welding (meshdmp._weld, the cleaning's step ``weld``): soups and seams are welded, the
tolerance is relative, and a pinch only the weld would make is kept apart."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from meshdmp._cleaning import clean_mesh
from meshdmp._weld import weld
from meshdmp.errors import DisconnectedMeshError, NonManifoldError

from cleaning_shapes import tetrahedron, icosphere, assert_consistent, square_strip


def test_soup_is_welded_back_to_the_shared_vertices():
    rng = np.random.default_rng(7)
    V, F = icosphere(2)
    soup = V[F].reshape(-1, 3) + rng.normal(scale=1e-12, size=(3 * len(F), 3))
    V2, F2, rep = clean_mesh(soup, np.arange(3 * len(F)).reshape(-1, 3))
    assert len(V2) == len(V) and len(F2) == len(F)
    assert rep.closed and rep.euler_characteristic == 2
    assert f"welded {3 * len(F)} -> {len(V)} vertices" in rep.repairs[0]


def test_weld_joins_chains_across_grid_cells_and_keeps_far_vertices():
    V = np.array([[0, 0, 0], [0.99, 0, 0], [1.01, 0, 0], [5, 0, 0.0]])
    V2, F2, src = weld(V, np.array([[0, 1, 2], [1, 2, 3]]), np.arange(4), tol=1.0)
    np.testing.assert_array_equal(V2, [[0, 0, 0], [5, 0, 0]])
    np.testing.assert_array_equal(F2, [[0, 0, 0], [0, 0, 1]])
    np.testing.assert_array_equal(src, [0, 3])


def test_weld_tolerance_is_relative_to_the_bounding_box():
    V, F = tetrahedron(scale=1000.0)
    diag = np.linalg.norm(np.ptp(V, axis=0))
    near = np.vstack([V, V[3] + [0.5e-9 * diag, 0, 0]])  # within 1e-9 of the diagonal
    far = np.vstack([V, V[3] + [1e-6 * diag, 0, 0]])
    Fx = np.vstack([F[:3], [1, 2, 4]])  # the last face uses the copy of vertex 3
    V2, _, rep = clean_mesh(near, Fx)
    assert len(V2) == 4 and rep.closed
    V3, _, rep = clean_mesh(far, Fx)  # not welded: the surface stays open
    assert len(V3) == 5 and rep.n_boundary_edges == 4 and rep.n_boundary_loops == 1


def test_two_sheets_touching_at_a_point_with_their_own_vertices_are_not_welded():
    """A manifold file whose two ends touch at one point, each with its own vertex there (the
    car-shell case): the weld used to merge them into a pinched vertex and blame the file."""
    V, F = square_strip(apart=((1, 1), 6))  # the last square gets its own vertex at (1, 1)
    assert len(np.unique(V, axis=0)) == len(V) - 1  # two file vertices at one point
    V2, F2, rep = clean_mesh(V, F)
    assert rep.repairs == ()  # nothing changed: the file is a clean strip
    assert len(V2) == len(V) and len(F2) == len(F)
    assert rep.n_components == 1 and rep.n_boundary_loops == 1 and rep.euler_characteristic == 1
    assert_consistent(F2)
    # saved and loaded again: the same
    V3, F3, again = clean_mesh(V2, F2)
    np.testing.assert_array_equal(V3, V2) and np.testing.assert_array_equal(F3, F2)
    assert again.repairs == ()
    # the same strip with ONE vertex at (1, 1) is pinched in the file: refused as today
    V1, F1 = square_strip(apart=((1, 1), 99))
    with pytest.raises(NonManifoldError, match=r"1 pinched vertex \(the faces around each form 2 separate fans"):
        clean_mesh(V1, F1)


def test_kept_apart_beside_other_welding_is_reported():
    """A UV-seam-like duplicate elsewhere is still welded; the touching point is kept apart."""
    V, F = square_strip(apart=((1, 1), 6))
    seam = np.vstack([V, V[F[4, 0]]])  # a copy of the corner (2, 1) of square (2, 1) ...
    F = F.copy()
    F[5, np.flatnonzero(F[5] == F[4, 0])] = len(V)  # ... used by its second triangle (split at a seam)
    V2, F2, rep = clean_mesh(seam, F)
    assert len(V2) == len(V) and rep.n_components == 1 and rep.n_boundary_loops == 1
    (line,) = rep.repairs
    assert line.startswith(f"welded {len(V) + 1} -> {len(V)} vertices") and "kept 1 vertex apart" in line
    assert f"first [{len(V) - 1}]" in line  # the file vertex kept apart: the last square's own


def test_uv_seam_split_is_still_welded():
    """An OBJ-style seam: a grid whose middle column is duplicated for the faces on its right."""
    n = 6
    x, y = np.meshgrid(np.arange(n, dtype=float), np.arange(n, dtype=float), indexing="ij")
    V = np.column_stack([x.ravel(), y.ravel(), np.sin(x.ravel())])
    idx = np.arange(n * n).reshape(n, n)
    F = np.array([f for i in range(n - 1) for j in range(n - 1)
                  for f in ([idx[i, j], idx[i + 1, j], idx[i + 1, j + 1]], [idx[i, j], idx[i + 1, j + 1], idx[i, j + 1]])])
    mid = idx[n // 2]
    seam = np.vstack([V, V[mid]])  # the seam copies
    Fs = F.copy()
    right = (V[F, 0] > n // 2).any(axis=1)  # faces right of the seam use the copies
    for k, v in enumerate(mid):
        Fs[right] = np.where(Fs[right] == v, len(V) + k, Fs[right])
    V2, F2, rep = clean_mesh(seam, Fs)
    assert len(V2) == len(V) and len(F2) == len(F)
    assert rep.n_components == 1 and rep.n_boundary_loops == 1 and rep.euler_characteristic == 1
    assert rep.repairs[0].startswith(f"welded {len(seam)} -> {len(V)} vertices")


def test_separate_sheets_touching_at_a_point_are_refused_as_disconnected():
    """Two squares that only touch at a corner, each with its own vertex: the file holds two pieces,
    and the error says so (before: a pinched vertex the file did not have)."""
    V, F = square_strip([(0, 0), (1, 1)], apart=((1, 1), 1))
    with pytest.raises(DisconnectedMeshError, match="2 connected components"):
        clean_mesh(V, F)
    _, F2, rep = clean_mesh(V, F, repair=True)
    assert len(F2) == 2 and rep.n_components == 2  # both equal: the first is kept


def test_a_polygon_soup_touching_at_a_point_stays_pinched():
    """In a triangle soup the weld itself puts the fans together (here two triangles each), so
    nothing says which fans belong together: the pinch is reported as before (as for
    broken/trimesh_wallhole.obj)."""
    V, F = square_strip([(0, 0), (1, 1)], soup=True)  # both diagonals run through (1, 1)
    with pytest.raises(NonManifoldError, match="1 pinched vertex"):
        clean_mesh(V, F)


@pytest.mark.parametrize("ext", ["ply", "obj", "stl"])
def test_a_shell_file_touching_itself_loads_without_repair(tmp_path, ext):
    """The strip whose ends touch at a point, saved and loaded by ``load_mesh``, loads without repair:
    a PLY or OBJ file keeps the two vertices; an STL file is a triangle soup, welded, and at the
    touching point each fan is one triangle (one file vertex), so the two stay apart there too."""
    from meshdmp import load_mesh

    V, F = square_strip(apart=((1, 1), 6))
    path = tmp_path / f"strip.{ext}"
    trimesh.Trimesh(V, F, process=False).export(path)
    mesh = load_mesh(path)
    assert len(mesh.vertices) == len(V) and len(mesh.faces) == len(F)
    assert mesh.report.n_boundary_loops == 1 and mesh.report.euler_characteristic == 1
    if ext == "stl":
        (line,) = mesh.report.repairs
        assert line.startswith(f"welded {3 * len(F)} -> {len(V)} vertices") and "kept 1 vertex apart" in line
    else:
        assert mesh.report.repairs == ()
