"""The cleaning's report (meshdmp._mesh_report.MeshReport): empty for a clean mesh, creases
reported not refused, JSON-able and readable, messages that name their source."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from meshdmp._cleaning import MeshReport, clean_mesh
from meshdmp.errors import NonOrientableError

from cleaning_shapes import tetrahedron, icosphere, band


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
