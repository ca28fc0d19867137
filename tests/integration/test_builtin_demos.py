"""The service's built-in figure-8 fits the bridge's default limits on every built-in mesh."""

from __future__ import annotations

import numpy as np
import pytest

from meshdmp import surfaces
from meshdmp.limits import MotionLimits, motion_peaks
from meshdmp.protocol import messages as msg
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
    assert a == pytest.approx(0.25 * 2.0 / (2 * np.pi * np.sqrt(2)))
    assert surfaces.builtin_demo_amplitude(plane, 60.0) == pytest.approx(0.15 * plane.diagonal)
    t, X = surfaces.figure8_demo(plane, amplitude=a, dt=0.001)
    v = np.linalg.norm(np.diff(X, axis=0), axis=1) / 0.001
    assert v.max() == pytest.approx(surfaces.BUILTIN_DEMO_SPEED, rel=2e-3)  # the plane: exact


#: the tool orientation from the raw face normals turns ~12 rad/s on the panel's facets at
#: this speed (issue 13 item 1: a smooth normal field, branch i13-orient); strict: passes then
PANEL_TURN = pytest.mark.xfail(strict=True, reason="raw face normals: the tool turns 12 rad/s "
                               "> 6 rad/s on the panel (issue 13 item 1)")


@pytest.mark.parametrize("mesh", [pytest.param(m, marks=PANEL_TURN) if m == "panel" else m
                                  for m in surfaces.BUILTIN])
def test_builtin_figure8_plans_within_the_default_limits(catalog, mesh):
    fit = handlers.handle_fit(catalog, mesh, msg.FitRequest(name="figure-8"))
    p = handlers.plan(catalog, mesh, msg.PlanRequest(skill=fit["skill"]["id"], duration=4.0))
    peaks = motion_peaks(p.t, p.positions, p.orientations, p.velocities)
    assert 0.1 < peaks.speed.value <= 0.4, peaks.speed
    assert peaks.speed.value <= MotionLimits().max_speed
    assert MotionLimits().violations(peaks) == [], MotionLimits().violations(peaks)
