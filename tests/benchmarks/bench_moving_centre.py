"""Moving centre: the anchors' first-order correction against the exact log map.

:mod:`meshdmp.moving` serves a centre ``g`` that lies near a cached anchor ``a`` by
``Log_y(g) ~= Log_y(a) + P_{a->y} Log_a(g)``.  This runs the real
:class:`~meshdmp.moving.CentreTrack` (one anchor: ``spacing`` larger than the
path) along centre paths that leave the anchor by a growing offset
``delta = |Log_a(g)|``, and compares ``track.log(k, y)`` with ``mesh.log(y, g_k)``
computed from scratch (a structure built for ``g_k`` itself) at points ``y`` a
distance ``rho`` (the pattern's radius) from ``g_k`` in 8 directions.

Meshes: the built-in torus (R = 2, r = 1, 192 x 96) on its outer equator
(Gaussian curvature +1/3) and inner equator (-1), offsets along the equator and
along the meridian; the flat plane as the control (the correction is exact there).
Each site twice: the path starting at a mesh vertex (where the tangent plane
is ambiguous) and at a generic point inside a face.
"""

from __future__ import annotations

import numpy as np

from benchutil import fmt_time, loglog_slope, print_table, seconds

#: anchor offsets |Log_a(g)| (mesh units)
DELTAS = (0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.4)
#: distances of the query points from the moving centre (pattern radius)
RHOS = (0.25, 0.5)
N_DIRECTIONS = 8


def _skill():
    from meshdmp import MeshDMP, surfaces

    plane = surfaces.plane()
    t, X = surfaces.figure8_demo(plane, amplitude=0.5, dt=0.004)
    return MeshDMP(n_basis=20, alpha=22.0).fit(plane, t, X)


def _path(mesh, start, direction, deltas):
    """Centre positions at geodesic offsets ``deltas`` from ``start`` along ``direction``
    (straightest walks, so ``|Log_start(g)| = delta`` up to the walk)."""
    a = mesh.project(start)
    d = np.asarray(direction, float)
    n = mesh.normal(a)
    d = d - (d @ n) * n
    d /= np.linalg.norm(d)
    return a, [a.position] + [mesh.exp(a, dl * d).position for dl in deltas]


def _errors(mesh, skill, start, direction):
    from meshdmp.moving import CentreTrack

    a, P = _path(mesh, start, direction, DELTAS)
    track = CentreTrack.create(mesh, skill, lambda t: P[int(round(t))], len(P), 1.0, spacing=1e9)
    assert len(track.centres) == 1, "one anchor expected"
    out = []  # (delta, rho, abs err, rel err, angle err deg)
    for k in range(1, len(P)):
        g = track.point(k)
        delta = float(np.linalg.norm(track.offsets[k]))
        n = mesh.normal(g)
        e1 = np.cross(n, [0.0, 0.0, 1.0]) if abs(n[2]) < 0.9 else np.cross(n, [1.0, 0.0, 0.0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(n, e1)
        for rho in RHOS:
            for th in np.linspace(0, 2 * np.pi, N_DIRECTIONS, endpoint=False):
                y = mesh.exp(g, rho * (np.cos(th) * e1 + np.sin(th) * e2))
                approx, _ = track.log(k, y)
                exact = mesh.log(y, g)
                err = float(np.linalg.norm(approx - exact))
                c = approx @ exact / (np.linalg.norm(approx) * np.linalg.norm(exact))
                out.append((delta, rho, err, err / np.linalg.norm(exact), float(np.degrees(np.arccos(np.clip(c, -1, 1))))))
    return np.array(out)


def _anchor(mesh, x, kind):
    """A point near ``x``: the vertex there (``"vertex"``) or a generic point inside a face (``"face"``)."""
    p = mesh.project(x)
    if kind == "vertex":
        v = int(np.argmin(np.linalg.norm(mesh.vertices - p.position, axis=1)))
        f = int(np.flatnonzero((mesh.faces == v).any(axis=1))[0])
        return mesh.point(f, (mesh.faces[f] == v).astype(float)).position
    return mesh.point(p.face, [0.3, 0.45, 0.25]).position


def test_moving_centre_first_order_error():
    from meshdmp import surfaces

    skill = _skill()
    torus = surfaces.torus(n_major=192, n_minor=96)
    plane = surfaces.plane()
    sites = [
        ("torus outer equator K=+1/3", torus, [3.0, 0.0, 0.0]),
        ("torus inner equator K=-1", torus, [1.0, 0.0, 0.0]),
        ("plane K=0 (control)", plane, [0.1, 0.05, 0.0]),
    ]
    directions = ([0.0, 1.0, 0.3], [0.3, 0.0, 1.0])  # along the equator, along the meridian (plane: two in-plane)
    cols, results = [], []
    t_total = 0.0  # s
    for label, mesh, x in sites:
        for kind in ("vertex", "face"):
            start = _anchor(mesh, x, kind)
            parts = []
            for d in directions:
                d = np.array(d) if mesh is torus else np.array([1.0, d[0] + d[2], 0.0])
                box = []
                t_total += seconds(lambda: box.append(_errors(mesh, skill, start, d)))
                parts.append(box[0])
            E = np.vstack(parts)
            assert np.isfinite(E).all()
            if mesh is plane:
                assert E[:, 3].max() < 1e-6, "the correction must be exact on a flat mesh"
            cols.append(f"{label}, anchor {'at a vertex' if kind == 'vertex' else 'inside a face'}")
            results.append(E)
    rows = []
    for i, dl in enumerate(DELTAS):
        row = [f"{dl:g}", f"{dl / max(RHOS):.3g} - {dl / min(RHOS):.3g}"]
        for E in results:
            deltas = np.unique(np.round(E[:, 0], 9))
            m = np.abs(E[:, 0] - deltas[np.argmin(np.abs(deltas - dl))]) < 1e-8
            row.append(f"{np.median(E[m, 2]):.1e} / {E[m, 2].max():.1e} ({E[m, 4].max():.2f} deg)")
        rows.append(row)
    slopes = []
    for c, E in zip(cols, results):
        deltas = np.unique(np.round(E[:, 0], 9))
        mx = np.array([E[np.abs(E[:, 0] - dl) < 1e-8, 2].max() for dl in deltas])
        if (mx > 1e-12).all():
            slopes.append(f"{c}: {loglog_slope(deltas, mx):.2f}")
    print_table(
        "Moving centre: first-order anchor correction vs the log map from scratch (|error|: median / max, max angle)",
        ["delta = |Log_a(g)|", "delta / rho"] + cols,
        rows,
        notes=[
            "error = |track.log(k, y) - mesh.log(y, g_k)| (mesh units) with meshdmp.moving.CentreTrack (one anchor a), "
            f"y at rho in {RHOS} from g_k in {N_DIRECTIONS} directions, offsets along two directions.",
            "default anchor spacing in meshdmp.moving: max(0.25 x reference radius, 2 edges), i.e. delta <= 0.125 x rho.",
            "anchor at a vertex: the path starts on a mesh vertex (meshdmp.moving.into_face may move an anchor "
            "there a hair into its face); anchor inside a face: a generic point (barycentric 0.3, 0.45, 0.25).",
            "growth of the max error with delta (log-log slope): " + "; ".join(slopes),
            f"total time {fmt_time(t_total)} (each exact log map builds a structure for g_k).",
        ],
    )
