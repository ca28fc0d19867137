"""Helpers shared by the benchmarks: timing, table printing, baselines.

Nothing here asserts a speed: benchmarks print what they measured beside the
baseline measured in the same run, and the acceptance verdicts as text.
"""

from __future__ import annotations

import os
import statistics
import time
from pathlib import Path
from typing import Callable, Sequence

from measurements import record_table

import numpy as np

#: repetitions of each timed measurement (median reported); ``MESHDMP_BENCH_REPEAT`` overrides
REPEAT = max(1, int(os.environ.get("MESHDMP_BENCH_REPEAT", "3")))


def seconds(fn: Callable[[], object]) -> float:
    """Wall time of one call of ``fn`` (s)."""
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def median_seconds(fn: Callable[[], object], repeat: int = REPEAT) -> float:
    """Median wall time of ``repeat`` calls of ``fn`` (s)."""
    return statistics.median(seconds(fn) for _ in range(repeat))


def per_call_seconds(fn: Callable, args: Sequence) -> np.ndarray:
    """Wall time of ``fn(*a)`` for each ``a`` in ``args``, shape (len(args),) s."""
    out = np.empty(len(args))
    clock = time.perf_counter
    for i, a in enumerate(args):
        t0 = clock()
        fn(*a)
        out[i] = clock() - t0
    return out


def fmt_time(s: float) -> str:
    """A duration in s as ``"4.02 s"``, ``"13.1 ms"`` or ``"12.3 us"``."""
    if not np.isfinite(s):
        return "-"
    if s >= 1.0:
        return f"{s:.2f} s"
    if s >= 1e-3:
        return f"{s * 1e3:.1f} ms"
    return f"{s * 1e6:.1f} us"


def fmt_ratio(r: float) -> str:
    if not np.isfinite(r):
        return "-"
    if r >= 100:
        return f"{r:.0f}x"
    if r >= 0.1:
        return f"{r:.2f}x"
    return f"{r:.4f}x"


def fmt_bytes(n: float) -> str:
    if n >= 2**20:
        return f"{n / 2**20:.2f} MiB"
    if n >= 2**10:
        return f"{n / 2**10:.1f} KiB"
    return f"{int(n)} B"


def markdown_table(headers: Sequence[str], rows: Sequence[Sequence]) -> str:
    """``headers`` and ``rows`` as a Markdown table, columns padded to equal width (a ``|``
    inside a cell, as in ``|Log_a(g)|``, escaped so that it does not split the cell)."""
    cell = lambda c: str(c).replace("|", "\\|")  # noqa: E731
    headers = [cell(h) for h in headers]
    cells = [[cell(c) for c in r] for r in rows]
    widths = [max(len(h), *(len(r[i]) for r in cells)) if cells else len(h) for i, h in enumerate(headers)]
    line = lambda r: "| " + " | ".join(c.ljust(w) for c, w in zip(r, widths)) + " |"  # noqa: E731
    out = [line(headers), "|" + "|".join("-" * (w + 2) for w in widths) + "|"]
    out += [line(r) for r in cells]
    return "\n".join(out)


def print_table(title: str, headers: Sequence[str], rows: Sequence[Sequence], notes: Sequence[str] = ()) -> None:
    """Print a Markdown table with its notes.

    With ``MESHDMP_MEASUREMENTS`` set (``1``: ``docs/measurements.md``; or a path) the
    table is also recorded on that generated page, stamped with the command, the commit
    and the machine (:mod:`measurements`); ``make measurements`` runs the benchmarks
    that feed it.
    """
    table = markdown_table(headers, rows)
    print(f"\n### {title}\n")
    print(table)
    for n in notes:
        print(f"\n{n}")
    print(flush=True)
    record_table(title, table, notes)


def verdict(ok: bool) -> str:
    return "PASS" if ok else "FAIL"


