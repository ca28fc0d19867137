"""GeodesicCache (meshdmp.geodesic): LRU under a byte bound, key quantisation,
radius growth, warming, thread safety, and accuracy against exact MMP (pygeodesic)."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from meshdmp import GeodesicCache, Mesh, SurfacePoint, load_mesh, surfaces
from meshdmp.geodesic import REACH_EDGES


@pytest.fixture(scope="module")
def torus():
    # 1152 vertices: builds take a few ms
    return surfaces.torus(n_major=48, n_minor=24)


def _centre(mesh, face, bary=(0.3, 0.45, 0.25)):
    return mesh.point(face, bary)


def _at_vertex(mesh, v):
    f = int(np.flatnonzero((mesh.faces == v).any(axis=1))[0])
    return mesh.point(f, (mesh.faces[f] == v).astype(float))


# ------------------------------------------------------------ LRU and bytes
def test_hits_misses_and_lru_evictions_under_a_byte_bound(torus):
    c1, c2, c3 = (_centre(torus, f) for f in (0, 700, 1400))
    n1, n2, n3 = (GeodesicCache(torus).get(c, 0.8).nbytes for c in (c1, c2, c3))
    bound = max(n1 + n2, n1 + n3)  # two fit, three do not
    assert bound < n1 + n2 + n3
    cache = GeodesicCache(torus, max_bytes=bound)
    s1 = cache.get(c1, 0.8)
    cache.get(c2, 0.8)
    st = cache.stats()
    assert (st.hits, st.misses, st.builds, st.evictions, st.entries) == (0, 2, 2, 0, 2)
    assert cache.get(c1, 0.8) is s1  # a hit returns the stored structure; c1 is now most recent
    cache.get(c3, 0.8)  # over the bound: the least recently used (c2) goes
    st = cache.stats()
    assert (st.hits, st.misses, st.evictions, st.entries) == (1, 3, 1, 2)
    assert st.bytes == n1 + n3 <= st.max_bytes == bound
    assert cache.get(c1, 0.8) is s1  # still there
    cache.get(c2, 0.8)  # evicted before: a miss, and c3 (now LRU) goes
    st = cache.stats()
    assert (st.hits, st.misses, st.builds, st.evictions, st.entries) == (2, 4, 4, 2, 2)
    assert st.build_seconds > 0
    assert st.to_dict()["bytes"] == st.bytes


def test_a_structure_larger_than_the_bound_is_still_kept(torus):
    cache = GeodesicCache(torus, max_bytes=1)
    cache.get(_centre(torus, 0), 0.5)
    cache.get(_centre(torus, 900), 0.5)
    st = cache.stats()
    assert st.entries == 1 and st.evictions == 1
    assert len(cache) == 1


def test_clear_empties_the_cache(torus):
    cache = GeodesicCache(torus)
    cache.get(_centre(torus, 5), 0.5)
    cache.clear()
    assert len(cache) == 0 and cache.stats().bytes == 0


# ------------------------------------------------------------ key quantisation
def test_centres_closer_than_the_tolerance_share_a_structure(torus):
    cache = GeodesicCache(torus)
    tol = cache.tolerance
    assert tol == pytest.approx(1e-6 * torus.diagonal)
    c = _centre(torus, 10)
    # move within the face by 0.2 tolerance
    f = torus.faces[c.face]
    e = torus.vertices[f[1]] - torus.vertices[f[0]]
    db = 0.2 * tol / np.linalg.norm(e)
    near = torus.point(c.face, c.bary + np.array([-db, db, 0.0]))
    assert 0 < np.linalg.norm(near.position - c.position) < 0.25 * tol
    s = cache.get(c, 0.5)
    # even if the two straddle a rounding boundary of the grid (see the test below)
    if cache.key(near) == cache.key(c):
        assert cache.get(near, 0.5) is s
        assert cache.stats().hits == 1
    far = torus.point(c.face, c.bary + np.array([-50 * db, 50 * db, 0.0]))
    assert np.linalg.norm(far.position - c.position) > 5 * tol
    assert cache.get(far, 0.5) is not s
    assert cache.stats().misses == 2


def test_centres_closer_than_the_tolerance_share_a_structure_at_a_grid_boundary(torus):
    cache = GeodesicCache(torus)
    tol = cache.tolerance
    x = (np.round(3.0 / tol) + 0.5) * tol  # a rounding boundary of the x coordinate
    a = SurfacePoint(0, np.array([1.0, 0.0, 0.0]), np.array([x - 0.01 * tol, 0.0, 0.0]))
    b = SurfacePoint(0, np.array([1.0, 0.0, 0.0]), np.array([x + 0.01 * tol, 0.0, 0.0]))
    assert np.linalg.norm(a.position - b.position) < 0.05 * tol
    assert cache.key(a) != cache.key(b)  # they do round to neighbouring grid cells
    sa = cache.get(a, 0.5)
    assert cache.get(b, 0.5) is sa  # ... and still share one structure
    assert cache.stats().builds == 1


# ------------------------------------------------------------ radius growth
def test_a_query_outside_the_radius_grows_it(torus):
    cache = GeodesicCache(torus, default_radius=0.4)
    g = _centre(torus, 0)
    s = cache.get(g)
    assert s.radius == pytest.approx(0.4)
    # the point diametrically opposite on the torus: far outside 0.4
    y = torus.project(-g.position * np.array([1.0, 1.0, -1.0]))
    assert not s.covers(y.face)
    s2 = cache.for_point(y, g)
    assert s2.covers(y.face) and s2.radius > s.radius
    st = cache.stats()
    assert st.entries == 1, "the grown structure replaces the small one under the same key"
    assert st.builds >= 2 and st.bytes == s2.nbytes
    assert cache.get(g, 0.4) is s2  # the larger radius also serves smaller requests
    # and the answer through the mesh's own cache agrees
    torus.cache.clear()
    d = np.linalg.norm(torus.log(y, g))
    assert np.isfinite(d) and d > 0.4


def test_a_covered_query_does_not_rebuild(torus):
    cache = GeodesicCache(torus, default_radius=1.5)
    g = _centre(torus, 0)
    s = cache.get(g)
    D = s.vertex_distance[torus.faces].max(axis=1)
    faces = np.flatnonzero(s.covered & (D > 1.0) & (D < 1.4))
    y = _centre(torus, int(faces[0]))
    assert s.covers(y.face)
    cache.for_point(y, g)
    assert cache.stats().builds == 1


# ------------------------------------------------------------ warming
def test_warm_builds_each_centre_once(torus):
    cache = GeodesicCache(torus)
    centres = [_centre(torus, f) for f in (3, 300, 600)]
    st = cache.warm(centres, radius=0.5)
    assert (st.builds, st.entries, st.misses) == (3, 3, 3)
    st = cache.warm(centres, radius=0.5, progress=True)
    assert (st.builds, st.hits) == (3, 3)


def test_warm_path_places_a_centre_every_spacing(torus):
    cache = GeodesicCache(torus)
    # a polyline along the outer equator (radius 3), on the surface
    a = np.radians(np.linspace(0.0, 40.0, 5))
    P = np.column_stack([3 * np.cos(a), 3 * np.sin(a), np.zeros_like(a)])
    length = np.linalg.norm(np.diff(P, axis=0), axis=1).sum()
    spacing = 0.25
    expected = int(np.ceil(length / spacing)) + 1
    st = cache.warm_path(P, spacing, radius=0.5)
    assert st.builds == st.entries == expected
    # centres lie on the path, spaced evenly
    with cache._lock:
        C = np.array([s.centre.position for s in cache._entries.values()])
    assert np.abs(np.linalg.norm(C[:, :2], axis=1) - 3.0).max() < 0.01
    steps = np.linalg.norm(np.diff(C, axis=0), axis=1)
    assert steps.max() <= spacing + 1e-9 and steps.min() > 0.5 * spacing


# ------------------------------------------------------------ threads
def test_concurrent_queries_get_correct_answers():
    base = surfaces.torus(n_major=48, n_minor=24)
    rng = np.random.default_rng(2235)
    centres = [_centre(base, int(f)) for f in rng.integers(len(base.faces), size=3)]
    queries = []
    for g in centres:
        s = GeodesicCache(base).get(g, 1.0)
        faces = np.flatnonzero(s.covered)
        faces = faces[faces != g.face]
        queries += [(base.point(int(f), rng.dirichlet(np.ones(3))), g) for f in rng.choice(faces, 12, replace=False)]
    expected = [base.log(y, g) for y, g in queries]
    # a fresh mesh (hence a fresh cache) hammered by several threads in different orders
    mesh = Mesh(base.vertices, base.faces, validate=False, name="torus")
    mesh.cache.default_radius = 1.0
    results: dict[int, list] = {}
    errors: list = []
    barrier = threading.Barrier(4)

    def worker(tid):
        try:
            order = np.random.default_rng(tid).permutation(len(queries))
            barrier.wait()
            results[tid] = [(int(i), mesh.log(*queries[i])) for i in order]
        except Exception as exc:  # reported below
            errors.append(exc)

    threads = [threading.Thread(target=worker, args=(t,)) for t in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=60)
    assert not errors, errors
    assert sorted(results) == [0, 1, 2, 3]
    for res in results.values():
        for i, L in res:
            assert np.allclose(L, expected[i], atol=1e-12, rtol=0), f"query {i} differs under threads"
    st = mesh.cache.stats()
    assert st.entries == 3
    assert st.builds >= 3  # a concurrent duplicate build is allowed
    with mesh.cache._lock:
        assert st.bytes == sum(s.nbytes for s in mesh.cache._entries.values())


# ------------------------------------------------------------ accuracy
def _exact_distances(mesh, v):
    import pygeodesic.geodesic as geodesic

    algo = geodesic.PyGeodesicAlgorithmExact(np.asarray(mesh.vertices), np.asarray(mesh.faces, dtype=np.int32))
    d, _ = algo.geodesicDistances(np.array([v], dtype=np.int32), None)
    return np.asarray(d)


def _log_length_errors(mesh, rng, n_centres=3):
    """Vertex-distance error and log-length error at points next to vertices, within the radius."""
    R = 0.25 * mesh.diagonal
    vertex_err, length_err = [], []
    for v in rng.choice(len(mesh.vertices), n_centres, replace=False):
        c = _at_vertex(mesh, int(v))
        d = _exact_distances(mesh, int(v))
        s = GeodesicCache(mesh).get(c, R)
        reach = s.windows.reach[0]  # the radius plus REACH_EDGES of the longest edges
        assert reach == pytest.approx(R + REACH_EDGES * mesh.max_edge_length)
        inside = d < reach * (1 - 1e-9)
        assert np.array_equal(np.isfinite(s.vertex_distance), inside), "finite exactly within the reach"
        vertex_err.append(np.abs(s.vertex_distance[inside] - d[inside]).max() / R)
        targets = np.flatnonzero(inside & (d > 2 * mesh.mean_edge_length))
        for w in rng.choice(targets, min(60, len(targets)), replace=False):
            f = int(np.flatnonzero((mesh.faces == w).any(axis=1))[0])
            y = mesh.point(f, (mesh.faces[f] == w) * 0.998 + 0.001)  # inside a face, next to vertex w
            slack = np.linalg.norm(y.position - mesh.vertices[w])  # |d(y) - d(w)| <= |y - w|
            L = np.linalg.norm(mesh.log(y, c))
            length_err.append(max(abs(L - d[w]) - slack, 0.0) / d[w])
    return np.array(vertex_err), np.array(length_err)


@pytest.mark.parametrize("name", ["paper_surface", "torus"])
def test_distances_inside_the_working_radius_match_exact_mmp(name):
    mesh = surfaces.paper_surface() if name == "paper_surface" else surfaces.torus(n_major=48, n_minor=24)
    vertex_err, length_err = _log_length_errors(mesh, np.random.default_rng(7))
    assert vertex_err.max() <= 1e-9
    assert length_err.max() <= 1e-9  # exact inside faces (tests/unit/test_exact_log.py checks more)


@pytest.fixture(scope="module")
def bunny_errors(shared_meshes):
    """Errors on the paper's "Stanford bunny (simple)" (2002 vertices, bumpy: many saddle vertices)."""
    return _log_length_errors(load_mesh(shared_meshes / "small" / "paper_bunny_simple.off"), np.random.default_rng(7))


@pytest.mark.shared_meshes
def test_vertex_distances_on_the_papers_simple_bunny_are_exact(bunny_errors):
    vertex_err, length_err = bunny_errors
    assert vertex_err.max() <= 1e-9


@pytest.mark.shared_meshes
def test_log_lengths_on_the_papers_simple_bunny_match_exact_mmp(bunny_errors):
    _, length_err = bunny_errors
    assert length_err.max() <= 1e-9
