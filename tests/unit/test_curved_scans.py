"""Skills on curved scans (issue 12): a plane-taught figure-8 and a ratio-4 ellipse rolled out at
5 centres each on ``bench/c3d_stanford-bunny`` and ``small/c3d_spot``.

Acceptance, with ``rho`` the pattern radius as run (the start's geodesic distance from the centre):

* **cycle 10 vs cycle 1 <= 3e-4 rho** at every centre: the largest distance between samples of the
  same phase in cycle 1 and cycle 10 (no rotation, no drift, no transient at the start);
* **the first cycle within 3e-4 rho of the settled orbit** at every centre: the largest distance
  from a sample of cycle 1 to the curve of cycle 10 (1 ms samples);
* the settled orbit is periodic: cycle 10 vs cycle 9 <= 1e-13 rho (round-off);
* ``settle=True`` beats ``settle=False`` at every centre, by 10x at least.

The first two depend on the start being on the orbit (``MeshDMP.rollout(settle=True)``, the
default): with the demonstration's velocity carried to the curved surface (``settle=False``) the
first cycle differs from the orbit by up to 1.5e-2 rho at the start (printed beside, with ``-s``).
They also depend on the log map: a shortest path through a saddle vertex that the shooting misses
shows up as an orbit that is not periodic.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from meshdmp import load_mesh
from meshdmp.experiment import cycles, plane_skill, start_at_distance

MESHES = ("bench/c3d_stanford-bunny.obj", "small/c3d_spot.obj")
N_CENTRES = 5
N_CYCLES = 10
DT = 0.001
#: pattern radius as a fraction of the bounding-box diagonal
RHO = 0.04
#: bounds (units of rho) on what was measured at the 20 (skill, centre) pairs of each mesh:
#: cycle 1 vs cycle 10 and cycle 1 off the settled orbit at most 1.3e-4 (spot, ellipse, centre 2;
#: 4.9e-5 on the bunny); cycle 10 vs cycle 9 at most 1.9e-14 (round-off: the orbit is periodic);
#: settle=False's cycle 1 vs 10 at least 38x settle=True's at each centre
C1_BOUND = 3e-4
PERIODIC_BOUND = 1e-13
SETTLE_GAIN = 10.0


@pytest.fixture(scope="module")
def skills():
    return {"figure-8": plane_skill("figure8")[0], "ellipse 4:1": plane_skill("ellipse", alpha=10.0)[0]}


def centres(mesh, rho: float, k: int = N_CENTRES, seed: int = 12):
    """``k`` face centroids drawn at random among those farther than 3 rho from the boundary."""
    ok = np.ones(len(mesh.faces), dtype=bool)
    if len(mesh.boundary_edges):
        ok = cKDTree(mesh.vertices[np.unique(mesh.boundary_edges)]).query(mesh.face_centroids)[0] > 3 * rho
    faces = np.random.default_rng(seed).choice(np.flatnonzero(ok), k, replace=False)
    return [mesh.point(int(f), np.full(3, 1.0 / 3.0)) for f in faces]


def measure(mesh, skill, g, rho, settle=True) -> dict:
    F = mesh.faces[g.face]
    start = start_at_distance(mesh, g, rho, mesh.vertices[F[1]] - mesh.vertices[F[0]])
    traj = skill.rollout(mesh, start=start, centre=g, duration=N_CYCLES * skill.period_, dt=DT, settle=settle)
    C = cycles(traj.positions, skill.period_, DT)
    assert len(C) == N_CYCLES and np.isfinite(traj.positions).all()
    r = float(np.linalg.norm(mesh.log(start, g)))
    return {
        "c10 vs c1": float(np.linalg.norm(C[-1] - C[0], axis=1).max()) / r,
        "c1 off orbit": float(cKDTree(C[-1]).query(C[0])[0].max()) / r,
        "c10 vs c9": float(np.linalg.norm(C[-1] - C[-2], axis=1).max()) / r,
        "hits": int(traj.hit_boundary.sum()),
    }


@pytest.mark.shared_meshes
@pytest.mark.parametrize("name", MESHES)
def test_plane_skills_start_on_their_orbit_on_curved_scans(shared_meshes, skills, name):
    mesh = load_mesh(shared_meshes / name)
    rho = RHO * mesh.diagonal
    rows = []
    for label, skill in skills.items():
        for i, g in enumerate(centres(mesh, rho)):
            m = measure(mesh, skill, g, rho)
            before = measure(mesh, skill, g, rho, settle=False)
            rows.append((label, i, m, before))
    print(f"\n{name}: rho = {rho:.4g} ({RHO:g} of the diagonal); per cycle, in units of rho")
    print("skill        centre  c10 vs c1  c1 off orbit  c10 vs c9  | settle=False: c10 vs c1  c1 off orbit")
    for label, i, m, b in rows:
        print(f"{label:12s} {i:6d}  {m['c10 vs c1']:9.2e}  {m['c1 off orbit']:12.2e}  {m['c10 vs c9']:9.2e}  "
              f"| {b['c10 vs c1']:22.2e}  {b['c1 off orbit']:12.2e}")
    for label, i, m, b in rows:
        where = f"{name}, {label}, centre {i}"
        assert m["hits"] == 0, where
        assert m["c10 vs c1"] <= C1_BOUND, where
        assert m["c1 off orbit"] <= C1_BOUND, where
        assert m["c10 vs c9"] <= PERIODIC_BOUND, where
        # the warm-up is what puts the start on the orbit: without it the first cycle is off,
        # at every centre (measured: 38-480 times farther)
        assert b["c10 vs c1"] >= SETTLE_GAIN * m["c10 vs c1"], where
