"""Compile (or load from numba's on-disk cache) every kernel a fit, plan and stream needs.

The numerics are numba functions compiled with ``cache=True``: the first call in a process
compiles them (tens of seconds on a fresh installation) or loads them from the cache next to
the sources (``__pycache__``, or ``NUMBA_CACHE_DIR``). A server's workers call
:func:`warm_kernels` before the server declares its liveliness token, so its first request
costs what the second does; ``make`` runs this module once after installing
(``python -m meshdmp.server.warm``), so even a server's first start finds the cache warm.

The warm-up runs the real handlers (fit, plan with a fixed and with a moving centre, in both
encodings, stream records) and the warm exact log's queries (``mesh.log`` with positions and
with SurfacePoints, ``log_many``) on a small built-in plane with a throw-away skill store, so
every kernel they reach is compiled with the argument types a served mesh gives it
(read-only vertex arrays included); then each served mesh computes its derived arrays (the
mesh's cached properties: normals, adjacency, face frames, the AABB tree) and its hash. What
stays for a first request is what depends on it: the geodesic structure of its centre.
"""

from __future__ import annotations

import functools
import os
import tempfile
import time
from typing import Any

import numpy as np

from meshdmp.protocol import messages

from . import handlers
from .store import SkillStore


def warm_kernels(meshes: dict[str, handlers.MeshEntry] | None = None) -> float:
    """Run a fit, plans and a stream plan on a small plane (and touch each of ``meshes``);
    the seconds it took."""
    from meshdmp import surfaces

    t0 = time.perf_counter()
    plane = surfaces.plane(n=12)
    with tempfile.TemporaryDirectory(prefix="meshdmp-warm-") as tmp:
        store = SkillStore(os.path.join(tmp, "warm.sqlite"))
        entry = handlers.MeshEntry(name="warm", mesh=plane, cache=plane.cache,
                                   source="builtin:plane")
        cat = handlers.Catalog(meshes={"warm": entry}, store=store, server="warm-up")
        fit = handlers.handle_fit(cat, "warm", messages.FitRequest(
            demo=messages.Demonstration(builtin="figure8", period=0.5, dt=0.005)))
        skill = fit["skill"]["id"]
        centre = [float(v) for v in plane.project(plane.vertices.mean(axis=0)).position]
        roomy: Any = {"max_speed": 1e3, "max_angular_speed": 1e3, "max_jump": 10.0,
                      "max_angle_jump": 3.0}
        for req in (
            messages.PlanRequest.from_dict({"skill": skill, "duration": 0.2, "limits": roomy}),
            messages.PlanRequest.from_dict({"skill": skill, "duration": 0.2, "limits": roomy,
                                       "encoding": "binary", "tool": {"every": 50},
                                       "allow_gouge": True, "centre_path": {
                                           "t": [0.0, 0.2],
                                           "points": [centre, [centre[0] + 0.3, *centre[1:]]]}})):
            handlers.handle_plan(cat, "warm", req)
        handlers.stream_records(cat, "warm", messages.StreamStartRequest.from_dict(
            {"skill": skill, "duration": 0.1, "limits": roomy}))
    _warm_log_queries(plane, np.array(centre))
    for served in (meshes or {}).values():
        mesh = served.mesh
        for name, attr in vars(type(mesh)).items():  # its derived arrays (normals,
            if isinstance(attr, functools.cached_property):  # adjacency, frames, AABB tree)
                getattr(mesh, name)
        _ = served.hash  # and its content hash
    return time.perf_counter() - t0


def _warm_log_queries(mesh: Any, centre: np.ndarray) -> None:
    """The warm exact log's compiled entries (:mod:`meshdmp._log_query`), as a user calls
    them: ``mesh.log(y, g)`` with positions and with SurfacePoints, ``mesh.log_many``
    (the first log builds the structure, the next ones take the compiled fast path)."""
    rng = np.random.default_rng(0)
    Y = centre + rng.uniform(-0.2, 0.2, size=(8, 3)) * [1.0, 1.0, 0.0]
    mesh.log(Y[0], centre)
    for y in Y:
        mesh.log(y, centre)
    g = mesh.project(centre)
    for y in Y:
        mesh.log(mesh.project(y), g)
    mesh.log_many(Y, centre)


def main() -> int:
    """``python -m meshdmp.server.warm``: warm numba's on-disk cache; print how long."""
    seconds = warm_kernels()
    print(f"meshdmp: the fit, plan and stream kernels are compiled (numba cache "
          f"{os.environ.get('NUMBA_CACHE_DIR') or 'next to the sources'}) in {seconds:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
