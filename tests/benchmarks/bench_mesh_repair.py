"""What loading does to every mesh file in ``../shared/meshes``: with and without repair.

For each file (``small/``, ``bench/``, ``broken/``): ``load_mesh(path)`` and
``load_mesh(path, repair=True)``, each either the error (its class and the first sentence of
its message) or the mesh (vertices, faces, boundary loops) with what cleaning and repair did
(``mesh.report.repairs``). The baseline is the file as read: its vertex and face counts.
Nothing is timed but the load itself; the table is what docs/meshes.md refers to.
"""

from __future__ import annotations

import time

import pytest
import trimesh

from benchutil import SHARED_MESHES, fmt_time, print_table


def _outcome(path, repair: bool) -> tuple[str, str, float]:
    from meshdmp import load_mesh
    from meshdmp.errors import InvalidMeshError

    t0 = time.perf_counter()
    try:
        mesh = load_mesh(path, repair=repair)
    except InvalidMeshError as e:
        first = str(e).split(": ", 1)[-1].split(", first ")[0].split(". ")[0]
        return f"{type(e).__name__}: {first}", "", time.perf_counter() - t0
    seconds = time.perf_counter() - t0
    r = mesh.report
    loaded = f"loads: {r.n_vertices} vertices, {r.n_faces} faces, {r.n_boundary_loops} boundary loops"
    return loaded, "; ".join(r.repairs), seconds


def test_mesh_files_with_and_without_repair():
    if not SHARED_MESHES.is_dir():
        pytest.skip(f"real meshes not found: {SHARED_MESHES} is absent")
    rows = []
    for path in sorted(p for p in SHARED_MESHES.glob("*/*") if p.is_file() and p.suffix.lower() in
                       (".obj", ".off", ".ply", ".stl", ".glb")):
        raw = trimesh.load(path, process=False, force="mesh")
        plain, plain_did, t_plain = _outcome(path, False)
        fixed, fixed_did, t_fixed = _outcome(path, True)
        rows.append([str(path.relative_to(SHARED_MESHES)), f"{len(raw.vertices)} / {len(raw.faces)}",
                     plain + (f" ({plain_did})" if plain_did else ""), fmt_time(t_plain),
                     fixed + (f" ({fixed_did})" if fixed_did else ""), fmt_time(t_fixed)])
    print_table("Loading the shared meshes: load_mesh(path) and load_mesh(path, repair=True)",
                ["file", "as read: vertices / faces", "repair=False", "time", "repair=True", "time"], rows,
                ["An error is its class and the start of its message (the whole message also names the first offending elements and says what to do)."])
