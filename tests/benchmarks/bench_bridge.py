"""Robot side: 1 kHz loop timing, per-set-point checks, recorder cost, orientation, clearance.

Each table prints its baseline measured in the same run:

* **loop**: the bridge's control loop (play-out + simulated robot + recorder) vs a
  bare sleep-then-spin loop on the same machine (DESIGN-NOTES: sleep-then-spin is
  ~1 us late on an idle machine; the machine is shared, so compare the two rows);
* **surface check**: :class:`~meshdmp.clearance.SurfaceDistance` vs
  ``Mesh.project`` (trimesh closest point), per set-point;
* **recorder**: ``record_setpoints`` as seen by the 1 kHz loop (a deque append)
  vs building + ``json.dumps`` of the same message (what the writer thread does);
* **orientation**: 15,000 set-points, compiled kernel vs the readable reference;
* **clearance**: one tool-body check per sample vs one fcl collision query.
"""

from __future__ import annotations

import json
import threading
import time

import numpy as np
import pytest

from benchutil import SHARED_MESHES, fmt_time, print_table

DT = 1e-3


def _bare_loop(n: int, spin: float = 0.0003) -> np.ndarray:
    lat = np.empty(n)
    t0 = time.perf_counter()
    for k in range(n):
        d = t0 + k * DT
        now = time.perf_counter()
        if d - now > spin:
            time.sleep(d - now - spin)
        while time.perf_counter() < d:
            pass
        lat[k] = time.perf_counter() - d
    return lat


def _circle(n):
    from meshdmp.protocol import setpoints

    t = np.arange(n) * DT
    w = np.pi
    P = np.stack([0.05 * np.cos(w * t), 0.05 * np.sin(w * t), 0 * t], 1)
    V = np.stack([-0.05 * w * np.sin(w * t), 0.05 * w * np.cos(w * t), 0 * t], 1)
    return setpoints.setpoint_records(0, np.round(t * 1e9).astype(np.int64), P,
                               np.tile([1.0, 0, 0, 0], (n, 1)), np.tile([0, 0, 1.0], (n, 1)), V,
                               last=True)


def test_bench_loop_timing(tmp_path):
    from meshdmp.client.bridge import Bridge, BridgeConfig
    from meshdmp.protocol import setpoints
    from meshdmp.protocol.recording import Recorder
    from meshdmp.client.robot import SimulatedImpedanceRobot

    n = 3000
    rec = _circle(n)
    bare = _bare_loop(n)
    recorder = Recorder(tmp_path / "bench.mcap")
    b = Bridge(None, "bench", SimulatedImpedanceRobot(), recorder, config=BridgeConfig())
    b.start()

    def feed():
        t0 = time.perf_counter()
        for s in range(0, n, 10):
            while time.perf_counter() < t0 + s * DT:
                time.sleep(0.0005)
            b.feed_chunk(setpoints.encode_chunk(rec[s:s + 10]))

    th = threading.Thread(target=feed)
    th.start()
    b.wait(30)
    th.join()
    report = b.close()
    recorder.close()
    lat = np.asarray(b._lateness)
    rows = []
    for name, x in (("bare sleep-then-spin loop (baseline)", bare),
                    ("bridge: play-out + sim robot + recorder", lat)):
        p = np.percentile(x, [50, 99])
        rows.append([name, len(x), fmt_time(p[0]), fmt_time(p[1]), fmt_time(x.max()),
                     f"{(x > DT).mean() * 100:.1f} %"])
    print_table("1 kHz loop lateness", ["loop", "ticks", "p50", "p99", "max", "> 1 ms late"], rows,
                [f"bridge outcome: {report.outcome}; {report.played} set-points played; "
                 f"recorder wrote {recorder.stats.written} messages, dropped {recorder.stats.dropped}"])


def test_bench_surface_check():
    from meshdmp import load_mesh, surfaces
    from meshdmp.clearance import SurfaceDistance

    path = SHARED_MESHES / "bench" / "c3d_stanford-bunny.obj"
    mesh = load_mesh(path) if path.is_file() else surfaces.builtin("sphere")
    rng = np.random.default_rng(2235)
    X = np.asarray(mesh.vertices)[rng.integers(0, len(mesh.vertices), 300)]
    X = X + rng.normal(scale=1e-3 * mesh.diagonal, size=X.shape)
    sd = SurfaceDistance(mesh.vertices, mesh.faces)
    tol = 2e-3 * mesh.diagonal
    t0 = time.perf_counter()
    for x in X:
        sd.distance(x, tol)
    t_sd = (time.perf_counter() - t0) / len(X)
    mesh.project(X[0])
    t0 = time.perf_counter()
    for x in X[:100]:
        try:
            mesh.project(x)
        except Exception:
            pass
    t_pr = (time.perf_counter() - t0) / 100
    print_table(f"surface check per set-point ({mesh.name}, {len(mesh.faces)} faces)",
                ["method", "per set-point", "set-points per 1 ms tick"],
                [["Mesh.project (trimesh closest point, baseline)", fmt_time(t_pr), f"{1e-3 / t_pr:.2f}"],
                 ["SurfaceDistance (bounding-box tree, compiled)", fmt_time(t_sd), f"{1e-3 / t_sd:.1f}"]])


