"""The skill's mathematics as free functions (meshdmp.dmp), against answers known on a plane,
and MeshDMP as the thin class over them."""

from __future__ import annotations

import numpy as np
import pytest

from meshdmp import MeshDMP, surfaces
from meshdmp import dmp as D
from meshdmp.demonstration import prepare_demonstration
from meshdmp.moving import CentreTrack

ALPHA, BETA, RHO, PERIOD, DT = 10.0, 2.5, 0.6, 2.0, 0.002


@pytest.fixture(scope="module")
def plane():
    return surfaces.plane()


def _circle(n_cycles: int = 1):
    """One or more periods of a circle of radius RHO around the origin, uniform samples."""
    t = np.arange(0.0, n_cycles * PERIOD - 1e-12, DT)
    phi = 2 * np.pi * t / PERIOD
    return t, np.column_stack([RHO * np.cos(phi), RHO * np.sin(phi), np.zeros_like(t)])


def test_canonical_system_and_forcing_term():
    assert D.angular_frequency(0.5) == pytest.approx(4 * np.pi)
    t = np.array([0.0, 0.25, 1.0])
    assert np.allclose(D.canonical_phase(t, 2.0, 0.3), 0.3 + np.pi * t)
    c = D.basis_centres(8)
    W = np.column_stack([np.arange(8.0), -np.ones(8)])
    f = D.forcing(c, W, c, 8.0)  # at a basis centre its own weight dominates the normalised mix
    assert f.shape == (8, 2) and np.allclose(f[:, 1], -1.0)  # a constant weight is reproduced exactly
    assert np.all(np.abs(f[1:-1, 0] - np.arange(1.0, 7.0)) < 0.5)
    assert np.allclose(D.basis(np.linspace(0, 7, 50), c, 8.0).sum(axis=1), 1.0)


def test_learned_forcing_of_a_circle_is_the_analytic_one(plane):
    """On a plane, for the circle ``y = rho (cos phi, sin phi)`` around ``g = 0``: ``Log_y(g) = -y``,
    ``y_dot = rho Omega (-sin, cos)``, ``Nabla y_dot = -rho Omega^2 (cos, sin)``, so eq. 17 gives,
    per unit radius in the centre frame (``e1`` towards the first sample, ``x``)::

        f(phi) = ((alpha beta - 1) cos phi - alpha sin phi, (alpha beta - 1) sin phi + alpha cos phi)
    """
    t, X = _circle()
    demo = prepare_demonstration(plane, t, X)
    g = plane.project([0.0, 0.0, 0.0])
    samples = D.samples_on_mesh(plane, demo)
    assert len(samples.points) == len(t)
    L, R = D.logs_to_centre(plane, samples, g)
    assert np.abs(L + samples.positions).max() <= 1e-12  # Log_y(0) = -y on a plane
    assert np.abs(R - np.eye(3)).max() <= 1e-12
    omega = 2 * np.pi / PERIOD
    phi = samples.phase
    A_true = -RHO * omega**2 * np.column_stack([np.cos(phi), np.sin(phi), 0 * phi])
    assert np.abs(samples.accelerations - A_true).max() <= 3e-5 * RHO * omega**2  # central differences: 1.3e-5
    fw = D.target_forcing(samples, L, ALPHA, BETA)
    c, s = np.cos(phi), np.sin(phi)
    f_true = np.column_stack([(ALPHA * BETA - 1) * c - ALPHA * s, (ALPHA * BETA - 1) * s + ALPHA * c])
    assert np.abs(fw[:, :2] / RHO - f_true).max() <= 2e-5 * ALPHA  # measured 6.7e-6
    assert np.abs(fw[:, 2]).max() <= 1e-12  # in the plane
    learned = D.learn_forcing(plane, demo, g, ALPHA, BETA, "centre", D.basis_centres(20), 20.0)
    assert learned.reference_radius == pytest.approx(RHO, rel=1e-12)
    assert np.allclose(learned.axis, [1.0, 0.0, 0.0], atol=1e-12)
    assert learned.extent == pytest.approx(1.0, abs=1e-9)
    f = D.forcing(phi, learned.weights, D.basis_centres(20), 20.0)
    assert np.abs(f - f_true).max() <= 1e-3 * ALPHA  # 20 periodic Gaussians reproduce a first harmonic: 3.9e-4
    # the demonstration's velocity at the reference sample, per unit radius in the centre frame: (0, 1)
    assert np.allclose(learned.initial_velocity, [0.0, 1.0], atol=2e-5)  # 1 - (Omega dt)^2 / 6


def test_a_transformation_step_on_a_plane_is_the_euclidean_one(plane):
    y = plane.project([0.1, -0.2, 0.0])
    z = np.array([0.3, 0.1, 0.0])
    L = np.array([-0.1, 0.2, 0.0])
    fw = np.array([0.05, -0.4, 0.0])
    omega, dt = 2.0, 0.01
    face, bary, pos, z1, hit = D.transformation_step(plane, y.face, y.bary.copy(), y.position.copy(), z, False,
                                                     L, fw, ALPHA, BETA, omega, dt, np.empty((2, 3)))
    z_true = z + dt * omega * (ALPHA * (BETA * L - z) + fw)
    assert not hit
    assert np.abs(z1 - z_true).max() <= 1e-12
    assert np.abs(pos - (y.position + dt * omega * z_true)).max() <= 1e-12
    assert np.abs(bary @ plane.vertices[plane.faces[face]] - pos).max() <= 1e-12


def test_meshdmp_is_the_free_functions(plane):
    """MeshDMP.fit holds what learn_forcing returns; MeshDMP.rollout is initial_state +
    integrate_* with its dynamics, bit for bit."""
    t, X = _circle(2)
    skill = MeshDMP(n_basis=20, alpha=ALPHA, beta=BETA).fit(plane, t, X, centre=[0.0, 0.0, 0.0])
    demo = prepare_demonstration(plane, t, X)
    g = plane.project([0.0, 0.0, 0.0])
    learned = D.learn_forcing(plane, demo, g, ALPHA, BETA, "centre", skill.centres_phase, skill.width)
    assert np.array_equal(learned.weights, skill.weights_)
    assert learned.forcing_rmse == skill.forcing_rmse_ and learned.reference_radius == skill.reference_radius_
    start = [0.0, 0.9, 0.0]
    roll = skill.rollout(plane, start=start, centre=g, duration=1.0, dt=DT)
    track = CentreTrack.create(plane, skill, g, len(roll.t), DT, start=start)
    init = D.initial_state(plane, track, start, None, demo_start=skill.start_,
                           start_velocity=skill.start_velocity_, reference_phase=skill.reference_phase_,
                           initial_velocity=skill.initial_velocity_, axis=skill.axis_,
                           reference_radius=skill.reference_radius_)
    assert init.r == pytest.approx(0.9, rel=1e-12)  # the pattern scaled to the start's distance
    for integrate in (D.integrate_compiled, D.integrate_reference):
        again = integrate(plane, track, init._replace(z=init.z.copy()), len(roll.t), DT, skill.period_,
                          skill.dynamics)
        assert np.array_equal(again.positions, roll.positions)
        assert again.info == roll.info
