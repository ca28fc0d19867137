"""A click's ray against the mesh (meshdmp.picking.first_hit), with analytic answers."""

from __future__ import annotations

import numpy as np

from meshdmp import surfaces
from meshdmp.picking import first_hit


def test_rays_hit_the_plane_where_the_line_meets_z0():
    mesh = surfaces.builtin("plane")  # [-2, 2]^2 at z = 0, irregular triangles
    rng = np.random.default_rng(7)
    for _ in range(50):
        target = np.r_[rng.uniform(-1.9, 1.9, 2), 0.0]
        origin = np.r_[rng.uniform(-3, 3, 2), rng.choice([-1, 1]) * rng.uniform(0.5, 4)]
        hit = first_hit(mesh, origin, 2.5 * (target - origin))  # length does not matter
        assert hit is not None
        np.testing.assert_allclose(hit.position, target, atol=1e-12)
        assert np.allclose(mesh.point(hit.face, hit.bary).position, hit.position)
    assert first_hit(mesh, [0, 0, 1.0], [0, 0, 1.0]) is None  # pointing away
    assert first_hit(mesh, [5.0, 0, 1.0], [0, 0, -1.0]) is None  # beside the part
    assert first_hit(mesh, [0, 0, 1.0], [1.0, 0, 0]) is None  # parallel
    assert first_hit(mesh, [0, 0, 1.0], [0, 0, 0]) is None
    assert first_hit(mesh, [np.nan, 0, 1.0], [0, 0, -1.0]) is None


def test_the_first_of_two_hits_on_a_sphere_is_the_near_side():
    mesh = surfaces.builtin("sphere")
    for d in ([0, 0, -1.0], [1.0, 0.3, -0.2], [-0.5, 0.5, 0.7]):
        d = np.asarray(d) / np.linalg.norm(d)
        origin = -3.0 * d
        hit = first_hit(mesh, origin, d)
        assert hit is not None
        # on the ray, on the face it names, on the near side (unit sphere: near 2 from origin)
        np.testing.assert_allclose(np.cross(hit.position - origin, d), 0.0, atol=1e-12)
        assert np.all(hit.bary >= -1e-12) and abs(hit.bary.sum() - 1) < 1e-12
        np.testing.assert_allclose(mesh.point(hit.face, hit.bary).position, hit.position,
                                   atol=1e-12)
        assert 2.0 - 1e-3 < (hit.position - origin) @ d < 2.0 + 1e-3
