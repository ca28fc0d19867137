"""The simulated KUKA LBR iiwa 14 on the fender: the acceptance run and the simulation speed.

The fender ellipse (ratio 4, alpha = 10, N = 20, learned on the plane) 15 s across the crest at
0.126 m/s peak, driven through :func:`meshdmp.client.robot.follow_plan` as fast as the machine
allows. Printed: tangential / orientation tracking, contact force, joint-limit margins, and the
speed as simulated seconds per compute second. Baselines measured in the same run: the free
6-DoF impedance mass (:class:`~meshdmp.client.robot.SimulatedImpedanceRobot`) on the same plan, and
pybullet's ``stepSimulation`` alone on the same scene (what the physics costs without the
controller). The machine is shared: compare the rows, not the absolute times.

``MESHDMP_BENCH_IIWA_MOVING=1`` adds the 65 s circle with the moving centre.
"""

from __future__ import annotations

import math
import os
import time

import numpy as np

from benchutil import print_table
from meshdmp import surfaces
from meshdmp.client.robot import Iiwa14Robot, follow_plan
from meshdmp.orientation import orientation_setpoints
from meshdmp.experiment import (IIWA_CIRCLE, IIWA_MOVE, face_centre_near, plane_skill, start_at_distance,
                           tool_orientations)
from meshdmp.client.robot import Pose, SimulatedImpedanceRobot


def _ellipse(mesh, duration):
    el = surfaces.FENDER_ELLIPSE
    skill, *_ = plane_skill("ellipse", alpha=10.0, period=el["period"], ratio=el["ratio"])
    g = face_centre_near(mesh, [0.0, 0.0, 0.0])
    start = start_at_distance(mesh, g, el["semi_major"], np.array([0.0, 1.0, 0.0]))
    return skill.rollout(mesh, start=start, centre=g, duration=duration, dt=0.001)


def _moving(mesh, duration):
    radius, period = IIWA_CIRCLE
    skill, *_ = plane_skill("ellipse", alpha=10.0, period=period, ratio=1.0)
    ga, gb = (face_centre_near(mesh, [x, y, 0.0]).position for x, y in IIWA_MOVE)
    start = start_at_distance(mesh, mesh.surface_point(ga), radius, np.array([0.0, 1.0, 0.0]))
    return skill.rollout(mesh, start=start, duration=duration, dt=0.001,
                         centre=lambda t: ga + (gb - ga) * np.clip(np.asarray(t) / duration, 0, 1)[..., None])


def _row(label, traj, run):
    tr = run.tracking
    return [label, f"{traj.t[-1]:.0f}", f"{np.linalg.norm(traj.velocities, axis=1).max():.3f}",
            f"{tr.tangential_rms * 1e3:.2f} / {tr.tangential_max * 1e3:.2f}",
            f"{math.degrees(tr.orientation_rms):.3f} / {math.degrees(tr.orientation_max):.3f}",
            f"{tr.force_mean:.2f} +- {tr.force_std:.2f}", f"{100 * tr.force_within:.1f}",
            str(tr.violations), f"{100 * (1 - tr.speed_margin):.0f} / {100 * (1 - tr.torque_margin):.0f}",
            f"{math.degrees(tr.position_margin):.1f}", "yes" if run.completed else "NO",
            f"{tr.sim_seconds / tr.wall_seconds:.2f}"]


def test_iiwa14_fender_runs():
    mesh = surfaces.builtin("fender")
    cases = [("ellipse, fixed centre", _ellipse(mesh, 15.0))]
    if os.environ.get("MESHDMP_BENCH_IIWA_MOVING") == "1":
        cases.append(("circle, moving centre", _moving(mesh, 65.0)))
    rows, speed_rows, verdicts = [], [], []
    for label, traj in cases:
        robot = Iiwa14Robot(mesh)
        try:
            Q = tool_orientations(mesh, traj, robot)
            run = follow_plan(robot, traj.t, traj.positions, Q)
        finally:
            robot.close()
        rows.append(_row(label, traj, run))
        tr = run.tracking
        n = len(traj.t)
        speed_rows.append([f"iiwa14 ({label})", f"{tr.sim_seconds:.2f}", f"{tr.wall_seconds:.2f}",
                           f"{tr.sim_seconds / tr.wall_seconds:.2f}", f"{1e6 * tr.wall_seconds / n:.0f}"])
        if label.startswith("ellipse"):
            ok = {"0 joint-limit violations": tr.violations == 0 and run.completed,
                  "tangential RMS <= 2 mm": tr.tangential_rms <= 2e-3,
                  "orientation RMS <= 0.5 deg": math.degrees(tr.orientation_rms) <= 0.5,
                  "force within 10 N +- 30 % >= 95 %": tr.force_within >= 0.95,
                  "peak speed <= 0.15 m/s": np.linalg.norm(traj.velocities, axis=1).max() <= 0.15,
                  ">= 2x real time": tr.sim_seconds / tr.wall_seconds >= 2.0}
            verdicts += [f"  {k}: {'holds' if v else 'FAILS'}" for k, v in ok.items()]
        else:
            verdicts.append(f"  moving centre completes with 0 violations: "
                            f"{'holds' if run.completed and tr.violations == 0 else 'FAILS'}")
        assert run.completed  # a hang or a stopped arm is a failure; speed is only printed
    # baselines on the ellipse plan: the free mass, and pybullet's physics step alone
    traj = cases[0][1]
    Q = orientation_setpoints(traj.positions, mesh.smooth_normals(traj.faces, traj.bary), 0.001)
    mass = SimulatedImpedanceRobot(keep_history=False)
    t0 = time.perf_counter()
    for i in range(len(traj.t)):
        mass.command(float(traj.t[i]), Pose(traj.positions[i], Q[i]))
    w = time.perf_counter() - t0
    speed_rows.append(["free 6-DoF mass (baseline)", f"{traj.t[-1]:.2f}", f"{w:.2f}",
                       f"{traj.t[-1] / w:.2f}", f"{1e6 * w / len(traj.t):.0f}"])
    robot = Iiwa14Robot(mesh)
    try:
        pb = robot._pb
        robot.start_at(Pose(traj.positions[0], robot.tool_orientation_at(traj.normals[0])))
        # no gravity, no torque: the arm rests with its tip on the part (the contact pair stays)
        pb.setGravity(0, 0, 0, physicsClientId=robot._cid)
        n = 3000
        t0 = time.perf_counter()
        for _ in range(n):
            pb.stepSimulation(physicsClientId=robot._cid)
        w = time.perf_counter() - t0
    finally:
        robot.close()
    speed_rows.append(["pybullet stepSimulation alone, arm resting on the part (baseline)", f"{n * 0.001:.2f}", f"{w:.2f}",
                       f"{n * 0.001 / w:.2f}", f"{1e6 * w / n:.0f}"])
    print()
    print_table("iiwa14 on the fender (tangential and orientation: RMS / max; speed / torque: "
                "peak % of KUKA's limits)",
                ["case", "s", "peak m/s", "tangential mm", "orientation deg", "force N (20 ms)",
                 "% within", "violations", "speed / torque %", "min pos. margin deg", "completed",
                 "x real time"], rows)
    print_table("simulation speed (1 ms steps; the machine is shared: compare the rows)",
                ["what", "simulated s", "compute s", "x real time", "us per step"], speed_rows)
    print("acceptance:")
    print("\n".join(verdicts))
