"""The plan handler with a robot cell (issue 19), without a session: a plan too fast for the
arm's joints is refused naming the joint, or slowed down with time_scaling until it fits."""

from __future__ import annotations

import math

import pytest

from meshdmp import surfaces
from meshdmp.errors import UnreachableError
from meshdmp.protocol import messages
from meshdmp.server import handlers, workers
from meshdmp.server.config import ServerConfig, mesh_spec


@pytest.fixture(scope="module")
def catalog(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("cellh")
    mesh = surfaces.builtin("fender")
    lo, hi = mesh.vertices.min(0), mesh.vertices.max(0)
    c = 0.5 * (lo + hi)
    pose = [float(v) for v in (0.6 - c[1], c[0], 0.3 - hi[2], 0.0, 0.0, -math.pi / 2)]
    (tmp / "cell.toml").write_text(f"[parts.fender]\npose = {pose}\n")
    return workers.build_catalog(ServerConfig(
        server_id="cellh", meshes=[mesh_spec("fender")], skills_db=str(tmp / "s.sqlite"),
        worker_nice=0, cells={"robot1": str(tmp / "cell.toml")}))


def test_joint_speeds_refused_or_time_scaled(catalog):
    # the built-in figure-8 at 2 s a cycle: up to 0.39 m/s on the fender, A4 over 75 deg/s
    skill = handlers.handle_fit(catalog, "fender", messages.FitRequest(
        demo=messages.Demonstration(builtin="figure8", period=2.0, amplitude=0.09)))["skill"]["id"]
    roomy = {"max_speed": 10.0, "max_angular_speed": 50.0, "max_jump": 0.02,
             "max_angle_jump": 0.2}
    req = messages.PlanRequest.from_dict({"skill": skill, "duration": 4.0, "robot": "robot1",
                                     "limits": roomy})
    with pytest.raises(UnreachableError) as e:
        handlers.plan(catalog, "fender", req)
    refused = e.value.report["refused"]
    assert refused["what"] == "speed" and refused["speed_fraction"] > 1.0
    p = handlers.plan(catalog, "fender", messages.PlanRequest.from_dict(
        {"skill": skill, "duration": 4.0, "robot": "robot1", "limits": roomy,
         "time_scaling": True}))
    scaling, cell = p.report["time_scaling"], p.report["cell"]
    assert scaling["factor"] >= refused["speed_fraction"]
    assert "joint speeds of robot1" in scaling["what"]
    assert cell["speed_fraction_peak"] <= 1.0
