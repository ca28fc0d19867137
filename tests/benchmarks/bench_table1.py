"""Table I of the paper (§IV-C) on its meshes: structure build and log-map query.

For every mesh of the paper's Table I (the generated surface, both tori, both
bunnies, and the scanned car panel standing in for the fender) this measures

* **first log map to a new centre**: ``mesh.log(y, g)`` for a centre ``g`` never
  seen before (a :class:`~meshdmp.GeodesicCache` miss), at the cache's default
  working radius ``R_work = 0.25 x`` bounding-box diagonal, i.e. the build of the
  geodesic structure plus one query;
* **build at a polishing radius** ``R_pol = 0.05 x`` diagonal
  (``mesh.cache.get(g, R_pol)``), the size of a polishing pattern;
* **warm query**: ``mesh.log(y, g)`` from Python with :class:`~meshdmp.SurfacePoint`
  inputs, ``y`` uniform on the faces within ``R_pol`` (and within ``R_work``) of
  ``g``; median and 90th percentile of many calls; the compiled kernel alone beside it;
* the **baseline, in the same run**: one exact MMP distance field from one source
  vertex on the whole mesh with pygeodesic (``geodesicDistances``), the algorithm
  of the paper's own code, and the paper's figures.

Acceptance (issue 4): on the 24k torus the first log map to a new centre is at
most 0.05 x one MMP field, and a warm query at most 50 us.
"""

from __future__ import annotations

import numpy as np
import pytest

from benchutil import (
    REPEAT,
    TABLE_I,
    faces_within,
    fmt_ratio,
    fmt_time,
    load_table_mesh,
    mmp_field_seconds,
    per_call_seconds,
    print_table,
    random_points_on_faces,
    seconds,
    verdict,
)

#: working radius (the cache's default) and polishing radius, fractions of the bbox diagonal
WORK, POLISH = 0.1, 0.05
#: warm queries timed per set
N_QUERIES = 400


def _new_centre(mesh, rng):
    f = int(rng.integers(len(mesh.faces)))
    return mesh.point(f, rng.dirichlet(np.ones(3)))


def _query_near(mesh, g, dist, rng):
    """A surface point about ``dist`` from ``g`` (straightest walk in a random direction)."""
    n = mesh.normal(g)
    for _ in range(20):
        v = rng.normal(size=3)
        v -= (v @ n) * n
        y = mesh.exp(g, dist * v / np.linalg.norm(v))
        if not y.hit_boundary and y.face != g.face:
            return y
    return y


def _kernel(mesh, s, g):
    """``y -> _exact_log.log(...)`` for structure ``s``: the compiled query's own entry called
    from Python, which types the structure's named tuple of window arrays on every call
    (``mesh.log``'s compiled fast path, :mod:`meshdmp._log_query`, passes four flat buffers
    instead, so it is the faster of the two)."""
    from meshdmp import _exact_log

    args = (mesh.faces, mesh.face_normals, mesh.face_frames, mesh.face_coords, s.windows, 0)

    def call(y):
        return _exact_log.log(*args, y.face, y.bary)

    return call


def _measure(mesh, rng):
    assert mesh.cache.default_radius == pytest.approx(WORK * mesh.diagonal)
    r_work, r_pol = WORK * mesh.diagonal, POLISH * mesh.diagonal
    # -- first log map to a new centre at the default working radius (cache miss)
    first = []
    for _ in range(REPEAT):
        g = _new_centre(mesh, rng)
        y = _query_near(mesh, g, 0.5 * r_pol, rng)
        before = mesh.cache.stats().builds
        first.append(seconds(lambda: mesh.log(y, g)))
        assert mesh.cache.stats().builds == before + 1, "a new centre must be a cache miss"
    # -- build at the polishing radius
    centres = [_new_centre(mesh, rng) for _ in range(max(REPEAT, 5))]
    pol = [seconds(lambda: mesh.cache.get(c, r_pol)) for c in centres]
    # -- warm queries around one centre, within R_pol and within R_work
    g = _new_centre(mesh, rng)
    s = mesh.cache.get(g)
    warm = {}
    for label, hi in (("pol", r_pol), ("work", r_work)):
        faces = faces_within(s, mesh, 0.0, hi)
        faces = rng.choice(faces, size=min(N_QUERIES, len(faces)), replace=False)
        ys = random_points_on_faces(mesh, faces, rng)
        b0 = mesh.cache.stats().builds
        L = [mesh.log(y, g) for y in ys]  # first pass: may grow the radius (rebuild)
        rebuilt = mesh.cache.stats().builds - b0
        assert np.isfinite(np.array(L)).all()
        b1 = mesh.cache.stats().builds
        t = per_call_seconds(mesh.log, [(y, g) for y in ys])
        assert mesh.cache.stats().builds == b1, "the timed pass must be warm"
        kernel = _kernel(mesh, mesh.cache.for_point(ys[0], g), g)
        tk = per_call_seconds(kernel, [(y,) for y in ys]) if kernel else np.array([np.nan])
        warm[label] = (np.median(t), np.percentile(t, 90), np.median(tk), rebuilt, len(ys))
    return {"first": float(np.median(first)), "pol": float(np.median(pol)), "warm": warm,
            "r_work": r_work, "r_pol": r_pol}


