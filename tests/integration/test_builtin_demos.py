"""The service's built-in figure-8 fits the bridge's default limits on every built-in mesh."""

from __future__ import annotations

import numpy as np
import pytest

from meshdmp import surfaces
from meshdmp.limits import MotionLimits, motion_peaks
from meshdmp.protocol import messages
from meshdmp.server import handlers, workers
from meshdmp.server.config import ServerConfig, mesh_spec


@pytest.fixture(scope="module")
def catalog(tmp_path_factory):
    db = tmp_path_factory.mktemp("skills") / "skills.sqlite"
    config = ServerConfig(server_id="demos", meshes=[mesh_spec(m) for m in surfaces.BUILTIN],
                          skills_db=str(db), worker_nice=0)
    return workers.build_catalog(config)


def test_builtin_demo_amplitude_caps_the_peak_speed():
    plane = surfaces.builtin("plane")
    a = surfaces.builtin_demo_amplitude(plane, 2.0)
    assert a == pytest.approx(surfaces.BUILTIN_DEMO_SPEED * 2.0 / (2 * np.pi * np.sqrt(2)))
    assert surfaces.builtin_demo_amplitude(plane, 60.0) == pytest.approx(0.15 * plane.diagonal)
    t, X = surfaces.figure8_demo(plane, amplitude=a, dt=0.001)
    v = np.linalg.norm(np.diff(X, axis=0), axis=1) / 0.001
    assert v.max() == pytest.approx(surfaces.BUILTIN_DEMO_SPEED, rel=2e-3)  # the plane: exact


@pytest.mark.parametrize("mesh", surfaces.BUILTIN)
def test_builtin_figure8_plans_within_the_default_limits(catalog, mesh):
    fit = handlers.handle_fit(catalog, mesh, messages.FitRequest(name="figure-8"))
    p = handlers.plan(catalog, mesh, messages.PlanRequest(skill=fit["skill"]["id"], duration=4.0))
    peaks = motion_peaks(p.t, p.positions, p.orientations, p.velocities)
    assert peaks.speed.value == pytest.approx(surfaces.BUILTIN_DEMO_SPEED, rel=0.05), peaks.speed
    assert peaks.speed.value <= MotionLimits().max_speed
    assert MotionLimits().violations(peaks) == [], MotionLimits().violations(peaks)
