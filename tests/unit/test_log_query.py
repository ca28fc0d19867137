"""The warm log in one compiled call (meshdmp/_log_query.py) answers exactly what the
general path answers, and hands every other case to it (issue 20)."""

from __future__ import annotations

import numpy as np
import pytest

from meshdmp import GeodesicError, OffSurfaceError, surfaces


@pytest.fixture(scope="module")
def torus():
    return surfaces.torus(n_major=48, n_minor=24)


def _general(mesh, x, g):
    """The general path: project both, then the structure's kernel (no fast path)."""
    return mesh.log_and_transport(mesh.project(x), mesh.project(g))[0]


def _points(mesh, rng, k, lift=0.0):
    f = rng.integers(len(mesh.faces), size=k)
    b = rng.dirichlet(np.ones(3), size=k)
    P = np.einsum("kj,kjc->kc", b, mesh.vertices[mesh.faces[f]])
    return P + lift * mesh.face_normals[f]


def test_fast_log_equals_the_general_path_bit_for_bit(torus):
    rng = np.random.default_rng(2235)
    g = np.array(_points(torus, rng, 1)[0])
    torus.cache.clear()
    torus.cache.default_radius = 2.0 * torus.diagonal  # every face covered: no growth in this test
    try:
        X = _points(torus, rng, 300, lift=1e-3)  # off the surface a little: the projection matters
        torus.log(X[0], g)  # builds the structure, then the fast path serves the others
        fast = np.array([torus.log(x, g) for x in X])
        ref = np.array([_general(torus, x, g) for x in X])
        assert np.array_equal(fast, ref)
        assert np.array_equal(torus.log_many(X, g), ref)
        # SurfacePoints: the same through log_at_surface_point
        ys = [torus.project(x) for x in X]
        gs = torus.project(g)
        assert np.array_equal(np.array([torus.log(y, gs) for y in ys]), ref)
        # a query in the centre's own face is the chord, as in log_and_transport
        inside = torus.point(gs.face, [0.2, 0.5, 0.3])
        assert np.array_equal(torus.log(inside.position, g), gs.position - torus.project(inside.position).position)
    finally:
        torus.cache.default_radius = 0.1 * torus.diagonal
        torus.cache.clear()


def test_fast_path_counts_hits_and_follows_the_centre_by_value(torus):
    rng = np.random.default_rng(7)
    torus.cache.clear()
    g = np.array(_points(torus, rng, 1)[0])
    s = torus.cache.get(torus.project(g))
    near = [x for x in _points(torus, rng, 400) if torus.project(x).face != s.centre.face
            and s.covers(torus.project(x).face)][:20]
    before = torus.cache.stats().hits
    for x in near:
        torus.log(x, g)
    assert torus.cache.stats().hits - before == len(near)
    torus.log_many(np.array(near), g)
    assert torus.cache.stats().hits - before == 2 * len(near)
    # the same array object with new coordinates is a new centre (the memo keys on the values)
    g2 = g.copy()
    g[:] = near[0]
    assert np.array_equal(torus.log(near[1], g), _general(torus, near[1], near[0]))
    g[:] = g2
    assert np.array_equal(torus.log(near[1], g), _general(torus, near[1], g2))


def test_points_the_fast_path_does_not_answer_take_the_general_path():
    m = surfaces.plane(size=4.0, n=9, jitter=0.0)
    m.cache.default_radius = 0.3
    g = np.array([1.9, 1.9, 0.0])
    m.log([1.7, 1.8, 0.0], g)  # a small structure around g
    # beyond its coverage: the general path grows it (exact on the plane)
    assert np.isclose(np.linalg.norm(m.log([-1.9, -1.9, 0.0], g)), np.hypot(3.8, 3.8), rtol=1e-9)
    X = np.array([[-1.5, 0.3, 0.0], [0.2, -1.9, 0.0], [1.0, 1.0, 0.0]])
    assert np.allclose(m.log_many(X, g), g - X, rtol=0, atol=1e-9)
    # off the surface, not finite, wrong shape: the general path's errors
    with pytest.raises(OffSurfaceError, match="more than the tolerance"):
        m.log([0.0, 0.0, 5.0], g)
    with pytest.raises(OffSurfaceError, match="not finite"):
        m.log([np.nan, 0.0, 0.0], g)
    with pytest.raises(OffSurfaceError, match="more than the tolerance"):
        m.log_many([[0.0, 0.0, 0.0], [0.0, 0.0, 5.0]], g)
    with pytest.raises(ValueError):
        m.log([0.0, 0.0], g)


def test_disconnected_points_raise_from_the_batch_too():
    a = surfaces.plane(size=1.0, n=5, jitter=0.0)
    V = np.vstack([a.vertices, a.vertices + [3.0, 0.0, 0.0]])
    F = np.vstack([a.faces, a.faces + len(a.vertices)])
    from meshdmp import Mesh

    m = Mesh(V, F, repair=False, validate=False)
    g = np.array([0.1, 0.1, 0.0])
    assert np.allclose(m.log_many([[0.3, 0.2, 0.0]], g), [[-0.2, -0.1, 0.0]], atol=1e-12)
    with pytest.raises((OffSurfaceError, GeodesicError), match="not connected"):
        m.log_many([[0.3, 0.2, 0.0], [3.1, 0.1, 0.0]], g)
