"""Hole filling (meshdmp._hole_filling, the cleaning's step ``fill-holes``): small holes filled
by their least-area triangulation, large openings kept, slits zipped."""

from __future__ import annotations

import numpy as np
import pytest

from meshdmp._cleaning import clean_mesh
from meshdmp._mesh_topology import face_areas

from cleaning_shapes import assert_consistent, signed_volume, sphere_with_holes


def test_repair_fills_a_small_hole_and_keeps_a_large_one():
    V, F, _, F_full, ring, cap = sphere_with_holes()
    V2, F2, strict = clean_mesh(V, F)  # without repair: nothing is filled
    assert strict.n_boundary_loops == 2 and not any(r.startswith("filled") for r in strict.repairs)
    V2, F2, rep = clean_mesh(V, F, repair=True)
    assert rep.n_boundary_loops == 1 and rep.euler_characteristic == 1  # a disc: the cap's opening
    assert len(F2) == len(F) + int(ring.sum()) - 2  # a 5-edge ring gets 3 faces
    assert_consistent(F2)
    (line,) = [r for r in rep.repairs if r.startswith("filled")]
    assert "filled 1 hole" in line and "3 faces" in line and "(5 edges)" in line
    assert "kept 1 larger opening" in line
    new = F2[len(F):]
    assert not np.isin(new, [0]).any()  # the fill joins the ring's vertices: vertex 0 is gone
    # wound like the sphere (outward), and flat over the ring: its area is the ring's planar area
    n = np.cross(V2[new[:, 1]] - V2[new[:, 0]], V2[new[:, 2]] - V2[new[:, 0]])
    assert (np.einsum("ij,ij->i", n, V2[new].mean(axis=1)) > 0).all()
    assert rep.n_creases == 0
    # cleaning the result again changes nothing
    V3, F3, again = clean_mesh(V2, F2)
    assert again.repairs == () and again.n_boundary_loops == 1
    # a user's bound large enough also closes the cap: the sphere is closed again
    V4, F4, closed = clean_mesh(V, F, repair=True, hole_perimeter=10.0)
    assert closed.closed and closed.euler_characteristic == 2 and signed_volume(V4, F4) > 0
    assert_consistent(F4)
    # and 0 fills nothing
    assert clean_mesh(V, F, repair=True, hole_perimeter=0)[2].n_boundary_loops == 2
    with pytest.raises(ValueError, match="hole_perimeter"):
        clean_mesh(V, F, repair=True, hole_perimeter=-1.0)


def test_a_hole_in_a_plane_is_filled_flat_with_the_least_area():
    """Three adjacent faces removed from a flat grid (a loop of 5 edges): the fill covers exactly the
    removed area (any fold or overlap would add area)."""
    n = 60
    x, y = np.meshgrid(np.arange(n, dtype=float), np.arange(n, dtype=float), indexing="ij")
    V = np.column_stack([x.ravel(), y.ravel(), np.zeros(n * n)])
    idx = np.arange(n * n).reshape(n, n)
    F = np.array([f for i in range(n - 1) for j in range(n - 1)
                  for f in ([idx[i, j], idx[i + 1, j], idx[i + 1, j + 1]], [idx[i, j], idx[i + 1, j + 1], idx[i, j + 1]])])
    hole = [3 * 2 * (n - 1) + 2 * 3, 3 * 2 * (n - 1) + 2 * 3 + 1, 3 * 2 * (n - 1) + 2 * 4]  # three adjacent faces
    keep = np.setdiff1d(np.arange(len(F)), hole)
    removed = face_areas(V, F[hole]).sum()
    V2, F2, rep = clean_mesh(V, F[keep], repair=True)
    assert len(F2) == len(F) and rep.n_boundary_loops == 1
    assert face_areas(V2, F2[len(keep):]).sum() == pytest.approx(removed, rel=1e-12)
    assert np.abs(V2[F2[len(keep):], 2]).max() == 0.0
    assert_consistent(F2)


