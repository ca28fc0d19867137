"""Tool clearance with python-fcl, and the exact point-to-surface distance."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from meshdmp import surfaces
from meshdmp._bvh import closest_on_triangle
from meshdmp.clearance import (
    SurfaceDistance,
    ToolBody,
    check_plan,
)
from meshdmp.errors import MeshDMPError, ToolClearanceError

DOWN = np.array([1.0, 0.0, 0.0, 0.0])


@pytest.fixture(scope="module")
def plane():
    return surfaces.builtin("plane")


def _brute(x, V, F):
    """Smallest distance over every face, no tree (checks the tree's pruning)."""
    best = math.inf
    for f in F:
        a, b, c = V[f[0]], V[f[1]], V[f[2]]
        u, v, w = closest_on_triangle(x, a, b, c)
        best = min(best, float(np.linalg.norm(x - (u * a + v * b + w * c))))
    return best


def test_point_triangle_distance_regions():
    sd = SurfaceDistance(np.array([[0, 0, 0.0], [1, 0, 0.0], [0, 1, 0.0]]), np.array([[0, 1, 2]]))
    cases = {(0.2, 0.2, 0.5): 0.5,              # above the face
             (-1.0, -1.0, 0.0): math.sqrt(2),   # vertex region
             (0.5, -2.0, 0.0): 2.0,             # edge region
             (1.0, 1.0, 0.0): math.sqrt(0.5)}   # hypotenuse
    for x, d in cases.items():
        assert sd.distance(np.array(x), within=10.0) == pytest.approx(d, abs=1e-15)
        assert sd.distance(np.array(x), within=d) == pytest.approx(d, abs=1e-15)  # bound included
        assert sd.distance(np.array(x), within=0.99 * d) == math.inf


@pytest.mark.parametrize("name", ["plane", "sphere"])
def test_surface_distance_is_exact_within_its_radius(name):
    mesh = surfaces.builtin(name)
    V, F = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    sd = SurfaceDistance(V, F)
    rng = np.random.default_rng(2235)
    X = V[rng.integers(0, len(V), 60)] + rng.normal(scale=0.004, size=(60, 3))
    for x in X:
        ref = _brute(x, V, F)
        d = sd.distance(x, within=0.01)
        if ref <= 0.01:
            assert d == pytest.approx(ref, abs=1e-12)
        else:
            assert d == math.inf
        # the same routine as Mesh.project
        assert sd.distance(x, within=math.inf) == pytest.approx(mesh.project_many(x)[3][0],
                                                                abs=1e-15)
    assert sd.distance(V[0] + [0, 0, 1.0], within=0.01) == math.inf


def test_perpendicular_pad_on_a_plane_only_touches(plane):
    P = np.array([[0.1, 0.1, 0.0], [-0.3, 0.2, 0.0]])
    rep = check_plan(plane, positions=P, normals=np.tile([0, 0, 1.0], (2, 1)))
    assert rep.ok and rep.gouge_depth.max() == 0.0 and not rep.collides.any()


@pytest.mark.parametrize("tilt_deg", [5.0, 10.0])
def test_tilted_pad_gouges_by_r_tan_theta(plane, tilt_deg):
    tool = ToolBody(radius=0.02)
    th = math.radians(tilt_deg)
    q = (Rotation.from_rotvec([th, 0, 0]) * Rotation.from_quat(DOWN)).as_quat()
    P = np.array([[0.1, 0.1, 0.0]])
    with pytest.raises(ToolClearanceError, match="gouges the surface") as err:
        check_plan(plane, positions=P, orientations=q[None], tool=tool)
    assert isinstance(err.value, MeshDMPError) and err.value.report.gouging.tolist() == [0]
    rep = check_plan(plane, positions=P, orientations=q[None], tool=tool, allow_gouging=True)
    # retracting along the tilted axis by h lifts the rim by h cos(theta) = r sin(theta)
    assert rep.gouge_depth[0] == pytest.approx(tool.radius * math.tan(th), abs=2e-5)


def test_concave_patch_tighter_than_the_pad_gouges_convex_does_not():
    R, r = 0.05, 0.02
    cyl = surfaces.cylinder(radius=R, height=0.2, n_around=192, n_along=21)
    th = np.linspace(0, 2 * math.pi, 12, endpoint=False)
    P = np.stack([R * np.cos(th), R * np.sin(th), np.zeros_like(th)], 1)
    out = np.stack([np.cos(th), np.sin(th), np.zeros_like(th)], 1)
    tool = ToolBody(radius=r, length=0.03)
    convex = check_plan(cyl, positions=P, normals=out, tool=tool)  # outside, pad facing the axis
    assert convex.ok
    inside = check_plan(cyl, positions=P * (1 - 1e-9), normals=-out, tool=tool, allow_gouging=True)
    expected = R - math.sqrt(R * R - r * r)  # the pad rim sinks into the wall
    assert (inside.gouge_depth > 0).all()
    np.testing.assert_allclose(inside.gouge_depth, expected, atol=1e-4)


def test_shaft_hitting_the_opposite_wall_is_a_collision_not_a_gouge():
    R = 0.05
    cyl = surfaces.cylinder(radius=R, height=0.2, n_around=192, n_along=21)
    P = np.array([[R * (1 - 1e-9), 0.0, 0.0]])
    N = np.array([[-1.0, 0.0, 0.0]])  # inside, tool axis towards the wall at x = +R
    tool = ToolBody(radius=0.003, length=0.15, tip_length=0.01, tolerance=5e-4)
    with pytest.raises(ToolClearanceError, match="shaft hits the mesh"):
        check_plan(cyl, positions=P, normals=N, tool=tool)
    rep = check_plan(cyl, positions=P, normals=N, tool=tool, allow_collisions=True)
    assert rep.collisions.tolist() == [0] and rep.gouging.size == 0
    short = check_plan(cyl, positions=P, normals=N, tool=ToolBody(0.003, 0.05, 0.01, 5e-4))
    assert short.ok


def test_plan_object_stride_and_report(plane):
    n = 25
    t = np.linspace(0, 1, n)
    plan = SimpleNamespace(positions=np.stack([0.2 * t, 0.1 * t, 0 * t], 1),
                           normals=np.tile([0, 0, 1.0], (n, 1)))
    rep = check_plan(plane, plan, every=10)
    assert rep.indices.tolist() == [0, 10, 20, 24]
    d = rep.to_dict()
    assert d["ok"] and d["n_samples"] == 25 and d["n_checked"] == 4
    with pytest.raises(ValueError, match="radius"):
        ToolBody(radius=0.0)
    with pytest.raises(ValueError, match="needs a plan"):
        check_plan(plane)