def test_bench_recorder(tmp_path):
    from meshdmp.protocol.recording import Recorder
    from meshdmp.protocol.recording_messages import pose_in_frame

    n = 20000
    rec = Recorder(tmp_path / "r.mcap")
    p, q = np.array([0.1, 0.2, 0.3]), np.array([0.0, 0.0, 0.0, 1.0])
    t0 = time.perf_counter()
    for k in range(n):
        rec.record_setpoints(k * DT, p, q)
    t_put = (time.perf_counter() - t0) / n
    t0 = time.perf_counter()
    path = rec.close()
    t_drain = time.perf_counter() - t0
    full = Recorder(tmp_path / "full.mcap", queue_size=10)  # the writer is behind: drops
    t0 = time.perf_counter()
    for k in range(n):
        full.record_setpoints(k * DT, p, q)
    t_full = (time.perf_counter() - t0) / n
    full.close()
    t0 = time.perf_counter()
    for k in range(2000):
        json.dumps(pose_in_frame(k, p, q), separators=(",", ":")).encode()
    t_json = (time.perf_counter() - t0) / 2000
    print_table("recorder", ["what", "per message"],
                [["build + json.dumps one PoseInFrame (baseline: writer-thread work)", fmt_time(t_json)],
                 ["record_setpoints() in the caller (enqueue)", fmt_time(t_put)],
                 ["record_setpoints() into a full queue (dropped and counted; "
                  "tests/unit/test_recording.py)", fmt_time(t_full)],
                 ["writer thread, end to end (incl. MCAP chunks)",
                  fmt_time((t_drain + t_put * n) / n)]],
                [f"{n} messages, {path.stat().st_size / 2**20:.2f} MiB, dropped {rec.stats.dropped}"])


def test_bench_orientation():
    from meshdmp.orientation import OrientationFilter

    rng = np.random.default_rng(1)
    n = 15000
    N = np.cumsum(rng.normal(scale=0.01, size=(n, 3)), axis=0) + [0, 0, 1.0]
    OrientationFilter(DT).update(N[:10])
    t0 = time.perf_counter()
    OrientationFilter(DT).update(N)
    t_fast = time.perf_counter() - t0
    m = 1500
    t0 = time.perf_counter()
    OrientationFilter(DT).update(N[:m], reference=True)
    t_ref = (time.perf_counter() - t0) * n / m
    print_table("orientation set-points, 15,000 samples", ["implementation", "time"],
                [["reference (numpy + scipy Slerp; 1,500 samples x 10, baseline)", fmt_time(t_ref)],
                 ["compiled kernel", fmt_time(t_fast)]])


def test_bench_clearance():
    import fcl

    from meshdmp import surfaces
    from meshdmp.clearance import check_plan

    mesh = surfaces.builtin("paper_surface")
    rng = np.random.default_rng(3)
    idx = rng.integers(0, len(mesh.faces), 500)
    P = np.asarray(mesh.face_centroids)[idx]
    Nn = np.asarray(mesh.face_normals)[idx]
    t0 = time.perf_counter()
    rep = check_plan(mesh, positions=P, normals=Nn, allow_gouging=True, allow_collisions=True)
    t_plan = (time.perf_counter() - t0) / len(P)
    V = np.ascontiguousarray(mesh.vertices)
    F = np.ascontiguousarray(mesh.faces)
    m = fcl.BVHModel()
    m.beginModel(len(V), len(F))
    m.addSubModel(V, F)
    m.endModel()
    mo = fcl.CollisionObject(m, fcl.Transform())
    cyl = fcl.CollisionObject(fcl.Cylinder(0.02, 0.15), fcl.Transform())
    req = fcl.CollisionRequest()
    t0 = time.perf_counter()
    for p in P:
        cyl.setTransform(fcl.Transform(np.eye(3), p + [0, 0, 0.1]))
        fcl.collide(cyl, mo, req, fcl.CollisionResult())
    t_one = (time.perf_counter() - t0) / len(P)
    print_table(f"tool clearance ({mesh.name}, {len(mesh.faces)} faces, 500 samples)",
                ["what", "per sample"],
                [["one fcl cylinder-vs-mesh collision query (baseline)", fmt_time(t_one)],
                 [f"check_plan (tip + shaft; bisection where it gouges: {rep.gouging.size} samples)",
                  fmt_time(t_plan)]])
