"""The exact log map (issue 12) beside a previous commit, in one run.

``python tests/benchmarks/bench_exact_log.py --baseline DIR`` measures this tree and
the meshdmp package in ``DIR`` (a worktree of the previous commit; its ``meshdmp``
comes first on ``PYTHONPATH`` in a child process, the same interpreter and
dependencies), alternating them, and prints one table:

* **first log to a new centre** on the paper's 24k torus: ``mesh.log(y, g)`` for a
  centre never seen (cache miss: build at the default working radius + one query),
  ``y`` 2-5 % of the diagonal away; median of 5 centres, as CPU time of the process
  (the build is single-threaded on both sides; on a shared machine the wall time of
  one child swings with the others' load) and as wall time;
* **warm log**: ``mesh.log(y, g)`` from Python, median over 400 points inside faces
  within 8 % of the diagonal of one centre, after a first pass; on every mesh of
  the accuracy table;
* **rollout**: the 15,001-step (15 s at 1 kHz) fixed-centre rollout of a figure-8
  learned on the plane, on the 24k torus, compiled loop, warm (median of 3);
* **whole-mesh build** on the 24k torus (``mesh.cache.get(g, inf)``, the local
  builds' structure over the whole mesh) beside pygeodesic's exact MMP distance
  field from one vertex over the whole mesh (the paper's Table I baseline).

``--json`` measures only this process' meshdmp and prints JSON (the child's mode).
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
from benchutil import first_log_seconds  # noqa: E402

ROOT = HERE.parents[2]
SHARED = Path(os.environ.get("MESHDMP_SHARED_MESHES", ROOT.parent / "shared" / "meshes"))
WARM_MESHES = (
    ("small/paper_bunny_simple", "small/paper_bunny_simple.off", False),
    ("small/igl_bunny", "small/igl_bunny.off", False),
    ("small/c3d_spot", "small/c3d_spot.obj", False),
    ("bench/c3d_stanford-bunny", "bench/c3d_stanford-bunny.obj", False),
    ("bench/noether_raw_mesh (repaired)", "bench/noether_raw_mesh.ply", True),
    ("torus 48x24", "builtin:torus", False),
    ("icosphere", "builtin:sphere", False),
    ("paper torus 24k", "bench/paper_torus.off", False),
)


def _load(spec, repair):
    from meshdmp import load_mesh, surfaces

    if spec == "builtin:torus":
        return surfaces.torus(n_major=48, n_minor=24)
    if spec == "builtin:sphere":
        return surfaces.sphere()
    return load_mesh(SHARED / spec, repair=repair)


def _centre(mesh, rng):
    f = int(rng.integers(len(mesh.faces)))
    b = np.clip(rng.dirichlet(np.ones(3)), 0.05, None)
    return mesh.point(f, b / b.sum())


def _points_near(mesh, g, lo, hi, n, rng):
    """Points inside faces whose centroids are ``lo..hi`` (share of the diagonal) from ``g``."""
    d = np.linalg.norm(mesh.face_centroids - g.position, axis=1) / mesh.diagonal
    faces = np.flatnonzero((d > lo) & (d < hi))
    faces = faces[faces != g.face]
    out = []
    for f in rng.choice(faces, size=min(n, len(faces)), replace=False):
        b = np.clip(rng.dirichlet(np.ones(3)), 0.05, None)
        out.append(mesh.point(int(f), b / b.sum()))
    return out


def new_centres(torus, rng, n=5):
    """``n`` pairs ``(g, y)`` of random centres and points 2-5 % of the diagonal from them,
    after a first log towards another centre (the kernels compiled or loaded)."""
    g0 = _centre(torus, rng)
    torus.log(_points_near(torus, g0, 0.02, 0.05, 1, rng)[0], g0)
    pairs = []
    for _ in range(n):
        g = _centre(torus, rng)
        pairs.append((g, _points_near(torus, g, 0.02, 0.05, 1, rng)[0]))
    return pairs


def measure() -> dict:
    import meshdmp
    from meshdmp import MeshDMP, surfaces

    rng = np.random.default_rng(2235)
    out = {"meshdmp": str(Path(meshdmp.__file__).parent), "warm": {}}
    torus = _load("bench/paper_torus.off", False)
    first, first_cpu = first_log_seconds(torus, new_centres(torus, rng))
    out["first_log_torus"] = float(np.median(first))
    out["first_log_torus_cpu"] = float(np.median(first_cpu))
    for label, spec, repair in WARM_MESHES:
        mesh = torus if spec == "bench/paper_torus.off" else _load(spec, repair)
        g = _centre(mesh, rng)
        ys = _points_near(mesh, g, 0.0, 0.08, 400, rng)
        for y in ys:
            mesh.log(y, g)
        ts = []
        for y in ys:
            t = time.perf_counter()
            mesh.log(y, g)
            ts.append(time.perf_counter() - t)
        out["warm"][label] = float(np.median(ts))
    # rollout, as in bench_rollout.py
    plane = surfaces.plane()
    t_demo, X = surfaces.figure8_demo(plane, amplitude=0.5, dt=0.004)
    skill = MeshDMP(n_basis=20, alpha=22.0).fit(plane, t_demo, X)
    p = torus.project([3.0, 0.0, 0.0])
    g = torus.point(p.face, [0.3, 0.45, 0.25])
    n = torus.normal(g)
    u = np.array([0.0, 1.0, 0.0]) - n[1] * n
    start = torus.exp(g, 0.5 * u / np.linalg.norm(u))
    skill.rollout(torus, start=start, centre=g, duration=0.05, dt=0.001)
    roll = []
    for _ in range(3):
        t = time.perf_counter()
        traj = skill.rollout(torus, start=start, centre=g, duration=15.0, dt=0.001)
        roll.append(time.perf_counter() - t)
    assert len(traj.t) == 15001 and np.isfinite(traj.positions).all()
    out["rollout_15k"] = float(np.median(roll))
    # whole-mesh build beside pygeodesic's whole mesh
    from meshdmp.geodesic import build_structure

    g = _centre(torus, rng)
    t = time.perf_counter()
    build_structure(torus, g, np.inf)
    out["whole_build_torus"] = time.perf_counter() - t
    import pygeodesic.geodesic as geodesic

    algo = geodesic.PyGeodesicAlgorithmExact(np.asarray(torus.vertices), np.asarray(torus.faces, dtype=np.int32))
    t = time.perf_counter()
    algo.geodesicDistances(np.array([int(torus.faces[g.face, 0])], dtype=np.int32), None)
    out["pygeodesic_whole_torus"] = time.perf_counter() - t
    return out


def _run(tree: Path | None) -> dict:
    env = dict(os.environ)
    if tree is not None:
        env["PYTHONPATH"] = str(tree) + os.pathsep + env.get("PYTHONPATH", "")
    res = subprocess.run([sys.executable, str(HERE), "--json"], env=env, capture_output=True, text=True, timeout=3000)
    if res.returncode != 0:
        raise RuntimeError(res.stderr[-3000:])
    return json.loads(res.stdout.strip().splitlines()[-1])


def _us(x):
    return f"{x * 1e6:.1f} us"


def _ms(x):
    return f"{x * 1e3:.1f} ms" if x < 0.1 else f"{x * 1e3:.0f} ms" if x < 10 else f"{x:.1f} s"


def main(baseline: Path, rounds: int = 3) -> None:
    runs = {"new": [], "old": []}
    for _ in range(rounds):  # alternate: the machine's drift hits both alike
        runs["old"].append(_run(baseline))
        runs["new"].append(_run(None))
    assert Path(runs["old"][0]["meshdmp"]).resolve() == (baseline / "meshdmp").resolve(), runs["old"][0]["meshdmp"]

    def med(side, key, sub=None):
        vals = [r[key][sub] if sub else r[key] for r in runs[side]]
        return float(np.median(vals))

    rows = [
        ("first `mesh.log` to a new centre, 24k torus (build at the working radius + 1 query), CPU time",
         "first_log_torus_cpu", None, _ms, "<= 1.5x"),
        ("the same, wall time", "first_log_torus", None, _ms, ""),
        ("15,001-step fixed-centre rollout, 24k torus (compiled, warm)", "rollout_15k", None, _ms, "<= 1x"),
        ("whole-mesh build, 24k torus: this structure over the whole mesh", "whole_build_torus", None, _ms, ""),
    ]
    print(f"| measure | previous ({baseline.name}) | this tree | ratio | bound |")
    print("|---|---|---|---|---|")
    for label, key, sub, fmt, bound in rows:
        a, b = med("old", key, sub), med("new", key, sub)
        print(f"| {label} | {fmt(a)} | {fmt(b)} | {b / a:.2f}x | {bound} |")
    for label in runs["new"][0]["warm"]:
        a, b = med("old", "warm", label), med("new", "warm", label)
        print(f"| warm `mesh.log` median, {label} | {_us(a)} | {_us(b)} | {b / a:.2f}x | <= 15 us |")
    a = med("new", "pygeodesic_whole_torus")
    print(f"| pygeodesic exact MMP, one vertex source, whole 24k torus (Table I baseline) | "
          f"{_ms(med('old', 'pygeodesic_whole_torus'))} | {_ms(a)} | | |")
    print(f"\nmedian of {rounds} alternating runs per side; first log: median of 5 centres (the same on both sides), "
          "CPU time of the process (single-threaded build) and wall time; warm: median of 400 "
          "points within 8 % of the diagonal; local builds (first log) use the default working radius "
          "(0.1 x diagonal), the whole-mesh rows cover every face.")


if __name__ == "__main__":
    if "--json" in sys.argv:
        print(json.dumps(measure()))
    else:
        i = sys.argv.index("--baseline")
        main(Path(sys.argv[i + 1]).resolve())
