"""Pictures: the rollout picture frames the pattern, and the centre's geodesic coordinates."""

from __future__ import annotations

import matplotlib.image
import numpy as np

from meshdmp import MeshDMP, surfaces
from meshdmp.apps.plots import centre_coordinates, pattern_frame, plot_rollout


def test_centre_coordinates_on_a_plane_are_the_offsets_in_the_tangent_frame():
    mesh = surfaces.builtin("plane")
    g = mesh.project([0.1, -0.2, 0.0]).position
    rng = np.random.default_rng(3)
    Y = np.c_[g[:2] + rng.uniform(-0.5, 0.5, (20, 2)), np.zeros(20)]
    uv, E = centre_coordinates(mesh, g, Y)
    d = Y - g
    np.testing.assert_allclose(np.linalg.norm(uv, axis=1), np.linalg.norm(d, axis=1), atol=1e-12)
    np.testing.assert_allclose(uv, d @ E, atol=1e-12)  # exact on a plane: Log_g(y) = y - g
    assert abs(uv[0, 1]) < 1e-12 and uv[0, 0] > 0  # e1 points at the first point


def test_centre_coordinates_on_a_sphere_have_the_geodesic_length():
    mesh = surfaces.builtin("sphere")
    R = np.linalg.norm(mesh.vertices, axis=1).mean()
    g = mesh.project([0.0, 0.0, R])
    ang = np.linspace(0.1, 0.6, 6)
    Y = np.array([mesh.project(R * np.array([np.sin(a), 0.3 * np.sin(a), np.cos(a)])).position
                  for a in ang])
    uv, _ = centre_coordinates(mesh, g, Y)
    true = R * np.arccos(np.clip((Y / np.linalg.norm(Y, axis=1, keepdims=True))
                                 @ (g.position / np.linalg.norm(g.position)), -1, 1))
    np.testing.assert_allclose(np.linalg.norm(uv, axis=1), true, rtol=2e-2)


def test_a_small_pattern_on_a_large_part_is_framed_with_equal_axes(tmp_path):
    part = surfaces.plane(size=4.0, n=81)  # 4 m wide, 5 cm triangles
    t, X = surfaces.figure8_demo(surfaces.builtin("plane"))
    skill = MeshDMP().fit(surfaces.builtin("plane"), t, X)
    c = part.project([0.3, 0.2, 0.0]).position
    s = part.project(c + [0.045, 0.0, 0.0]).position
    traj = skill.rollout(part, start=s, centre=c, duration=skill.period_, dt=0.002)
    centre, half = pattern_frame(traj.positions, part)
    extent = np.ptp(traj.positions, axis=0).max()
    assert extent < 0.15 and half <= max(0.6 * extent, 1.2 * part.mean_edge_length) + 1e-12
    assert half < 0.03 * part.diagonal  # the pattern, not the 4 m part
    assert np.all(np.abs(traj.positions - centre) <= half)
    out = plot_rollout(part, traj, tmp_path / "rollout.png", skill=skill)
    img = matplotlib.image.imread(out)
    assert img.shape[1] > 1.8 * img.shape[0]  # the 3-D view and the Log_g view side by side
    assert img[..., :3].std() > 0.05  # something is drawn
