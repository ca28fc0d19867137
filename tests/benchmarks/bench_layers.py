"""The core's speed side by side with another tree of the project (issue 11: "unchanged within
noise vs the previous commit"): fit, plan and the 15k-step rollout, each tree in its own process.

The other tree is a checked-out, set-up copy of the previous commit (``make setup`` there: its
own ``.venv``), named by ``MESHDMP_BENCH_BASE`` (its root folder), or as the first argument
when this file is run as a script::

    MESHDMP_BENCH_BASE=/path/to/base .venv/bin/python -m pytest -q -s tests/benchmarks/bench_layers.py
    .venv/bin/python tests/benchmarks/bench_layers.py /path/to/base

Without one, only this tree is measured (and said so).  Each tree runs this file as a child
(``--child``) with its own interpreter and working directory, so it imports its own
``meshdmp``; the children alternate (base, this, base, this, ...: ``MESHDMP_BENCH_ROUNDS``,
default 6) so that drift of the shared machine hits both.  A child first runs every case once
(numba compilation, geodesic structures built and cached), then times it
``MESHDMP_BENCH_REPEAT`` times (default 5) and keeps the fastest run, the one least disturbed
by the other processes of a shared machine (the work is deterministic).  The figures are the
process's CPU time (``time.process_time``; every case runs on one thread), which a loaded
machine disturbs far less than the wall clock; what remains is mostly per process (a process
that shares its core with a busy neighbour runs slower throughout: up to 2x on this machine),
hence several rounds and medians.  The table gives the
median over rounds per tree, their ratio, and the spread of the ratio round by round.

Cases (public API only, so that both trees run them):

* **fit, fender ellipse**: ``MeshDMP(20, alpha=10).fit`` on the built-in fender, one period of
  the ellipse (2,500 samples, the demo's skill);
* **fit, kinesthetic figure-8**: 10 s of a jittered, noisy 1 kHz recording on the panel
  (:func:`meshdmp.surfaces.figure8_recording`; resampling, period search, smoothing);
* **plan, fender**: what the planning service does for a 15 s plan at 1 kHz: the rollout from
  a start around a centre, smooth normals, tool orientation, motion peaks;
* **rollout 15k, torus**: 15 s at 1 kHz (15,001 samples) on the paper's 24k torus
  (``../shared/meshes/bench/paper_torus.off``; the built-in torus when absent), fixed centre,
  the compiled loop, as in ``bench_rollout.py``;
* **rollout 15k, moving centre**: the same with the centre moving along the outer equator.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve()
ROOT = HERE.parents[2]
REPEAT = max(1, int(os.environ.get("MESHDMP_BENCH_REPEAT", "5")))
ROUNDS = max(1, int(os.environ.get("MESHDMP_BENCH_ROUNDS", "6")))
SHARED = Path(os.environ.get("MESHDMP_SHARED_MESHES", ROOT.parent / "shared" / "meshes"))
DT = 0.001


# ------------------------------------------------------------------ child: one tree
def _cases():
    """(name, callable) of every case, set up (meshes built, skills fitted)."""
    from meshdmp import MeshDMP, load_mesh, surfaces
    from meshdmp.limits import motion_peaks
    from meshdmp.orientation import tool_orientation

    fender = surfaces.builtin("fender")
    t_e, X_e = surfaces.fender_ellipse_demo(fender)
    panel = surfaces.builtin("panel")
    t_k, X_k, _ = surfaces.figure8_recording(panel, duration=10.0, jitter=0.2, noise=2e-4)
    ellipse = MeshDMP(n_basis=20, alpha=10.0).fit(fender, t_e, X_e)
    start = fender.project(X_e[0] + 0.3 * (X_e[0] - ellipse.centre_))

    def plan():
        tr = ellipse.rollout(fender, start=start, centre=ellipse.centre_, duration=15.0, dt=DT)
        normals = fender.smooth_normals(tr.faces, tr.bary)
        tool = tool_orientation(tr.positions, normals, DT, warm_up=int(round(ellipse.period_ / DT)))
        motion_peaks(tr.t, tr.positions, tool.quaternions, tr.velocities)

    path = SHARED / "bench" / "paper_torus.off"
    big = path.is_file()
    # the paper's torus has its axis along y, the built-in one along z; both outer radius 3
    torus = load_mesh(path) if big else surfaces.torus(R=2.0, r=1.0)
    plane = surfaces.plane()
    t8, X8 = surfaces.figure8_demo(plane, amplitude=0.5, dt=0.004)
    eight = MeshDMP(n_basis=20, alpha=22.0).fit(plane, t8, X8)

    def equator(a):  # (n, 3) points of the outer equator at angles a (rad)
        c, s, z = 3.0 * np.cos(a), 3.0 * np.sin(a), np.zeros_like(a)
        return np.column_stack([c, z, s] if big else [c, s, z])

    p = torus.project(equator(np.zeros(1))[0])
    g = torus.point(p.face, [0.3, 0.45, 0.25])  # inside a face, as bench_rollout.py
    n = torus.normal(g)
    axis = np.array([0.0, 1.0, 0.0]) if big else np.array([0.0, 0.0, 1.0])
    u = axis - (axis @ n) * n
    y0 = torus.exp(g, 0.5 * u / np.linalg.norm(u))

    def moving(t):  # 10 degrees of the equator in 15 s
        return equator(np.radians(10.0) * np.atleast_1d(np.asarray(t, dtype=float)) / 15.0).reshape(-1, 3)

    return [
        ("fit, fender ellipse (2,500 samples)", lambda: MeshDMP(n_basis=20, alpha=10.0).fit(fender, t_e, X_e)),
        ("fit, kinesthetic figure-8 (10 s at 1 kHz, panel)", lambda: MeshDMP().fit(panel, t_k, X_k)),
        ("plan, fender, 15 s at 1 kHz (rollout, normals, orientation, peaks)", plan),
        (f"rollout 15k, {'paper torus 24k' if big else 'built-in torus'}, fixed centre",
         lambda: eight.rollout(torus, start=y0, centre=g, duration=15.0, dt=DT)),
        (f"rollout 15k, {'paper torus 24k' if big else 'built-in torus'}, moving centre",
         lambda: eight.rollout(torus, start=y0, centre=moving, duration=15.0, dt=DT)),
    ]


def child() -> None:
    out = {}
    for name, fn in _cases():
        fn()  # compile, build and cache the structures
        times = []
        for _ in range(REPEAT):
            t0 = time.process_time()
            fn()
            times.append(time.process_time() - t0)
        out[name] = min(times)
    print("RESULT " + json.dumps(out), flush=True)


# ------------------------------------------------------------------ the compiled loop, one process
def loop_ab(base: Path, n_pairs: int = 20) -> tuple[float, float] | None:
    """The compiled loop of this tree against the base tree's ``meshdmp/_rollout_fast.py``
    (loaded beside it in this process, on this tree's kernels) on the same 15,001 steps
    (fixed centre on the paper's torus or the built-in one): ``(this, base)`` median CPU
    seconds over ``n_pairs`` alternating pairs; ``None`` when the base's loop does not take
    the 35 positional arguments it took before issue 11 (the trajectories must be equal)."""
    import importlib.util

    from meshdmp import MeshDMP, load_mesh, surfaces
    from meshdmp import _rollout_fast
    from meshdmp import dmp as D
    from meshdmp.geodesic import pack
    from meshdmp.moving import CentreTrack

    spec = importlib.util.spec_from_file_location("meshdmp._rollout_base", base / "meshdmp" / "_rollout_fast.py")
    if spec is None or spec.loader is None:
        return None
    old = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = old
    spec.loader.exec_module(old)
    path = SHARED / "bench" / "paper_torus.off"
    M = load_mesh(path) if path.is_file() else surfaces.torus(R=2.0, r=1.0)
    plane = surfaces.plane()
    skill = MeshDMP(n_basis=20, alpha=22.0).fit(plane, *surfaces.figure8_demo(plane, amplitude=0.5, dt=0.004))
    p = M.project([3.0, 0.0, 0.0])
    g = M.point(p.face, [0.3, 0.45, 0.25])
    y0 = M.exp(g, [0.0, 0.3, 0.3])
    n = 15_001
    track = CentreTrack.create(M, skill, g, n, DT, start=y0)
    init = D.initial_state(M, track, y0, None, demo_start=skill.start_, start_velocity=skill.start_velocity_,
                           reference_phase=skill.reference_phase_, initial_velocity=skill.initial_velocity_,
                           axis=skill.axis_, reference_radius=skill.reference_radius_)
    dyn, omega = skill.dynamics, 2 * np.pi / skill.period_
    structs = [M.cache.get(c, track.radius) for c in track.centres]
    W, cov = pack(structs), np.stack([x.covered for x in structs])
    af, ap = np.array([g.face], dtype=np.int64), np.array([g.position])
    aos, off, frames = np.zeros(n, dtype=np.int64), np.zeros((n, 3)), np.stack([init.E])
    consts = (dyn.weights, dyn.centres, float(dyn.width), dyn.alpha, dyn.beta, omega, DT, float(init.r),
              float(init.phase), False)

    def state():
        z = init.z.copy()
        return (0, int(init.y.face), init.y.bary.copy(), init.y.position.copy(), z, z / np.linalg.norm(z), False)

    def buffers():
        return (np.empty((n, 3)), np.empty((n, 3)), np.empty(n, dtype=np.int64), np.empty((n, 3)),
                np.zeros(n, dtype=bool))

    def this():
        out = _rollout_fast.RolloutBuffers(*buffers())
        _rollout_fast.integrate(_rollout_fast.mesh_arrays(M), _rollout_fast.CentreArrays(W, cov, af, ap, aos, off, frames), _rollout_fast.LoopConstants(*consts),
                     _rollout_fast.LoopState(*state()), out)
        return out.positions

    def before():
        out = buffers()
        old.integrate(M.vertices, M.faces, M.face_normals, M.adjacency, M.face_frames, M.face_coords, W, cov, af,
                      ap, aos, off, frames, *consts, *state(), *out)
        return out[0]

    try:
        if not np.array_equal(this(), before()):
            return None
    except Exception:  # another signature: not the loop this comparison is for
        return None
    times: dict[str, list[float]] = {"this": [], "base": []}
    for i in range(n_pairs):
        for name, fn in ((("this", this), ("base", before)) if i % 2 else (("base", before), ("this", this))):
            t0 = time.process_time()
            fn()
            times[name].append(time.process_time() - t0)
    return statistics.median(times["this"]), statistics.median(times["base"])


# ------------------------------------------------------------------ parent: both trees
def _run_tree(root: Path) -> dict[str, float]:
    py = root / ".venv" / "bin" / "python"
    env = dict(os.environ, MESHDMP_SHARED_MESHES=str(SHARED), PYTHONPATH=str(root))
    res = subprocess.run([str(py), str(HERE), "--child"], cwd=root, env=env, capture_output=True, text=True,
                         timeout=1800)
    if res.returncode != 0:
        raise RuntimeError(f"the benchmark child in {root} failed:\n{res.stderr[-3000:]}")
    line = [ln for ln in res.stdout.splitlines() if ln.startswith("RESULT ")][-1]
    return json.loads(line[len("RESULT "):])


def _fmt(s: float) -> str:
    return f"{s:.2f} s" if s >= 1.0 else f"{s * 1e3:.1f} ms"


def compare(base: Path | None) -> list[list[str]]:
    """Run both trees ``ROUNDS`` times, alternating; print the table and return its rows."""
    sys.path.insert(0, str(HERE.parent))
    from benchutil import print_table

    this: list[dict[str, float]] = []
    other: list[dict[str, float]] = []
    for _ in range(ROUNDS):
        if base is not None:
            other.append(_run_tree(base))
        this.append(_run_tree(ROOT))
    rows = []
    for name in this[0]:
        a = statistics.median(r[name] for r in this)
        if base is None:
            rows.append([name, _fmt(a), "-", "-", "-"])
            continue
        b = statistics.median(r[name] for r in other)
        ratios = [x[name] / y[name] for x, y in zip(this, other)]
        rows.append([name, _fmt(a), _fmt(b), f"{a / b:.3f}", f"{min(ratios):.3f}-{max(ratios):.3f}"])
    print_table(
        "core speed, this tree vs the base tree (each in its own process)",
        ["case", f"this tree ({ROOT.name})", f"base ({base.name if base else 'none given'})",
         "ratio this / base (medians)", "ratio, round by round (min-max)"],
        rows,
        notes=[f"{ROUNDS} rounds, trees alternating; each figure the CPU time of the fastest of {REPEAT} runs "
               "after a warm-up run (compilation, structures cached), median over rounds. Ratio < 1: this tree "
               "is faster.",
               "base: MESHDMP_BENCH_BASE=" + (str(base) if base else "(unset: only this tree measured)")],
    )
    if base is not None:
        ab = loop_ab(base)
        if ab is None:
            print("compiled loop, one process: the base tree's loop is not the 35-argument one (not compared)")
        else:
            print_table("the compiled loop alone, both in this process (15,001 steps, same inputs, equal output)",
                        ["loop", "CPU time (median of 20)", "ratio"],
                        [["this tree: 5 structured arguments", _fmt(ab[0]), f"{ab[0] / ab[1]:.3f}"],
                         ["base tree: 35 positional arguments", _fmt(ab[1]), "1.000"]])
    return rows


def test_bench_layers():
    env = os.environ.get("MESHDMP_BENCH_BASE")
    rows = compare(Path(env).resolve() if env else None)
    assert rows and all(r[1] != "-" for r in rows)


if __name__ == "__main__":
    if sys.argv[1:2] == ["--child"]:
        child()
    else:
        compare(Path(sys.argv[1]).resolve() if len(sys.argv) > 1 else None)
