"""Manifoldness (meshdmp._manifold, the cleaning's steps ``degenerate``, ``edge-manifold``,
``vertex-manifold``): degenerate, duplicate and sliver faces dropped; edges in three faces and
pinched vertices refused, or repaired with ``repair=True``."""

from __future__ import annotations

import numpy as np
import pytest

from meshdmp._cleaning import clean_mesh
from meshdmp.errors import NonManifoldError

from cleaning_shapes import tetrahedron, band


def test_degenerate_faces_are_dropped():
    V, F = tetrahedron()
    V = np.vstack([V, [0.5, 0, 0]])  # midpoint of edge 0-1: collinear with 0 and 1
    Fx = np.vstack([F, [0, 0, 1], [0, 4, 1]])
    V2, F2, rep = clean_mesh(V, Fx)
    np.testing.assert_array_equal(F2, F)
    assert len(V2) == 4
    text = " | ".join(rep.repairs)
    assert "repeated vertex): dropped 1 faces, first [4]" in text
    assert "zero area): dropped 1 faces, first [5]" in text
    assert "1 vertices no longer used" in text


def test_duplicate_faces_are_dropped_whatever_their_winding():
    V, F = tetrahedron()
    Fx = np.vstack([F, F[0, ::-1], np.roll(F[2], 1)])
    _, F2, rep = clean_mesh(V, Fx)
    np.testing.assert_array_equal(F2, F)
    line = "duplicate faces (same three vertices): dropped 2 faces, first [4, 5]"
    assert line in rep.repairs


def test_three_faces_on_one_edge_are_refused_or_resolved_to_the_flattest_pair():
    # edge 0-1 on the x axis; faces towards +y, -y (a flat sheet) and +z (a fin)
    V = np.array([[0, 0, 0], [1, 0, 0], [0.5, 1, 0], [0.5, -1, 0], [0.5, 0, 1]], float)
    F = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])
    with pytest.raises(NonManifoldError) as info:
        clean_mesh(V, F)
    msg = str(info.value)
    assert "1 edge(s) are shared by more than two faces (up to 3)" in msg
    assert "[[0, 1]]" in msg and "faces [0, 1, 2]" in msg and "repair=True" in msg
    V2, F2, rep = clean_mesh(V, F, repair=True)
    assert len(F2) == 2 and np.all(V2[:, 2] == 0)  # the fin went
    assert "resolved 1 non-manifold edges" in rep.repairs[0] and "first [2]" in rep.repairs[0]


def test_non_manifold_resolution_prefers_consistently_wound_pairs():
    # the flattest pair (+y, -y) is wound the same way; the fin, leaning to -y, runs
    # the edge the other way: of the two consistent pairs, (+y, fin) is the flatter
    V = np.array([[0, 0, 0], [1, 0, 0], [0.5, 1, 0], [0.5, -1, 0], [0.5, -0.2, 1]], float)
    F = np.array([[0, 1, 2], [0, 1, 3], [1, 0, 4]])
    V2, F2, _ = clean_mesh(V, F, repair=True)
    np.testing.assert_array_equal(V2, V[[0, 1, 2, 4]])  # vertex 3 (-y) went with its face
    assert len(F2) == 2


def test_bow_tie_pinched_vertex_is_refused_or_split():
    V = np.array([[0, 0, 0], [1, 1, 0], [1, -1, 0], [-1, 1, 0], [-1, -1, 0.0]])
    F = np.array([[0, 2, 1], [0, 3, 4]])
    with pytest.raises(NonManifoldError) as info:
        clean_mesh(V, F)
    msg = str(info.value)
    assert "1 pinched vertex" in msg and "2 separate fans" in msg and "[0]" in msg
    assert "repair=True" in msg and "split" in msg
    V2, F2, rep = clean_mesh(V, F, repair=True)
    assert rep.n_components == 2 and len(F2) == 1  # split into two triangles, one kept
    assert rep.repairs[0].startswith("split 1 pinched vertex into 2")


def test_pinched_ring_splits_into_one_connected_strip():
    # an annulus strip whose two ends touch at one inner vertex
    V, F = band(12)
    n = 12
    F = F[~np.isin(np.arange(len(F)), [n - 1, 2 * n - 1])]  # open the band at the last segment
    F = np.where(F == 2 * n - 1, n, F)  # ...and pinch its two ends together at vertex n
    with pytest.raises(NonManifoldError, match="1 pinched vertex"):
        clean_mesh(V, F)
    V2, F2, rep = clean_mesh(V, F, repair=True)
    assert rep.n_components == 1 and len(F2) == len(F)
    assert len(V2) == len(np.unique(F)) + 1
    assert rep.n_boundary_loops == 1 and rep.euler_characteristic == 1  # a disc-like strip


def test_slivers_are_removed_only_with_repair():
    # a hexagonal fan whose first triangle is split by a point just inside its outer edge
    ang = np.arange(6) * np.pi / 3
    V = np.vstack([[0, 0, 0], np.stack([np.cos(ang), np.sin(ang), 0 * ang], 1)])
    q = 0.5 * (V[1] + V[2]) * (1 - 1e-7)
    V = np.vstack([V, q])
    F = [[0, 1, 7], [0, 7, 2], [1, 2, 7]] + [[0, k, k % 6 + 1] for k in range(2, 7)]
    _, F2, rep = clean_mesh(V, F)
    assert len(F2) == 8 and rep.repairs == ()
    _, F3, rep = clean_mesh(V, F, repair=True)
    assert len(F3) == 7
    assert rep.repairs[0].startswith("slivers (area < 1e-05 x median): dropped 1 faces, first [2]")
