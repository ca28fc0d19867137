"""The warm exact log per query (issue 20), beside a previous commit, in one run.

``python tests/benchmarks/bench_log_query.py --baseline DIR`` (DIR a worktree of the
previous commit; its ``meshdmp`` comes first on ``PYTHONPATH`` in a child process, same
interpreter and dependencies) measures both trees, alternating, and prints:

* **warm ``mesh.log(y, g)``** per call from Python, by band of the query's geodesic
  distance as a share of the working radius (the cache's default, 0.1 of the diagonal):
  0-25 %, 25-50 %, 50-75 %, 75-100 %; ``y`` a point inside a face whose three vertices
  lie in the band, 300 per band, one centre per mesh (the same on both sides); median and
  p90 over the calls.  Two inputs side by side: **positions** (``y`` and ``g`` as
  arrays (3,), as a user calls it: the closest-point projection of ``y`` is in the time,
  ``g``'s is not after the first call in this tree) and **SurfacePoints** (``y`` and
  ``g`` pre-projected).  ``mesh.log_many`` (this tree only): the same points as one
  (k, 3) array, time per point.  Meshes: the shared 35k bunny
  (``bench/c3d_stanford-bunny.obj``) and the repaired car panel
  (``bench/noether_raw_mesh.ply``);
* **the structure for a new centre** on the paper's 24k torus (``bench/paper_torus.off``):
  the first ``mesh.log(y, g)`` to a centre never seen (build at the working radius + one
  query), median over 5 centres, CPU time of the process and wall time.

Without ``--baseline`` only this tree is measured.  ``--json`` measures only this
process' meshdmp and prints JSON (the child's mode).  ``MESHDMP_BENCH_ROUNDS`` sets the
alternating rounds (default 3; medians of the rounds are printed).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve()
sys.path.insert(0, str(HERE.parent))
from benchutil import SHARED_MESHES, first_log_seconds, fmt_ratio, print_table  # noqa: E402

MESHES = (
    ("35k bunny (bench/c3d_stanford-bunny.obj)", "bench/c3d_stanford-bunny.obj", False),
    ("car panel, repaired (bench/noether_raw_mesh.ply)", "bench/noether_raw_mesh.ply", True),
)
BANDS = ((0.0, 0.25), (0.25, 0.5), (0.5, 0.75), (0.75, 1.0))
PER_BAND = 300


def _percentiles(ts) -> list[float]:
    return [float(np.median(ts)), float(np.percentile(ts, 90))]


def _time_calls(fn, args) -> np.ndarray:
    clock = time.perf_counter
    out = np.empty(len(args))
    for i, a in enumerate(args):
        t0 = clock()
        fn(*a)
        out[i] = clock() - t0
    return out


def measure() -> dict:
    import meshdmp
    from meshdmp import load_mesh

    out: dict = {"meshdmp": str(Path(meshdmp.__file__).parent), "warm": {}}
    for label, spec, repair in MESHES:
        path = SHARED_MESHES / spec
        if not path.is_file():
            continue
        mesh = load_mesh(path, repair=repair)
        rng = np.random.default_rng(2235)
        f = int(rng.integers(len(mesh.faces)))
        g = mesh.point(f, [0.3, 0.3, 0.4])
        s = mesh.cache.get(g)  # the default working radius
        R = float(s.radius)
        D = s.vertex_distance[mesh.faces]
        rows = {}
        for lo, hi in BANDS:
            ok = np.flatnonzero(s.covered & (D.min(axis=1) >= lo * R) & (D.max(axis=1) < hi * R))
            ok = ok[ok != g.face]
            faces = rng.choice(ok, size=min(PER_BAND, len(ok)), replace=False)
            ys = [mesh.point(int(f), b) for f, b in zip(faces, rng.dirichlet(np.ones(3), size=len(faces)))]
            Y = np.array([y.position for y in ys])
            gp = np.array(g.position)
            # warm: compile / load, then a first pass over the points
            for y in ys:
                mesh.log(y, g)
            for y in Y:
                mesh.log(y, gp)
            t_pos = _time_calls(mesh.log, [(y, gp) for y in Y])
            t_sp = _time_calls(mesh.log, [(y, g) for y in ys])
            row = {"n": len(ys), "positions": _percentiles(t_pos), "surface_points": _percentiles(t_sp)}
            if hasattr(mesh, "log_many"):
                mesh.log_many(Y, gp)
                chunks = [Y[i:i + 20] for i in range(0, len(Y), 20)]
                t_b = _time_calls(mesh.log_many, [(c, gp) for c in chunks]) / np.array([len(c) for c in chunks])
                row["log_many"] = _percentiles(t_b)
                # the batch is the same computation as the calls one by one
                assert np.array_equal(mesh.log_many(Y, gp), np.array([mesh.log(y, gp) for y in Y]))
            rows[f"{lo:.0%}-{hi:.0%}"] = row
        out["warm"][label] = rows
    # the structure for a new centre, 24k torus (the centres and points of bench_exact_log.py)
    from bench_exact_log import new_centres

    torus = load_mesh(SHARED_MESHES / "bench" / "paper_torus.off")
    wall, cpu = first_log_seconds(torus, new_centres(torus, np.random.default_rng(2235)))
    out["new_centre_wall"] = float(np.median(wall))
    out["new_centre_cpu"] = float(np.median(cpu))
    return out


def _run(tree: Path | None) -> dict:
    env = dict(os.environ)
    if tree is not None:
        env["PYTHONPATH"] = str(tree) + os.pathsep + env.get("PYTHONPATH", "")
    res = subprocess.run([sys.executable, str(HERE), "--json"], env=env, capture_output=True, text=True,
                         timeout=1800)
    if res.returncode != 0:
        raise RuntimeError(res.stderr[-3000:])
    return json.loads(res.stdout.strip().splitlines()[-1])


def _us(x: float) -> str:
    return f"{x * 1e6:.1f}" if np.isfinite(x) else "-"


def main(baseline: Path | None, rounds: int) -> None:
    runs: dict[str, list] = {"new": [], "old": []}
    for _ in range(rounds):  # alternate: the machine's drift hits both alike
        if baseline is not None:
            runs["old"].append(_run(baseline))
        runs["new"].append(_run(None))
    if baseline is not None:
        assert Path(runs["old"][0]["meshdmp"]).resolve() == (baseline / "meshdmp").resolve(), runs["old"][0]
    name = baseline.name if baseline is not None else "-"

    def med(side, *keys) -> float:
        vals = []
        for r in runs[side]:
            for k in keys:
                r = r.get(k, {}) if isinstance(r, dict) else {}
            vals.append(r if isinstance(r, float) else np.nan)
        return float(np.median(vals)) if vals else np.nan

    def warm(side, mesh, band, kind, i):
        vals = [r["warm"][mesh][band][kind][i] for r in runs[side] if kind in r["warm"].get(mesh, {}).get(band, {})]
        return float(np.median(vals)) if vals else np.nan

    headers = ["mesh", "distance (share of the working radius)", "n",
               f"positions: median previous ({name})", "positions: median this tree", "ratio", "positions: p90 previous",
               "positions: p90 this tree", "SurfacePoints: median previous", "SurfacePoints: median this tree", "ratio",
               "SurfacePoints: p90 previous", "SurfacePoints: p90 this tree", "log_many per point: median / p90"]
    rows = []
    for mesh, bands in runs["new"][0]["warm"].items():
        for band, row in bands.items():
            w = lambda side, kind, i: warm(side, mesh, band, kind, i)  # noqa: E731
            rows.append([
                mesh, band, row["n"],
                _us(w("old", "positions", 0)), _us(w("new", "positions", 0)),
                fmt_ratio(w("new", "positions", 0) / w("old", "positions", 0)),
                _us(w("old", "positions", 1)), _us(w("new", "positions", 1)),
                _us(w("old", "surface_points", 0)), _us(w("new", "surface_points", 0)),
                fmt_ratio(w("new", "surface_points", 0) / w("old", "surface_points", 0)),
                _us(w("old", "surface_points", 1)), _us(w("new", "surface_points", 1)),
                f"{_us(w('new', 'log_many', 0))} / {_us(w('new', 'log_many', 1))}",
            ])
    print_table("Warm exact mesh.log(y, g) per call from Python, us", headers, rows, [
        f"median of {rounds} alternating runs per side of each figure; {PER_BAND} points per band inside faces whose "
        "three vertices lie in the band (geodesic distance from the centre), one centre per mesh; positions: y and g "
        "as arrays (3,), the projection of y included; SurfacePoints: both pre-projected; log_many: the band's points "
        "in arrays of 20, time per point."])
    rows = []
    for label, key in (("CPU time", "new_centre_cpu"), ("wall time", "new_centre_wall")):
        a, b = med("old", key), med("new", key)
        rows.append([f"first `mesh.log` to a new centre, 24k torus (build at the working radius + 1 query), {label}",
                     f"{a * 1e3:.1f} ms" if np.isfinite(a) else "-", f"{b * 1e3:.1f} ms", fmt_ratio(b / a)])
    print_table("The structure for a new centre", ["measure", f"previous ({name})", "this tree", "ratio"], rows,
                ["median of 5 centres (the same on both sides) per run, median of the runs."])


def test_log_query_table():
    """``make bench``: this tree (and ``MESHDMP_BENCH_BASE``, a worktree of a previous commit, if set)."""
    base = os.environ.get("MESHDMP_BENCH_BASE")
    main(Path(base).resolve() if base else None, int(os.environ.get("MESHDMP_BENCH_ROUNDS", "1")))


if __name__ == "__main__":
    if "--json" in sys.argv:
        print(json.dumps(measure()))
    else:
        base = Path(sys.argv[sys.argv.index("--baseline") + 1]).resolve() if "--baseline" in sys.argv else None
        main(base, int(os.environ.get("MESHDMP_BENCH_ROUNDS", "3")))
