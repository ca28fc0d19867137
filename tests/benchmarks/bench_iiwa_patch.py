"""The simulated iiwa14 on real, dense parts: the collision patch against the whole part.

The fender ellipse (ratio 4, 2.5 s, alpha 10, learned on the plane) on the scanned car panel
(``../shared/meshes/bench/noether_raw_mesh.ply``, repaired: 57.8k faces) and on the same panel
subdivided once (231k faces), placed so the ellipse's centre is 0.6 m in front of the robot,
0.25 m up; driven through :func:`meshdmp.client.robot.follow_plan`.  Rows: the patch (the
default, :mod:`meshdmp.client.robot.workpiece`) and, as the baseline from the same run, the
whole part as one body (``patch_radius`` 10 m): pybullet refuses the 231k-face one outright
("Number of indices exceeds the maximum").  Printed: faces in the body, the body's build time,
simulated seconds per wall second and per CPU second of the simulating thread (the machine is
shared: the CPU figure is what the simulation costs), the contact force.

``MESHDMP_BENCH_SECONDS`` sets the plan's length (default 5 s).
"""

from __future__ import annotations

import math
import os
import time

import numpy as np
import trimesh

from benchutil import SHARED_MESHES, print_table
from meshdmp import Mesh, load_mesh
from meshdmp.experiment import fender_point, plane_skill, start_at_distance, tool_orientations
from meshdmp.client.robot import Iiwa14Robot, Pose, follow_plan

#: where on the panel the ellipse runs (xy of its centre, seen from above) and its first axis
WHERE, DIRECTION = (-0.3, 0.95), (0.0, 1.0, 0.0)


def placement(mesh: Mesh, centre) -> Pose:
    """The panel turned -90 deg about z, the ellipse's centre at (0.6, 0, 0.25) m."""
    a = math.radians(-90.0)
    Rz = np.array([[math.cos(a), -math.sin(a), 0.0], [math.sin(a), math.cos(a), 0.0], [0, 0, 1.0]])
    return Pose.of(np.array([0.6, 0.0, 0.25]) - Rz @ np.asarray(centre),
                   [0.0, 0.0, math.sin(a / 2), math.cos(a / 2)])


def test_iiwa_patch_on_the_dense_car_panel() -> None:
    path = SHARED_MESHES / "bench" / "noether_raw_mesh.ply"
    if not path.is_file():
        print(f"skipped: {path} is absent")
        return
    seconds = float(os.environ.get("MESHDMP_BENCH_SECONDS", "5"))
    panel = load_mesh(path, repair=True)
    V, F = trimesh.remesh.subdivide(panel.vertices, panel.faces)
    dense = Mesh(V, F, name="noether_raw_mesh subdivided")
    skill, *_ = plane_skill("ellipse", alpha=10.0, period=2.5, ratio=4.0)
    g = fender_point(panel, WHERE)
    start = start_at_distance(panel, g, 0.08, np.array(DIRECTION))
    traj = skill.rollout(panel, start=start, centre=g, duration=seconds, dt=0.001)
    pose = placement(panel, g.position)
    rows = []
    for mesh in (panel, dense):
        for label, radius in (("patch (default)", None), ("whole part (baseline)", 10.0)):
            kw = {} if radius is None else {"patch_radius": radius, "patch_margin": 0.05,
                                            "patch_max_faces": 10 ** 7}
            t0 = time.perf_counter()
            try:
                robot = Iiwa14Robot(mesh, part_pose=pose, **kw)
            except Exception as exc:  # pybullet's cap on one shape's indices
                rows.append([f"{len(mesh.faces):,}", label, "-", "-", "-", "-", "-",
                             f"refused: {str(exc.__cause__ or exc)[:40]}"])
                continue
            build = time.perf_counter() - t0
            try:
                Q = tool_orientations(panel, traj, robot)  # the plan is on the panel: same surface
                run = follow_plan(robot, traj.t, traj.positions, Q)
            finally:
                robot.close()
            tr = run.tracking
            assert tr is not None
            rows.append([f"{len(mesh.faces):,}", label, f"{tr.patch_faces:,}", f"{build:.2f}",
                         f"{tr.sim_seconds / tr.wall_seconds:.2f}x",
                         f"{tr.sim_seconds / tr.cpu_seconds:.2f}x",
                         f"{tr.patch_crops} / {tr.patch_seconds:.2f} s",
                         f"{tr.force_mean:.1f} +- {tr.force_std:.1f} N, "
                         f"{100 * tr.force_within:.0f} % in 10 N +- 30 %"
                         + ("" if run.completed else f"; {run.fault}")])
    print_table(f"iiwa14 on the scanned car panel: the fender ellipse, {seconds:g} s at 1 kHz",
                ["part faces", "collision body", "body faces", "set-up s", "sim/wall",
                 "sim/CPU", "crops / build", "contact force"], rows,
                notes=["set-up: the robot's construction (home pose, start check, first body)",
                       "sim/wall and sim/CPU: simulated seconds per second inside command()"])


if __name__ == "__main__":
    test_iiwa_patch_on_the_dense_car_panel()
