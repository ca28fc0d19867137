"""Mesh cleaning and validation (paper §II): hand-built cases with known answers, real meshes."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import trimesh

from meshdmp._validate import MIN_KEPT_AREA, MeshReport, _areas, _weld, clean_mesh
from meshdmp.errors import (
    DegenerateMeshError,
    DisconnectedMeshError,
    InvalidMeshError,
    MeshTooLargeError,
    NonManifoldError,
    NonOrientableError,
)

# --------------------------------------------------------------------------------------
# builders and checks


def tetrahedron(scale: float = 1.0, offset=(0.0, 0.0, 0.0)):
    V = scale * np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float) + offset
    F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])  # outward
    return V, F


def icosphere(subdivisions: int = 2):
    s = trimesh.creation.icosphere(subdivisions=subdivisions)
    return np.array(s.vertices), np.array(s.faces)


def band(n: int = 24, twist: bool = False, R: float = 2.0, w: float = 0.4):
    """A band of ``2n`` triangles around a circle: a Moebius strip if ``twist``, else a cylinder."""
    theta = 2 * np.pi * np.arange(n) / n
    half = theta / 2 if twist else np.zeros(n)

    def point(s):
        r = R + s * np.cos(half)
        return np.stack([r * np.cos(theta), r * np.sin(theta), s * np.sin(half)], axis=1)

    V = np.vstack([point(+w), point(-w)])  # a_k = k, b_k = n + k
    a, b = np.arange(n), n + np.arange(n)
    a1, b1 = np.roll(a, -1), np.roll(b, -1)
    if twist:  # after a half turn, a_n is b_0 and b_n is a_0
        a1[-1], b1[-1] = b[0], a[0]
    F = np.vstack([np.stack([a, b, a1], 1), np.stack([b, b1, a1], 1)])
    return V, F


def assert_consistent(F: np.ndarray) -> None:
    """Every edge with two faces is traversed once in each direction."""
    he = F[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    assert len(np.unique(he, axis=0)) == len(he), "a directed edge twice: inconsistent winding"


def signed_volume(V, F) -> float:
    return float(np.einsum("ij,ij->i", V[F[:, 0]], np.cross(V[F[:, 1]], V[F[:, 2]])).sum() / 6)


# --------------------------------------------------------------------------------------
# always-on cleaning


def test_clean_tetrahedron_is_returned_unchanged_with_an_empty_report():
    V, F = tetrahedron()
    V2, F2, rep = clean_mesh(V, F)
    assert V2.dtype == np.float64 and F2.dtype == np.int64
    np.testing.assert_array_equal(V2, V)
    np.testing.assert_array_equal(F2, F)
    assert rep.repairs == ()
    assert rep.closed and rep.n_boundary_loops == 0 and rep.n_components == 1
    assert rep.euler_characteristic == 2
    # the corner tetrahedron's faces meet at 90 degrees (three edges) or sharper:
    # every one of its six edges is a crease in the sense of eq. (1) (normal dot <= 0)
    assert rep.n_creases == 6 and rep.creases.shape == (6, 2)
    assert clean_mesh(*icosphere(1))[2].n_creases == 0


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
    V2, F2, src = _weld(V, np.array([[0, 1, 2], [1, 2, 3]]), np.arange(4), tol=1.0)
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


def test_unreferenced_vertices_are_dropped_and_numbering_compacted():
    V, F = tetrahedron()
    V = np.vstack([[9, 9, 9], V, [np.nan, 0, 0]])  # an unused NaN vertex is harmless
    V2, F2, rep = clean_mesh(V, F + 1)
    np.testing.assert_array_equal(F2, F)
    assert rep.repairs[0] == "dropped 2 unreferenced vertices"


# --------------------------------------------------------------------------------------
# refusals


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


def test_moebius_strip_is_not_orientable_even_with_repair():
    V, F = band(24, twist=True)
    for repair in (False, True):
        with pytest.raises(NonOrientableError, match=r"not orientable .* 48 faces"):
            clean_mesh(V, F, repair=repair)
    _, _, rep = clean_mesh(*band(24, twist=False))  # the untwisted band is fine
    assert rep.n_boundary_loops == 2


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


def test_creases_are_reported_not_refused():
    # two faces meeting at 60 degrees about the x axis (a sharp fold): normals 120 degrees apart
    c, s = math.cos(math.pi / 3), math.sin(math.pi / 3)
    V = np.array([[0, 0, 0], [1, 0, 0], [0.5, 1, 0], [0.5, c, s]])
    F = np.array([[0, 1, 2], [1, 0, 3]])
    _, F2, rep = clean_mesh(V, F)
    np.testing.assert_array_equal(rep.creases, [[0, 1]])
    assert "eq. (1)" in rep.summary() and rep.to_dict()["n_creases"] == 1
    with pytest.raises(ValueError):
        rep.creases[0, 0] = 5  # read-only
    _, _, flat = clean_mesh(V[[0, 1, 2]] * [1, 1, 1], [[0, 1, 2]])
    assert flat.n_creases == 0


def test_report_is_json_able_and_readable():
    V, F = icosphere(1)
    soup = V[F].reshape(-1, 3)
    _, _, rep = clean_mesh(soup, np.arange(len(soup)).reshape(-1, 3), source="ball.stl")
    assert isinstance(rep, MeshReport)
    d = json.loads(json.dumps(rep.to_dict()))
    assert d["source"] == "ball.stl" and d["n_faces"] == len(F) and d["closed"] is True
    assert d["repairs"] == list(rep.repairs) and d["creases_first"] == []
    text = rep.summary()
    assert text.startswith(f"ball.stl: {len(soup)} -> {len(V)} vertices") and "welded" in text


def test_error_messages_name_the_source():
    V, F = band(8, twist=True)
    with pytest.raises(NonOrientableError, match="^strip.obj: "):
        clean_mesh(V, F, source="strip.obj")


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


# --------------------------------------------------------------------------------------
# real meshes (../shared/meshes): every file gets the documented outcome

OK = None
#: file -> (outcome with repair=False, outcome with repair=True); None = loads
OUTCOMES = {
    "broken/gc_moebius.obj": (NonOrientableError, NonOrientableError),
    "broken/gc_triple_vierbein.obj": (NonManifoldError, OK),
    "broken/gc_hourglass_ico.obj": (NonManifoldError, OK),
    "broken/trimesh_soup.stl": (DisconnectedMeshError, DisconnectedMeshError),
    "broken/trimesh_wallhole.obj": (NonManifoldError, OK),
    "broken/trimesh_bunny.ply": (NonManifoldError, OK),
    "bench/noether_raw_mesh.ply": (NonManifoldError, OK),
    "bench/paper_torus.off": (OK, OK),
    "bench/c3d_stanford-bunny.obj": (OK, OK),
    "small/c3d_spot.obj": (OK, OK),
    "small/igl_bunny.off": (OK, OK),
    "small/noether_wavy_mesh_with_hole.ply": (OK, OK),
    "small/npm_bunny.obj": (OK, OK),
    "small/paper_bunny_simple.off": (OK, OK),
    "small/paper_torus_simple.off": (OK, OK),
    "small/trimesh_torus.STL": (OK, OK),
}
#: what the repaired/loaded result must look like: (vertices, faces, boundary loops)
RESULTS = {
    "small/trimesh_torus.STL": (4350, 8700, 0),
    "small/c3d_spot.obj": (2930, 5856, 0),
    "bench/paper_torus.off": (24003, 48006, 0),
    "bench/c3d_stanford-bunny.obj": (34834, 69451, 5),
}


@pytest.fixture(scope="module")
def raw_arrays(shared_meshes):
    cache = {}

    def read(name):
        if name not in cache:
            m = trimesh.load(shared_meshes / name, force="mesh", process=False, skip_materials=True)
            cache[name] = (np.array(m.vertices), np.array(m.faces))
        return cache[name]

    return read


@pytest.mark.shared_meshes
def test_outcome_table_covers_every_shared_mesh(shared_meshes):
    on_disk = {
        f"{d}/{p.name}" for d in ("small", "bench", "broken") for p in (shared_meshes / d).iterdir()
    }
    assert on_disk == set(OUTCOMES)


@pytest.mark.shared_meshes
@pytest.mark.parametrize("repair", [False, True], ids=["strict", "repair"])
@pytest.mark.parametrize("name", sorted(OUTCOMES))
def test_shared_mesh_gets_its_documented_outcome(raw_arrays, name, repair):
    V, F = raw_arrays(name)
    expected = OUTCOMES[name][repair]
    if expected is not OK:
        with pytest.raises(expected) as info:
            clean_mesh(V, F, repair=repair, source=name)
        msg = str(info.value)
        assert msg.startswith(f"{name}: ") and ("first" in msg or "largest" in msg)
        return
    V2, F2, rep = clean_mesh(V, F, repair=repair, source=name)
    assert_consistent(F2)
    assert len(np.unique(F2)) == len(V2)  # no unreferenced vertices
    assert rep.n_faces == len(F2)
    if not name.startswith("broken/"):
        assert len(F2) > 0.99 * len(F)  # real meshes lose (almost) nothing
    if rep.closed:
        assert signed_volume(V2, F2) > 0
    if name in RESULTS:
        assert (len(V2), len(F2), rep.n_boundary_loops) == RESULTS[name]
    if repair and OUTCOMES[name][0] is not OK:
        assert rep.repairs, "a repaired mesh must say what was repaired"
        # a repaired mesh is clean: saved and loaded again it needs no repair
        assert clean_mesh(V2, F2)[2].repairs == ()


@pytest.mark.shared_meshes
def test_scanned_car_panel_is_usable_after_documented_repairs(raw_arrays):
    V, F = raw_arrays("bench/noether_raw_mesh.ply")
    with pytest.raises(NonManifoldError, match=r"65 pinched vertices .* --repair"):
        clean_mesh(V, F)
    V2, F2, rep = clean_mesh(V, F, repair=True)
    text = " | ".join(rep.repairs)
    assert "slivers" in text and "split 64 pinched vertices" in text
    assert len(F2) - len(F) > 800  # ~1000 faces added by filling the small holes
    filled = [r for r in rep.repairs if r.startswith("filled")]
    assert len(filled) == 1
    n_filled = int(filled[0].split()[1])
    assert n_filled > 400 and "kept 3 larger openings" in filled[0]  # 436 loops before
    assert rep.n_boundary_loops < 30 and rep.n_creases == 0  # the fill folds nothing
    assert_consistent(F2)
    V0, F0, plain = clean_mesh(V, F, repair=True, hole_perimeter=0)  # the user's bound: fill none
    assert plain.n_boundary_loops == 436 and len(F0) == len(F) - 10
    assert not any(r.startswith("filled") for r in plain.repairs)


@pytest.mark.shared_meshes
@pytest.mark.parametrize("where", ["crest", "smooth"])
def test_filled_panel_keeps_the_ellipse_across_the_crest(shared_meshes, where):
    """``meshdmp paper``'s fender stand-in, fixed centres: across the crest the scan's small holes
    made the ellipse hit a hole 1,479 times and shrink to ratio 3.38; in the smooth area a slit the
    fill could not close (two copies of one edge 6e-8 apart, at the centre) made it a cusped
    0.0717/0.0406 loop.  With the holes filled and the slits zipped both keep ratio 4."""
    from meshdmp import load_mesh
    from meshdmp.experiment import (FENDER_CLEAN, FENDER_FIXED, cycles, fender_point, orbit_extents, plane_skill,
                                    start_at_distance)

    mesh = load_mesh(shared_meshes / "bench" / "noether_raw_mesh.ply", repair=True)
    assert any(r.startswith("zipped") for r in mesh.report.repairs)
    skill = plane_skill("ellipse", alpha=10.0)[0]
    g = fender_point(mesh, FENDER_FIXED if where == "crest" else FENDER_CLEAN)
    start = start_at_distance(mesh, g, 0.08, [1.0, 0.0, 0.0])
    traj = skill.rollout(mesh, start=start, centre=g, duration=15.0)
    assert int(traj.hit_boundary.sum()) == 0
    last = cycles(traj.positions, skill.period_, 0.001)[-1]
    along, across = orbit_extents(mesh, last, g, start.position - g.position)
    assert along / across == pytest.approx(4.0, rel=0.05)
    assert along == pytest.approx(0.08, rel=0.02)


# --------------------------------------------------------------------------------------
# the weld never makes a pinch the file did not have (issue 12)

#: a strip of seven unit squares around a missing centre square whose two ends, squares (1, 0)
#: and (0, 1), touch at the point (1, 1) only
STRIP = [(1, 0), (2, 0), (2, 1), (2, 2), (1, 2), (0, 2), (0, 1)]


def square_strip(squares=STRIP, apart=((1, 1), 0), soup: bool = False):
    """Unit squares (two triangles each) on an integer grid, sharing the vertices of common grid
    points, except that the squares listed from index ``apart[1]`` on get their own vertex at the
    grid point ``apart[0]``; ``soup``: every triangle its own three vertices.

    Returns V (n, 3), F (m, 3).
    """
    ids: dict = {}
    V, F = [], []

    def vertex(x, y, k):
        key = (x, y, k >= apart[1] if (x, y) == apart[0] else False)
        if soup or key not in ids:
            ids[key] = len(V)
            V.append((x, y, 0.0))
        return ids[key] if not soup else len(V) - 1

    for k, (i, j) in enumerate(squares):
        for tri in (((i, j), (i + 1, j), (i + 1, j + 1)), ((i, j), (i + 1, j + 1), (i, j + 1))):
            F.append([vertex(x, y, k) for x, y in tri])
    return np.array(V, float), np.array(F)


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


#: today's refusals of the broken meshes (strict), which the weld change must keep
BROKEN_MESSAGES = {
    "broken/gc_moebius.obj": "no choice of face windings makes all 448 faces of the affected part agree",
    "broken/gc_triple_vierbein.obj": "20 edge(s) are shared by more than two faces (up to 3), first edges "
                                     "(vertex pairs) [[0, 1], [1, 8], [8, 12], [12, 16], [16, 58]]",
    "broken/gc_hourglass_ico.obj": "1 pinched vertex (the faces around each form 2 separate fans instead of one), "
                                   "first vertices [22] at [0.0, 0.0, 0.0]",
    "broken/trimesh_soup.stl": "100 connected components (faces per component, largest first: [1, 1, 1, 1, 1, ...])",
    "broken/trimesh_wallhole.obj": "6 pinched vertices (the faces around each form 13 separate fans instead of "
                                   "one), first vertices [1, 10, 13, 22, 27, ...] at [0.0, 10.0, 0.0]",
    "broken/trimesh_bunny.ply": "125 edge(s) are shared by more than two faces (up to 5), first edges (vertex "
                                "pairs) [[2, 443], [66, 2705], [76, 884], [124, 5140], [128, 4918]]",
}


@pytest.mark.shared_meshes
@pytest.mark.parametrize("name", sorted(BROKEN_MESSAGES))
def test_broken_meshes_keep_their_messages(raw_arrays, name):
    V, F = raw_arrays(name)
    with pytest.raises(InvalidMeshError) as info:
        clean_mesh(V, F, source=name)
    assert BROKEN_MESSAGES[name] in str(info.value)


# --------------------------------------------------------------------------------------
# repair=True fills small holes and keeps real openings (issue 12)


def sphere_with_holes(subdivisions: int = 5):
    """An icosphere with a small hole (the faces around vertex 0: a ring of 5 edges, perimeter
    about 4.4 mean edges) and a large one (a polar cap: a real opening)."""
    V, F = icosphere(subdivisions)
    ring = (F == 0).any(axis=1)
    c = V[F].mean(axis=1)
    cap = c[:, 2] > 0.8
    assert not (ring & cap).any()
    return V, F[~(ring | cap)], V, F, ring, cap


def test_repair_fills_a_small_hole_and_keeps_a_large_one():
    V, F, _, F_full, ring, cap = sphere_with_holes()
    V2, F2, strict = clean_mesh(V, F)  # without repair: nothing is filled
    assert strict.n_boundary_loops == 2 and not any(r.startswith("filled") for r in strict.repairs)
    V2, F2, rep = clean_mesh(V, F, repair=True)
    assert rep.n_boundary_loops == 1 and rep.euler_characteristic == 1  # a disc: the cap's opening
    assert len(F2) == len(F) + int(ring.sum()) - 2  # a 5-edge ring gets 3 faces
    assert_consistent(F2)
    (line,) = [r for r in rep.repairs if r.startswith("filled")]
    assert "filled 1 hole" in line and "3 faces" in line and "(5 edges)" in line
    assert "kept 1 larger opening" in line
    new = F2[len(F):]
    assert not np.isin(new, [0]).any()  # the fill joins the ring's vertices: vertex 0 is gone
    # wound like the sphere (outward), and flat over the ring: its area is the ring's planar area
    n = np.cross(V2[new[:, 1]] - V2[new[:, 0]], V2[new[:, 2]] - V2[new[:, 0]])
    assert (np.einsum("ij,ij->i", n, V2[new].mean(axis=1)) > 0).all()
    assert rep.n_creases == 0
    # cleaning the result again changes nothing
    V3, F3, again = clean_mesh(V2, F2)
    assert again.repairs == () and again.n_boundary_loops == 1
    # a user's bound large enough also closes the cap: the sphere is closed again
    V4, F4, closed = clean_mesh(V, F, repair=True, hole_perimeter=10.0)
    assert closed.closed and closed.euler_characteristic == 2 and signed_volume(V4, F4) > 0
    assert_consistent(F4)
    # and 0 fills nothing
    assert clean_mesh(V, F, repair=True, hole_perimeter=0)[2].n_boundary_loops == 2
    with pytest.raises(ValueError, match="hole_perimeter"):
        clean_mesh(V, F, repair=True, hole_perimeter=-1.0)


def test_a_hole_in_a_plane_is_filled_flat_with_the_least_area():
    """Three adjacent faces removed from a flat grid (a loop of 5 edges): the fill covers exactly the
    removed area (any fold or overlap would add area)."""
    n = 60
    x, y = np.meshgrid(np.arange(n, dtype=float), np.arange(n, dtype=float), indexing="ij")
    V = np.column_stack([x.ravel(), y.ravel(), np.zeros(n * n)])
    idx = np.arange(n * n).reshape(n, n)
    F = np.array([f for i in range(n - 1) for j in range(n - 1)
                  for f in ([idx[i, j], idx[i + 1, j], idx[i + 1, j + 1]], [idx[i, j], idx[i + 1, j + 1], idx[i, j + 1]])])
    hole = [3 * 2 * (n - 1) + 2 * 3, 3 * 2 * (n - 1) + 2 * 3 + 1, 3 * 2 * (n - 1) + 2 * 4]  # three adjacent faces
    keep = np.setdiff1d(np.arange(len(F)), hole)
    removed = _areas(V, F[hole]).sum()
    V2, F2, rep = clean_mesh(V, F[keep], repair=True)
    assert len(F2) == len(F) and rep.n_boundary_loops == 1
    assert _areas(V2, F2[len(keep):]).sum() == pytest.approx(removed, rel=1e-12)
    assert np.abs(V2[F2[len(keep):], 2]).max() == 0.0
    assert_consistent(F2)


@pytest.mark.parametrize("n_copied", [1, 3])
def test_a_slit_is_zipped_by_the_repair(n_copied):
    """``n_copied`` vertices of a straight chain of interior grid edges exist twice, 1e-7 apart (far
    more than the weld's 1e-9 of the diagonal; the scanned panel has such slits): a boundary loop
    of ``2 (n_copied + 1)`` edges and no area, which no triangulation fills.  The repair zips it
    (each copy merged back) and the grid is whole again; without repair the slit stays a loop."""
    n = 12
    x, y = np.meshgrid(np.arange(n, dtype=float), np.arange(n, dtype=float), indexing="ij")
    V = np.column_stack([x.ravel(), y.ravel(), np.zeros(n * n)])
    idx = np.arange(n * n).reshape(n, n)
    F = np.array([f for i in range(n - 1) for j in range(n - 1)
                  for f in ([idx[i, j], idx[i + 1, j], idx[i + 1, j + 1]], [idx[i, j], idx[i + 1, j + 1], idx[i, j + 1]])])
    # the faces left of x = 5 use copies of the chain's inner vertices (5, 5..4 + n_copied); the
    # chain's ends (5, 4) and (5, 5 + n_copied) stay shared: a slit, not a cut
    chain = [int(idx[5, j]) for j in range(5, 5 + n_copied)]
    copies = {v: len(V) + k for k, v in enumerate(chain)}
    V = np.vstack([V, V[chain] + [0.0, 1e-7, 0.0]])
    left = V[F][:, :, 0].mean(axis=1) < 5.0
    F = np.where(left[:, None] & np.isin(F, chain), np.vectorize(lambda v: copies.get(v, v))(F), F)
    _, _, strict = clean_mesh(V, F)
    assert strict.n_boundary_loops == 2  # the outline and the slit
    V2, F2, rep = clean_mesh(V, F, repair=True)
    assert rep.n_boundary_loops == 1 and len(V2) == n * n and len(F2) == len(F)
    (line,) = [r for r in rep.repairs if r.startswith("zipped")]
    assert f"zipped {len(chain)} slit vert" in line
    assert not any(r.startswith("filled") for r in rep.repairs)  # nothing was left to fill
    assert_consistent(F2)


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


@pytest.mark.shared_meshes
def test_report_names_the_step_of_every_change(raw_arrays):
    """``MeshReport.steps`` pairs each repair line with its pipeline step, in pipeline order
    (the unused vertices are counted by the last step that drops faces and noted at the end)."""
    from meshdmp._validate import CLEANING_STEPS

    order = [name for name, _ in CLEANING_STEPS]
    V, F = raw_arrays("broken/trimesh_wallhole.obj")
    _, _, rep = clean_mesh(V, F, repair=True)
    assert [line for _, line in rep.steps] == list(rep.repairs)
    names = [step for step, _ in rep.steps]
    assert names == ["weld", "degenerate", "vertex-manifold", "components", "components", "unreferenced"]
    assert all(order.index(a) <= order.index(b) for a, b in zip(names[:-2], names[1:-1]))
    assert rep.to_dict()["steps"] == [list(s) for s in rep.steps]
    json.dumps(rep.to_dict())
    V, F = raw_arrays("small/trimesh_torus.STL")
    _, _, rep = clean_mesh(V, F)
    assert [s for s, _ in rep.steps] == ["weld"] and rep.steps[0][1].startswith("welded 26100 -> 4350 vertices")
