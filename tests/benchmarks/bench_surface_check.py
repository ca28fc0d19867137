"""The bridge's off-surface check and play-out tick, this tree vs a baseline tree, same run.

What is timed (the same script in each tree's own interpreter):

* **distance**: :class:`~meshdmp.clearance.SurfaceDistance` ``.distance(x, tol)`` per
  point, 2,000 points scattered about the Stanford bunny (``../shared/meshes/bench``;
  the built-in sphere without it), ``tol`` = 0.2 % of the diagonal as the bridge uses it;
* **chunk**: the bridge's ingest (:class:`~meshdmp.client.bridge.Ingest` ``.chunk``:
  decode + every set-point check, the surface check included) per chunk of 10
  set-points of a 1 kHz circle on the built-in unit sphere, with the mesh and without
  it (the checks without the surface one: the share of the surface check);
* **tick**: :class:`~meshdmp.client.bridge.Playout` ``.tick`` per 1 ms tick, the same
  circle (turning about z) played to its end without a robot (interpolation, slerp, the
  watchdog, the stop ramp), with the set-points played and the outcome as a check.

The baseline is another checkout with its own ``.venv`` named by ``MESHDMP_BASELINE``
(e.g. the commit before a change: ``git worktree add /tmp/base <commit> && make -C /tmp/base
setup``); without it only this tree is measured.  The distances of both trees are
compared, so the table also says whether the results stayed equal.  Each time is the best of
5 repetitions in a run, and the best of 3 runs with the trees alternating.

Run: ``MESHDMP_BASELINE=/path/to/base .venv/bin/python -m pytest -q -s
tests/benchmarks/bench_surface_check.py``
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
ROUNDS = 3
BUNNY = HERE.parents[2].parent / "shared" / "meshes" / "bench" / "c3d_stanford-bunny.obj"


def _measure(out_dir: Path) -> dict:
    """The measurement, run inside one tree's interpreter (its own meshdmp)."""
    from meshdmp import load_mesh, surfaces
    from meshdmp.clearance import SurfaceDistance
    from meshdmp.client.bridge import BridgeConfig, BridgeReport, Ingest, Playout
    from meshdmp.protocol import setpoints

    res: dict = {"meshdmp": str(Path(sys.modules["meshdmp"].__file__).parent)}
    mesh = load_mesh(BUNNY) if BUNNY.is_file() else surfaces.builtin("sphere")
    rng = np.random.default_rng(2235)
    X = np.asarray(mesh.vertices)[rng.integers(0, len(mesh.vertices), 2000)]
    X = X + rng.normal(scale=1.5e-3 * mesh.diagonal, size=X.shape)
    tol = 2e-3 * mesh.diagonal
    t0 = time.perf_counter()
    sd = SurfaceDistance(mesh.vertices, mesh.faces)
    res["build_s"] = time.perf_counter() - t0
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        d = np.array([sd.distance(x, tol) for x in X])
        times.append((time.perf_counter() - t0) / len(X))
    res.update(mesh=f"{mesh.name}, {len(mesh.faces)} faces", distance_s=float(min(times)),
               n_within=int(np.isfinite(d).sum()), n_points=len(X))
    np.save(out_dir / "distances.npy", d)

    sphere = surfaces.builtin("sphere")
    n, w = 3000, 0.5
    t = np.arange(n) * 1e-3
    P = np.stack([np.cos(w * t), np.sin(w * t), 0 * t], 1)
    V = np.stack([-w * np.sin(w * t), w * np.cos(w * t), 0 * t], 1)
    rec = setpoints.setpoint_records(0, np.round(t * 1e9).astype(np.int64), P,
                              np.tile([0.0, 0, 0, 1.0], (n, 1)), -P, V, last=True)
    chunks = [setpoints.encode_chunk(rec[s:s + 10]) for s in range(0, n, 10)]
    for name, m in (("chunk_mesh_s", sphere), ("chunk_none_s", None)):
        best = []
        for _ in range(3):
            ing = Ingest(BridgeConfig(), __import__("collections").deque(), m)
            t0 = time.perf_counter()
            for c in chunks:
                ing.chunk(c, 0.0)
            best.append((time.perf_counter() - t0) / len(chunks))
        res[name] = float(min(best))
        res[name.replace("_s", "_accepted")] = ing.validator.accepted

    q = np.stack([0 * t, 0 * t, np.sin(w * t / 2), np.cos(w * t / 2)], 1)
    rec = setpoints.setpoint_records(0, np.round(t * 1e9).astype(np.int64), P, q, -P, V, last=True)
    ticks = []
    for _ in range(3):
        box = __import__("collections").deque()
        ing = Ingest(BridgeConfig(), box, None)
        for s in range(0, n, 10):
            ing.chunk(setpoints.encode_chunk(rec[s:s + 10]), 0.0)
        pl = Playout(BridgeConfig(), box, ing, None, BridgeReport("bench"))
        pl.t_start = 0.0
        k = 0
        t0 = time.perf_counter()
        while pl.state != "done" and k < 2 * n:
            pl.tick(k * 1e-3)
            k += 1
        ticks.append((time.perf_counter() - t0) / k)
    res.update(tick_s=float(min(ticks)), tick_played=pl.r.played, tick_outcome=pl.r.outcome)
    return res