def mmp_field_seconds(mesh, sources: Sequence[int]) -> list[float]:
    """Baseline: one exact MMP distance field per source vertex on the whole mesh.

    pygeodesic's ``PyGeodesicAlgorithmExact.geodesicDistances`` (Kirsanov's
    exact window propagation, the algorithm the paper's C++ code uses), one
    source at a time; the algorithm object is built once, outside the timing.
    """
    import pygeodesic.geodesic as geodesic

    algo = geodesic.PyGeodesicAlgorithmExact(np.asarray(mesh.vertices), np.asarray(mesh.faces, dtype=np.int32))
    out = []
    for v in sources:
        src = np.array([int(v)], dtype=np.int32)
        out.append(seconds(lambda: algo.geodesicDistances(src, None)))
    return out


def first_log_seconds(mesh, pairs) -> tuple[list[float], list[float]]:
    """Wall and CPU time (s) of ``mesh.log(y, g)`` for each ``(g, y)`` of ``pairs``, each
    ``g`` a centre the cache has not seen (the build of its structure + one query)."""
    wall, cpu = [], []
    for g, y in pairs:
        c, t = time.process_time(), time.perf_counter()
        mesh.log(y, g)
        wall.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    return wall, cpu


def random_points_on_faces(mesh, faces: np.ndarray, rng: np.random.Generator):
    """One uniformly random :class:`SurfacePoint` on each face of ``faces``."""
    b = rng.dirichlet(np.ones(3), size=len(faces))
    return [mesh.point(int(f), bb) for f, bb in zip(faces, b)]


def faces_within(structure, mesh, lo: float, hi: float) -> np.ndarray:
    """Faces whose three vertex distances from the structure's centre lie in [lo, hi)."""
    D = structure.vertex_distance[mesh.faces]
    ok = structure.covered & (D.min(axis=1) >= lo) & (D.max(axis=1) < hi)
    ok[structure.centre.face] = False
    return np.flatnonzero(ok)


def loglog_slope(x: Sequence[float], y: Sequence[float]) -> float:
    """Least-squares slope of log(y) against log(x): the growth exponent."""
    x, y = np.log(np.asarray(x, float)), np.log(np.asarray(y, float))
    return float(np.polyfit(x, y, 1)[0])


# ------------------------------------------------------------------ meshes
#: ``../shared/meshes`` beside the project root (``MESHDMP_SHARED_MESHES`` overrides), as in tests/conftest.py
SHARED_MESHES = Path(os.environ.get("MESHDMP_SHARED_MESHES", Path(__file__).resolve().parents[3] / "shared" / "meshes"))

#: the paper's Table I meshes and their stand-ins: (row label, file under SHARED_MESHES or
#: "builtin:NAME", repair, paper's n_v, paper's delta_const (s), paper's delta_query (s, upper bound))
TABLE_I = (
    ("generated surface", "builtin:paper_surface", False, 784, 13e-3, 1e-6),
    ("torus (simple)", "small/paper_torus_simple.off", False, 1000, 20e-3, 1e-6),
    ("torus", "bench/paper_torus.off", False, 24003, 4.0, 1e-6),
    ("Stanford bunny (simple)", "small/paper_bunny_simple.off", False, 2002, 40e-3, 1e-6),
    ("Stanford bunny (35k, c3d)", "bench/c3d_stanford-bunny.obj", False, 34817, 3.8, 1e-6),
    ("fender -> scanned car panel", "bench/noether_raw_mesh.ply", True, 30919, 3.0, 1e-6),
)


def load_table_mesh(spec: str, repair: bool):
    """A Table I mesh: ``"builtin:NAME"`` or a path under :data:`SHARED_MESHES`; None if absent."""
    from meshdmp import load_mesh, surfaces

    if spec.startswith("builtin:"):
        return surfaces.builtin(spec.split(":", 1)[1])
    path = SHARED_MESHES / spec
    if not path.is_file():
        return None
    return load_mesh(path, repair=repair)