@pytest.mark.parametrize("n_copied", [1, 3])
def test_a_slit_is_zipped_by_the_repair(n_copied):
    """``n_copied`` vertices of a straight chain of interior grid edges exist twice, 1e-7 apart (far
    more than the weld's 1e-9 of the diagonal; the scanned panel has such slits): a boundary loop
    of ``2 (n_copied + 1)`` edges and no area, which no triangulation fills.  The repair zips it
    (each copy merged back) and the grid is whole again; without repair the slit stays a loop."""
    n = 12
    x, y = np.meshgrid(np.arange(n, dtype=float), np.arange(n, dtype=float), indexing="ij")
    V = np.column_stack([x.ravel(), y.ravel(), np.zeros(n * n)])
    idx = np.arange(n * n).reshape(n, n)
    F = np.array([f for i in range(n - 1) for j in range(n - 1)
                  for f in ([idx[i, j], idx[i + 1, j], idx[i + 1, j + 1]], [idx[i, j], idx[i + 1, j + 1], idx[i, j + 1]])])
    # the faces left of x = 5 use copies of the chain's inner vertices (5, 5..4 + n_copied); the
    # chain's ends (5, 4) and (5, 5 + n_copied) stay shared: a slit, not a cut
    chain = [int(idx[5, j]) for j in range(5, 5 + n_copied)]
    copies = {v: len(V) + k for k, v in enumerate(chain)}
    V = np.vstack([V, V[chain] + [0.0, 1e-7, 0.0]])
    left = V[F][:, :, 0].mean(axis=1) < 5.0
    F = np.where(left[:, None] & np.isin(F, chain), np.vectorize(lambda v: copies.get(v, v))(F), F)
    _, _, strict = clean_mesh(V, F)
    assert strict.n_boundary_loops == 2  # the outline and the slit
    V2, F2, rep = clean_mesh(V, F, repair=True)
    assert rep.n_boundary_loops == 1 and len(V2) == n * n and len(F2) == len(F)
    (line,) = [r for r in rep.repairs if r.startswith("zipped")]
    assert f"zipped {len(chain)} slit vert" in line
    assert not any(r.startswith("filled") for r in rep.repairs)  # nothing was left to fill
    assert_consistent(F2)


@pytest.mark.shared_meshes
@pytest.mark.parametrize("where", ["crest", "smooth"])
def test_filled_panel_keeps_the_ellipse_across_the_crest(shared_meshes, where):
    """``meshdmp paper``'s fender stand-in, fixed centres: across the crest the scan's small holes
    made the ellipse hit a hole 1,479 times and shrink to ratio 3.38; in the smooth area a slit the
    fill could not close (two copies of one edge 6e-8 apart, at the centre) made it a cusped
    0.0717/0.0406 loop.  With the holes filled and the slits zipped both keep ratio 4."""
    from meshdmp import load_mesh
    from meshdmp.experiment import (FENDER_CLEAN, FENDER_FIXED, cycles, fender_point, orbit_extents, plane_skill,
                                    start_at_distance)

    mesh = load_mesh(shared_meshes / "bench" / "noether_raw_mesh.ply", repair=True)
    assert any(r.startswith("zipped") for r in mesh.report.repairs)
    skill = plane_skill("ellipse", alpha=10.0)[0]
    g = fender_point(mesh, FENDER_FIXED if where == "crest" else FENDER_CLEAN)
    start = start_at_distance(mesh, g, 0.08, [1.0, 0.0, 0.0])
    traj = skill.rollout(mesh, start=start, centre=g, duration=15.0)
    assert int(traj.hit_boundary.sum()) == 0
    last = cycles(traj.positions, skill.period_, 0.001)[-1]
    along, across = orbit_extents(mesh, last, g, start.position - g.position)
    assert along / across == pytest.approx(4.0, rel=0.05)
    assert along == pytest.approx(0.08, rel=0.02)
