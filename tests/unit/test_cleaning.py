"""The cleaning pipeline (meshdmp._cleaning.clean_mesh, paper §II) on hand-built cases with
known answers: input checks, unreferenced vertices, components, size limits, random soups."""

from __future__ import annotations

import numpy as np
import pytest

from meshdmp._cleaning import MIN_KEPT_AREA, clean_mesh
from meshdmp.errors import (
    DegenerateMeshError,
    DisconnectedMeshError,
    InvalidMeshError,
    MeshTooLargeError,
)

from cleaning_shapes import tetrahedron, assert_consistent


def test_unreferenced_vertices_are_dropped_and_numbering_compacted():
    V, F = tetrahedron()
    V = np.vstack([[9, 9, 9], V, [np.nan, 0, 0]])  # an unused NaN vertex is harmless
    V2, F2, rep = clean_mesh(V, F + 1)
    np.testing.assert_array_equal(F2, F)
    assert rep.repairs[0] == "dropped 2 unreferenced vertices"


def test_nan_vertex_is_refused_with_its_index():
    V, F = tetrahedron()
    V[2, 1] = np.nan
    with pytest.raises(DegenerateMeshError, match=r"non-finite .* at 1 vertex used by faces, first vertices \[2\]"):
        clean_mesh(V, F)
    V[2, 1] = 1e300
    with pytest.raises(DegenerateMeshError, match="huge"):
        clean_mesh(V, F)


@pytest.mark.parametrize(
    "bad, where",
    [
        ([[0, 1, 4]], "outside 0..3, first faces [4] (indices [4])"),
        ([[0, -1, 2]], "first faces [4] (indices [-1])"),
        # max in range, min negative, and the reverse: a min/max shortcut would miss one
        ([[3, 1, 2], [0, -2, 3]], "first faces [5]"),
    ],
)
def test_face_index_out_of_range_is_refused(bad, where):
    V, F = tetrahedron()
    with pytest.raises(DegenerateMeshError) as info:
        clean_mesh(V, np.vstack([F, bad]))
    assert where in str(info.value)


def test_bad_shapes_and_types_are_refused():
    V, F = tetrahedron()
    with pytest.raises(DegenerateMeshError, match=r"shape \(n, 3\)"):
        clean_mesh(V[:, :2], F)
    with pytest.raises(DegenerateMeshError, match="triangulate"):
        clean_mesh(V, np.array([[0, 1, 2, 3]]))
    with pytest.raises(DegenerateMeshError, match="triangulate"):
        clean_mesh(V, [[0, 1, 2], [0, 1, 2, 3]])
    with pytest.raises(DegenerateMeshError, match="integer vertex indices"):
        clean_mesh(V, F.astype(bool))
    with pytest.raises(DegenerateMeshError, match="non-integer"):
        clean_mesh(V, F + 0.5)
    np.testing.assert_array_equal(clean_mesh(V, F.astype(float))[1], F)  # integral floats are fine
    with pytest.raises(DegenerateMeshError, match="no faces"):
        clean_mesh(V, np.empty((0, 3), int))
    with pytest.raises(DegenerateMeshError, match="not an array of numbers"):
        clean_mesh([["a", "b", "c"]], F)


def test_nothing_left_is_refused():
    V = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0]], float)
    with pytest.raises(DegenerateMeshError, match="nothing is left"):
        clean_mesh(V, [[0, 1, 2], [0, 0, 1]])


def test_disconnected_mesh_is_refused_or_reduced_to_its_largest_component():
    Va, Fa = tetrahedron(1.0)
    Vb, Fb = tetrahedron(0.1, offset=(5, 0, 0))
    V, F = np.vstack([Vb, Va]), np.vstack([Fb, Fa + 4])
    with pytest.raises(DisconnectedMeshError, match=r"2 connected components .*\[4, 4\]"):
        clean_mesh(V, F)
    V2, F2, rep = clean_mesh(V, F, repair=True)
    np.testing.assert_allclose(V2, Va)
    assert rep.n_components == 2
    assert any("dropped 4 faces, first [0, 1, 2, 3]" in r for r in rep.repairs)


def test_repair_does_not_pick_one_piece_of_a_soup():
    rng = np.random.default_rng(3)
    tris = rng.random((10, 3, 3)) + 3 * np.arange(10)[:, None, None]
    with pytest.raises(DisconnectedMeshError, match="collection of pieces"):
        clean_mesh(tris.reshape(-1, 3), np.arange(30).reshape(-1, 3), repair=True)
    assert MIN_KEPT_AREA == 0.25


def test_size_limits():
    V, F = tetrahedron()
    with pytest.raises(MeshTooLargeError, match="decimate"):
        clean_mesh(V, F, max_faces=3)
    with pytest.raises(MeshTooLargeError, match="max_vertices=3"):
        clean_mesh(V, F, max_vertices=3, max_faces=10)


def test_random_index_soups_never_crash_and_cleaning_is_idempotent():
    """Random small face arrays: an InvalidMeshError or a clean mesh that stays clean."""
    rng = np.random.default_rng(2235)
    outcomes = set()
    for _ in range(150):
        n, m = rng.integers(3, 12), rng.integers(1, 25)
        grid = rng.random() < 0.3  # coincident and collinear vertices
        V = rng.integers(0, 3, size=(n, 3)).astype(float) if grid else rng.random((n, 3))
        F = rng.integers(0, n, size=(m, 3))
        V0, F0 = V.copy(), F.copy()
        for repair in (False, True):
            try:
                V2, F2, _ = clean_mesh(V, F, repair=repair)
            except InvalidMeshError as exc:
                outcomes.add(type(exc).__name__)
                continue
            outcomes.add("ok")
            assert_consistent(F2)
            V3, F3, again = clean_mesh(V2, F2)  # the result is accepted as it is
            assert again.repairs == ()
            np.testing.assert_array_equal(F3, F2)
            np.testing.assert_array_equal(V3, V2)
        np.testing.assert_array_equal(V, V0)  # the caller's arrays are not modified
        np.testing.assert_array_equal(F, F0)
    assert {"ok", "NonManifoldError", "DegenerateMeshError"} <= outcomes