def test_table_i():
    rng = np.random.default_rng(2235)
    build_rows, query_rows, missing = [], [], []
    torus = None
    for label, spec, repair, paper_nv, paper_build, paper_query in TABLE_I:
        mesh = load_table_mesh(spec, repair)
        if mesh is None:
            missing.append(spec)
            continue
        r = _measure(mesh, rng)
        sources = rng.choice(len(mesh.vertices), size=min(REPEAT, 2), replace=False)
        mmp = float(np.median(mmp_field_seconds(mesh, sources)))
        nv, nf = len(mesh.vertices), len(mesh.faces)
        build_rows.append([
            label, f"{nv} / {nf}", f"{r['r_work']:.3g} / {r['r_pol']:.3g}",
            fmt_time(r["first"]), fmt_time(r["pol"]), fmt_time(mmp), fmt_time(paper_build),
            fmt_ratio(r["first"] / mmp), fmt_ratio(r["pol"] / mmp), fmt_ratio(r["first"] / paper_build),
        ])
        wp, ww = r["warm"]["pol"], r["warm"]["work"]
        query_rows.append([
            label, f"{fmt_time(wp[0])} / {fmt_time(wp[1])}", fmt_time(wp[2]),
            f"{fmt_time(ww[0])} / {fmt_time(ww[1])}", fmt_time(ww[2]), f"{wp[3]} / {ww[3]}",
            f"<{fmt_time(paper_query)}",
        ])
        if spec == "bench/paper_torus.off":
            torus = (r, mmp)
    print_table(
        "Table I: geodesic structure for a new centre (median of "
        f"{REPEAT}; MMP median of {min(REPEAT, 2)} sources)",
        ["mesh", "n_v / n_f", "R_work / R_pol", "first log, R_work", "build, R_pol", "MMP field (pygeodesic)",
         "paper delta_const", "first/MMP", "R_pol/MMP", "first/paper"],
        build_rows,
        notes=[
            "first log, R_work: `mesh.log(y, g)` towards a never-seen centre (cache miss: build + one query) at "
            f"the cache's default working radius {WORK} x bbox diagonal; build, R_pol: `mesh.cache.get(g, R_pol)`, "
            f"R_pol = {POLISH} x diagonal; MMP field: pygeodesic PyGeodesicAlgorithmExact.geodesicDistances, "
            "one source vertex, whole mesh (the paper's delta_const is the same computation in its C++ code).",
        ]
        + ([f"missing meshes (skipped): {', '.join(missing)}"] if missing else []),
    )
    print_table(
        f"Table I: warm log-map query `mesh.log(y, g)` from Python, SurfacePoint inputs ({N_QUERIES} points each)",
        ["mesh", "y within R_pol: median / p90", "kernel entry", "y within R_work: median / p90", "kernel entry",
         "rebuilds on 1st pass (pol / work)", "paper delta_query"],
        query_rows,
        notes=[
            "kernel entry: `_exact_log.log` called from Python on its own (no cache look-up), slower than "
            "`mesh.log` because numba types the structure's named tuple of window arrays on every such "
            "call, which mesh.log's compiled fast path (meshdmp/_log_query.py) avoids by "
            "passing the mesh and the structure as four flat buffers; "
            "rebuilds on 1st pass: structures rebuilt with a larger radius while the points (all inside the "
            "structure's radius) were first queried, 0 when the cache serves what it covers; the timed pass is "
            "always warm.",
        ],
    )
    if torus is not None:
        r, mmp = torus
        print_table(
            "Acceptance on the 24k torus",
            ["criterion", "measured", "bound", "verdict"],
            [
                ["first log map to a new centre (R_work) / one MMP field", fmt_ratio(r["first"] / mmp), "<= 0.05x",
                 verdict(r["first"] <= 0.05 * mmp)],
                ["build at R_pol / one MMP field", fmt_ratio(r["pol"] / mmp), "<= 0.05x", verdict(r["pol"] <= 0.05 * mmp)],
                ["warm query, y within R_pol (median)", fmt_time(r["warm"]["pol"][0]), "<= 50 us",
                 verdict(r["warm"]["pol"][0] <= 50e-6)],
                ["warm query, y within R_work (median)", fmt_time(r["warm"]["work"][0]), "<= 50 us",
                 verdict(r["warm"]["work"][0] <= 50e-6)],
            ],
        )
    assert build_rows, "no mesh measured"
