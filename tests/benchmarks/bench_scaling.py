"""Memory per cached centre, and how build and query time grow with mesh size.

The same surface (the built-in torus, R = 2, r = 1) at four resolutions.  The
working radii are fixed in mesh units (0.25 x diagonal, and
a polishing radius 0.5), so the area inside them is the same at every size and
only the density changes.  Beside each size: one exact MMP field on the whole
mesh (pygeodesic), measured in the same run.  The last row gives the growth
exponent ``k`` of ``time ~ n_v^k`` (least squares in log-log).
"""

from __future__ import annotations

import numpy as np

from benchutil import (
    REPEAT,
    faces_within,
    fmt_bytes,
    fmt_ratio,
    fmt_time,
    loglog_slope,
    mmp_field_seconds,
    per_call_seconds,
    print_table,
    random_points_on_faces,
    seconds,
)

#: (n_major, n_minor) of surfaces.torus: 1152, 4608, 18432, 41472 vertices
SIZES = ((48, 24), (96, 48), (192, 96), (288, 144))
#: polishing radius in mesh units (the torus' tube radius is 1)
R_POL = 0.5
N_QUERIES = 300


def test_scaling_with_mesh_size():
    from meshdmp import surfaces

    rng = np.random.default_rng(2235)
    rows, cols = [], {k: [] for k in ("nv", "work", "pol", "mmp", "q", "bytes")}
    for nu, nv_ in SIZES:
        mesh = surfaces.torus(n_major=nu, n_minor=nv_)
        r_work = float(mesh.cache.default_radius)
        # centres on the outer equator (positive curvature), one new centre per repetition
        centres = [mesh.project([3.0 * np.cos(a), 3.0 * np.sin(a), 0.0]) for a in rng.uniform(0, 2 * np.pi, REPEAT)]
        centres = [mesh.point(c.face, rng.dirichlet(np.ones(3))) for c in centres]
        work = [seconds(lambda: mesh.cache.get(c, r_work)) for c in centres]
        s = mesh.cache.get(centres[0], r_work)
        pol_c = [mesh.point(int(f), rng.dirichlet(np.ones(3))) for f in rng.integers(len(mesh.faces), size=max(REPEAT, 5))]
        pol = [seconds(lambda: mesh.cache.get(c, R_POL)) for c in pol_c]
        sp = mesh.cache.get(pol_c[0], R_POL)
        # warm queries at geodesic distances in [0.1, 0.5) from the centre
        g = centres[0]
        faces = faces_within(s, mesh, 0.1, R_POL)
        ys = random_points_on_faces(mesh, rng.choice(faces, size=min(N_QUERIES, len(faces)), replace=False), rng)
        for y in ys:
            mesh.log(y, g)
        q = float(np.median(per_call_seconds(mesh.log, [(y, g) for y in ys])))
        mmp = float(np.median(mmp_field_seconds(mesh, rng.choice(len(mesh.vertices), size=min(REPEAT, 2), replace=False))))
        n = len(mesh.vertices)
        for k, v in zip(cols, (n, np.median(work), np.median(pol), mmp, q, s.nbytes)):
            cols[k].append(v)
        rows.append([
            f"{nu} x {nv_}", f"{n} / {len(mesh.faces)}", fmt_time(np.median(work)), fmt_time(np.median(pol)),
            fmt_time(mmp), fmt_ratio(np.median(work) / mmp), fmt_time(q),
            f"{fmt_bytes(s.nbytes)} ({s.nbytes / len(mesh.faces):.0f} B/face)",
            f"{int(s.covered.sum())} / {int(sp.covered.sum())}",
            f"{s.nbytes / max(int(sp.covered.sum()), 1):.0f} B",
        ])
        assert s.nbytes > 0 and np.isfinite(q)
    x = cols["nv"]
    rows.append([
        "growth exponent k (time ~ n_v^k)", "", f"{loglog_slope(x, cols['work']):.2f}", f"{loglog_slope(x, cols['pol']):.2f}",
        f"{loglog_slope(x, cols['mmp']):.2f}", "", f"{loglog_slope(x, cols['q']):.2f}",
        f"{loglog_slope(x, cols['bytes']):.2f}", "", "",
    ])
    print_table(
        f"Scaling with mesh size: surfaces.torus(R=2, r=1), R_work = 0.25 x diagonal = {r_work:.3g}, R_pol = {R_POL}",
        ["n_major x n_minor", "n_v / n_f", "build, R_work", "build, R_pol", "MMP field", "build R_work / MMP",
         f"warm query (median, d in [0.1, {R_POL}))", "memory per centre (nbytes)", "faces covered (R_work / R_pol)",
         "bytes per covered face at R_pol"],
        rows,
        notes=[
            "memory per centre is GeodesicStructure.nbytes (vertex distances, per-face image, residual, coverage "
            "flag), the same at every radius: the arrays are dense over the whole mesh.",
        ],
    )
