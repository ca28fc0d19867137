"""The compiled integrator computes exactly the reference integrator's steps."""

from __future__ import annotations

import numpy as np
import pytest

from meshdmp import MeshDMP, surfaces


@pytest.fixture(scope="module")
def fitted():
    mesh = surfaces.paper_surface()
    t, X = surfaces.figure8_demo(mesh, dt=0.002)
    return mesh, t, X


@pytest.mark.parametrize("frame", ["centre", "velocity"])
def test_fast_and_reference_agree_step_for_step(fitted, frame):
    mesh, t, X = fitted
    skill = MeshDMP(frame=frame, alpha=10.0).fit(mesh, t, X)
    ref = skill.rollout(mesh, duration=3.0, dt=0.002, fast=False)
    fast = skill.rollout(mesh, duration=3.0, dt=0.002, fast=True)
    assert len(ref) == len(fast) == 1501
    np.testing.assert_array_equal(ref.faces, fast.faces)
    np.testing.assert_allclose(fast.positions, ref.positions, rtol=0, atol=1e-12)
    np.testing.assert_allclose(fast.velocities, ref.velocities, rtol=0, atol=1e-12)


def test_fast_and_reference_agree_with_a_moving_centre(fitted):
    mesh, t, X = fitted
    skill = MeshDMP().fit(mesh, t, X)

    def centre(s):
        x = -0.2 + 0.05 * s
        return np.array([x, 0.0, float(surfaces.paper_function(x, 0.0))])

    ref = skill.rollout(mesh, centre=centre, duration=2.0, dt=0.002, fast=False)
    fast = skill.rollout(mesh, centre=centre, duration=2.0, dt=0.002, fast=True)
    np.testing.assert_allclose(fast.positions, ref.positions, rtol=0, atol=1e-12)
    assert np.allclose(fast.centres[-1][:2], [-0.1, 0.0], atol=2e-3)  # projected on the coarse grid


def test_fast_rollout_grows_the_structure_when_leaving_its_radius():
    mesh = surfaces.plane(size=4.0)
    t = np.arange(0.0, 2.0, 0.002)
    X = np.column_stack([surfaces.figure8(t, 2.0, 0.3), np.zeros(len(t))])
    skill = MeshDMP().fit(mesh, t, X, centre=[0.0, 0.0, 0.0])
    mesh.cache.clear()
    mesh.cache.default_radius = 0.05  # far smaller than the pattern
    traj = skill.rollout(mesh, start=[1.2, 0.0, 0.0], duration=1.0, dt=0.002)
    assert np.isfinite(traj.positions).all()
    assert np.ptp(traj.positions[:, 0]) > 1.0  # the orbit scaled to the start's distance


def test_compiled_loop_allocates_nothing_per_step():
    """numba's allocation counter (NRT stats, enabled in a child process) is the same
    for 500 and for 1000 steps: the steady state allocates nothing."""
    import ast
    import os
    import subprocess
    import sys

    script = """
import numpy as np
from numba.core.runtime import rtsys
from meshdmp import MeshDMP, surfaces
mesh = surfaces.torus(n_major=48, n_minor=24)
plane = surfaces.plane()
t = np.arange(0, 2, 0.002)
X = np.column_stack([surfaces.figure8(t, 2.0, 0.5), np.zeros(len(t))])
s = MeshDMP().fit(plane, t, X, centre=[0, 0, 0])
g = mesh.project([3.0, 0, 0])
y0 = mesh.exp(g, [0, 0.4, 0.2])
counts = []
for d in (0.2, 1.0, 2.0):
    a = rtsys.get_allocation_stats().alloc
    s.rollout(mesh, start=y0, centre=g, duration=d, dt=0.002)
    counts.append(rtsys.get_allocation_stats().alloc - a)
print(counts)
"""
    env = dict(os.environ, NUMBA_NRT_STATS="1")
    out = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    counts = ast.literal_eval(out.stdout.strip().splitlines()[-1])
    assert counts[1] == counts[2], counts  # 500 vs 1000 steps: same allocations (buffers only)
    assert counts[2] < 200
