"""The size a skill was taught at never leaks into planning (issue 12).

A rollout's working radius (the geodesic structures it asks the cache for) and
a moving centre's anchor spacing come from the pattern radius *as run* (the
start's distance from the centre, or ``scale`` x the reference radius), never
from the reference radius of the demonstration.  Two skills taught at 1 m and
at 4.5 cm and run at 4.5 cm therefore request the same structures and produce
the same trajectory.  Timing is measured in ``tests/benchmarks/bench_rollout.py``
(``test_taught_size_per_new_centre``), not here.
"""

from __future__ import annotations

import numpy as np
import pytest

from meshdmp import load_mesh, surfaces
from meshdmp.moving import ANCHOR_SPACING, CentreTrack, pattern_radius
from meshdmp.experiment import face_centre_near, plane_skill, start_at_distance

RHO = 0.045  # the pattern radius as run (m)
PATH = 0.0245  # length of the moving centre's path (m)
DURATION = 4.0
DT = 0.001


@pytest.fixture(scope="module")
def skills():
    """The ellipse (ratio 4, alpha 10) taught on the built-in plane at semi-axis 1 m and 4.5 cm."""
    return {name: plane_skill("ellipse", alpha=10.0, amplitude=a)[0] for name, a in (("1 m", 1.0), ("4.5 cm", RHO))}


def moving_centre(mesh, g, direction):
    gb = mesh.project(g.position + PATH * np.asarray(direction, float)).position
    ga = g.position.copy()

    def centre(t):
        s = np.minimum(np.asarray(t, dtype=float)[..., None] / DURATION, 1.0)
        return ga + (gb - ga) * s

    return centre


def run_both(mesh, skills, g, start, centre):
    """Both skills run at RHO with a cold cache each: (track, trajectory, structure radii)."""
    out = {}
    for name, skill in skills.items():
        mesh.cache.clear()
        track = CentreTrack.create(mesh, skill, centre, int(DURATION / DT) + 1, DT, start=start)
        traj = skill.rollout(mesh, start=start, centre=centre, duration=DURATION, dt=DT)
        radii = sorted({s.radius for s in mesh.cache._entries.values()})
        out[name] = (track, traj, radii)
    return out


def check_same_plan(mesh, out, skills, moving: bool):
    expected = 1.5 * RHO + 4 * mesh.mean_edge_length  # an ellipse started on its major axis: extent 1
    for name, (track, traj, radii) in out.items():
        assert skills[name].extent_ == pytest.approx(1.0, abs=1e-6)
        assert track.radius == pytest.approx(expected, rel=0.02), name
        assert radii == [track.radius], name  # every structure was built at the run's radius
        # the amplitude as run: the start's distance (on a curved part settled so the orbit passes
        # through the start: within ~1e-3 of it)
        assert traj.info["scale"] * skills[name].reference_radius_ == pytest.approx(RHO, rel=2e-3)
        if moving:
            assert track.spacing == pytest.approx(max(ANCHOR_SPACING * RHO, 2 * mesh.mean_edge_length), rel=0.02)
            assert len(track.centres) >= 2
            # the first-order anchor correction stays within half a spacing (README: <= 0.125 rho)
            offset = np.linalg.norm(track.offsets, axis=1).max()
            assert offset <= 0.5 * track.spacing + 2 * mesh.mean_edge_length * 0.1, (name, offset / RHO)
    (ta, a, _), (tb, b, _) = out["1 m"], out["4.5 cm"]
    assert len(ta.centres) == len(tb.centres)
    assert np.abs(a.positions - b.positions).max() <= 1e-3 * RHO


def test_pattern_radius_is_the_size_as_run(skills):
    big, small = skills["1 m"], skills["4.5 cm"]
    assert big.reference_radius_ == pytest.approx(1.0, rel=1e-9)
    assert small.reference_radius_ == pytest.approx(RHO, rel=1e-9)
    c = np.zeros(3)
    for s in (big, small):
        assert pattern_radius(s, c, start=[RHO, 0.0, 0.0]) == pytest.approx(RHO)
        assert pattern_radius(s, c, start=[0.0, 3.0, 0.0]) == pytest.approx(3.0)  # larger than taught too
        assert pattern_radius(s, c, scale=2.0) == pytest.approx(2.0 * s.reference_radius_)
        assert pattern_radius(s, c) == pytest.approx(s.reference_radius_)  # the demonstration's own start


def test_plane_both_skills_plan_the_same_at_the_target_size(skills):
    """On a plane (exact Euclidean DMP), fixed and moving centre."""
    mesh = surfaces.plane(size=0.4, n=41)
    g = face_centre_near(mesh, [0.0, 0.0, 0.0])
    start = start_at_distance(mesh, g, RHO, [1.0, 0.0, 0.0])
    check_same_plan(mesh, run_both(mesh, skills, g, start, g), skills, moving=False)
    centre = moving_centre(mesh, g, [0.0, 1.0, 0.0])
    check_same_plan(mesh, run_both(mesh, skills, g, start, centre), skills, moving=True)


@pytest.fixture(scope="module")
def car_panel(shared_meshes):
    return load_mesh(shared_meshes / "bench" / "noether_raw_mesh.ply", repair=True)


@pytest.mark.shared_meshes
def test_car_panel_both_skills_plan_the_same_at_the_target_size(car_panel, skills):
    """The repaired scanned car panel: a skill taught at 1 m asked for a 1.52 m radius (more than the
    part) and got one anchor 0.54 rho away on a 2.45 cm path before the fix."""
    mesh = car_panel
    g = face_centre_near(mesh, [0.2, 0.9, 0.8])
    start = start_at_distance(mesh, g, RHO, [1.0, 0.0, 0.0])
    check_same_plan(mesh, run_both(mesh, skills, g, start, g), skills, moving=False)
    centre = moving_centre(mesh, g, [0.0, 1.0, 0.0])
    check_same_plan(mesh, run_both(mesh, skills, g, start, centre), skills, moving=True)
