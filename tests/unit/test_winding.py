"""Face winding (meshdmp._winding, the cleaning's steps ``orient`` and ``outward``): neighbours
agree, a closed mesh faces outward, an open one keeps the winding most of its area had, a
Moebius strip is refused."""

from __future__ import annotations

import numpy as np
import pytest

from meshdmp._cleaning import clean_mesh
from meshdmp.errors import NonOrientableError

from cleaning_shapes import tetrahedron, icosphere, band, assert_consistent, signed_volume


def test_two_triangles_with_flipped_winding_are_oriented():
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    F = np.array([[0, 1, 2], [0, 3, 2]])  # second face runs edge 0-2 the same way
    V2, F2, rep = clean_mesh(V, F)
    assert_consistent(F2)
    assert rep.n_flipped == 1
    assert any("flipped 1 faces" in r for r in rep.repairs)
    # the first face keeps its winding (ties keep the seed face's orientation)
    n = np.cross(V2[F2[:, 1]] - V2[F2[:, 0]], V2[F2[:, 2]] - V2[F2[:, 0]])
    assert np.all(n[:, 2] > 0)
    assert rep.n_boundary_loops == 1 and rep.n_boundary_edges == 4


def test_open_mesh_keeps_the_winding_most_of_its_area_had():
    V, F = band(12)
    F = F.copy()
    F[:3] = F[:3, ::-1]  # a minority of faces wound the other way
    _, F2, rep = clean_mesh(V, F)
    assert_consistent(F2)
    assert rep.n_flipped == 3
    np.testing.assert_array_equal(F2[3:], F[3:])
    assert rep.n_boundary_loops == 2 and rep.euler_characteristic == 0


def test_closed_mesh_with_random_flips_is_oriented_outward():
    rng = np.random.default_rng(2235)
    V, F = icosphere(2)
    flip = rng.random(len(F)) < 0.6  # most faces inward: the majority must not win
    F_in = F.copy()
    F_in[flip] = F_in[flip][:, ::-1]
    V2, F2, rep = clean_mesh(V, F_in)
    assert_consistent(F2)
    assert signed_volume(V2, F2) > 0
    centroid_dir = V2[F2].mean(axis=1)
    normals = np.cross(V2[F2[:, 1]] - V2[F2[:, 0]], V2[F2[:, 2]] - V2[F2[:, 0]])
    assert np.all(np.einsum("ij,ij->i", normals, centroid_dir) > 0)
    assert rep.n_flipped == flip.sum()


def test_fully_inverted_closed_mesh_is_reversed():
    V, F = tetrahedron()
    _, F2, rep = clean_mesh(V, F[:, ::-1])
    np.testing.assert_array_equal(F2, F[:, ::-1][:, ::-1])
    assert rep.n_flipped == 4
    assert any("outward" in r for r in rep.repairs)


def test_moebius_strip_is_not_orientable_even_with_repair():
    V, F = band(24, twist=True)
    for repair in (False, True):
        with pytest.raises(NonOrientableError, match=r"not orientable .* 48 faces"):
            clean_mesh(V, F, repair=repair)
    _, _, rep = clean_mesh(*band(24, twist=False))  # the untwisted band is fine
    assert rep.n_boundary_loops == 2