def _run(python: str, cwd: str, out_dir: Path) -> dict:
    out_dir.mkdir(parents=True, exist_ok=True)
    r = subprocess.run([python, str(HERE), str(out_dir)], cwd=cwd, capture_output=True,
                       text=True, timeout=900)
    if r.returncode != 0:
        raise RuntimeError(f"{python} failed:\n{r.stdout}\n{r.stderr}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_bench_surface_check(tmp_path):
    from benchutil import fmt_ratio, fmt_time, print_table

    trees = [("this tree", sys.executable, str(HERE.parents[2]))]
    base = os.environ.get("MESHDMP_BASELINE")
    if base:
        trees.insert(0, ("baseline " + base, str(Path(base) / ".venv" / "bin" / "python"), base))
    # the trees alternate, ROUNDS times, and each keeps its best round (the machine is shared:
    # its load changes between two runs; the minimum is the least disturbed one)
    runs: dict[int, list[dict]] = {i: [] for i in range(len(trees))}
    for _ in range(ROUNDS):
        for i, (_, py, cwd) in enumerate(trees):
            runs[i].append(_run(py, cwd, tmp_path / str(i)))
    results = []
    for i, (name, _, _) in enumerate(trees):
        best = dict(runs[i][0])
        for key in ("build_s", "distance_s", "chunk_mesh_s", "chunk_none_s", "tick_s"):
            best[key] = min(r[key] for r in runs[i])
        results.append((name, best, tmp_path / str(i)))
    rows = []
    for name, r, _ in results:
        rows.append([name, r["mesh"], fmt_time(r["build_s"]), fmt_time(r["distance_s"]),
                     fmt_time(r["chunk_mesh_s"]), fmt_time(r["chunk_none_s"]),
                     f"{r['chunk_mesh_accepted']}/{r['chunk_none_accepted']}", fmt_time(r["tick_s"]),
                     f"{r['tick_played']} {r['tick_outcome']}"])
    notes = [f"{results[0][1]['n_within']} of {results[0][1]['n_points']} points within tol"]
    if len(results) == 2:
        (_, b, bdir), (_, c, cdir) = results
        db, dc = np.load(bdir / "distances.npy"), np.load(cdir / "distances.npy")
        same_inf = bool((np.isinf(db) == np.isinf(dc)).all())
        fin = np.isfinite(db) & np.isfinite(dc)
        diff = float(np.abs(db[fin] - dc[fin]).max()) if fin.any() else 0.0
        notes += [f"this tree / baseline: distance {fmt_ratio(c['distance_s'] / b['distance_s'])}, "
                  f"chunk with mesh {fmt_ratio(c['chunk_mesh_s'] / b['chunk_mesh_s'])}, "
                  f"tick {fmt_ratio(c['tick_s'] / b['tick_s'])}",
                  f"results: same points beyond tol {same_inf}, largest distance difference "
                  f"{diff:.2e} m"]
    print_table("bridge: SurfaceDistance per point, ingest per 10-set-point chunk, play-out "
                "per tick", ["tree", "mesh", "build", "distance / point", "chunk (sphere mesh)",
                             "chunk (no mesh)", "accepted", "tick", "played"], rows, notes)


if __name__ == "__main__":
    print(json.dumps(_measure(Path(sys.argv[1]))))
