"""The cleaning on the real meshes (``../shared/meshes``): every file gets the outcome the table
in meshdmp/_cleaning.py documents, the broken ones keep their messages, the report names
the step of every change."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from meshdmp._cleaning import clean_mesh
from meshdmp.errors import (
    DisconnectedMeshError,
    InvalidMeshError,
    NonManifoldError,
    NonOrientableError,
)

from cleaning_shapes import assert_consistent, signed_volume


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


@pytest.mark.shared_meshes
def test_report_names_the_step_of_every_change(raw_arrays):
    """``MeshReport.steps`` pairs each repair line with its pipeline step, in pipeline order
    (the unused vertices are counted by the last step that drops faces and noted at the end)."""
    from meshdmp._cleaning import CLEANING_STEPS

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
