"""The paper's §IV-B/C on its robot (``meshdmp paper --only iiwa_fender``): the built-in
fender in front of a simulated KUKA LBR iiwa 14 (pybullet, Cartesian impedance, ~10 N press);
the ellipse at a fixed centre on the crest and a circle with the centre moving at constant
speed; tracking, contact force and joint-limit margins (Fig. 3(b), 4 and 5)."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from meshdmp.experiment import (IIWA_CIRCLE, IIWA_MOVE, face_centre_near, plane_skill,
                                start_at_distance, tool_orientations)
from meshdmp.mesh import Mesh

from .paper_result import ExperimentResult
from .plots import plot_crest_poses, plot_iiwa_tracking_and_limits, plot_top_view

__all__ = ["iiwa_case", "iiwa_row", "run_iiwa_fender"]


def iiwa_case(mesh: Mesh, skill, *, start, centre, duration: float, dt: float = 0.001,
              out: Path | None = None, label: str = "run", record: bool = True):
    """One plan on the simulated iiwa14: rollout, orientation set-points (smooth normals) started
    where the arm is, reach check, the run itself (:func:`meshdmp.client.robot.follow_plan`); returns
    ``(traj, orientations, PlanRun)`` and writes ``out/<label>.mcap`` when ``record``."""
    from meshdmp.client.robot import Iiwa14Robot, follow_plan
    from meshdmp.protocol.recording import Recorder

    traj = skill.rollout(mesh, start=start, centre=centre, duration=duration, dt=dt)
    robot = Iiwa14Robot(mesh, dt=dt)
    try:
        Q = tool_orientations(mesh, traj, robot, dt)
        rec = Recorder(Path(out) / f"{label}.mcap", mesh=mesh, salvage=False,
                       metadata={"experiment": "iiwa_fender", "case": label}) \
            if (record and out is not None) else None
        try:
            if rec is not None:
                rec.record_plan(traj, t=0.0)
            run = follow_plan(robot, traj.t, traj.positions, Q, recorder=rec)
        finally:
            if rec is not None:
                rec.close()
    finally:
        robot.close()
    return traj, Q, run


def iiwa_row(label: str, traj, run, mesh: Mesh) -> dict:
    import math

    tr = run.tracking
    speed = np.linalg.norm(traj.velocities, axis=1)
    return {
        "case": label,
        "duration s": float(traj.t[-1]),
        "peak speed m/s": float(speed.max()),
        "tangential rms mm": tr.tangential_rms * 1e3,
        "tangential max mm": tr.tangential_max * 1e3,
        "orient. rms deg": math.degrees(tr.orientation_rms),
        "orient. max deg": math.degrees(tr.orientation_max),
        "force N (20 ms)": f"{tr.force_mean:.2f} +- {tr.force_std:.2f}",
        "within 10 N +-30 %": tr.force_within,
        "no contact": tr.no_contact,
        "limit violations": tr.violations,
        "peak speed / limit": 1.0 - tr.speed_margin,
        "peak torque / limit": 1.0 - tr.torque_margin,
        "min pos. margin deg": math.degrees(tr.position_margin),
        "completed": run.completed,
        "x real time": tr.sim_seconds / tr.wall_seconds if tr.wall_seconds > 0 else float("nan"),
    }


def run_iiwa_fender(out: Path, *, shared: Path | None = None, quick: bool = False) -> ExperimentResult:
    """§IV-B/C on the simulated iiwa14: the ellipse at a fixed centre, the circle with a moving centre."""
    from meshdmp import surfaces

    t0 = time.perf_counter()
    res = ExperimentResult("iiwa_fender", "§IV-B/C on the paper's robot: a simulated KUKA LBR iiwa 14 "
                           "polishing the built-in fender")
    mesh = surfaces.builtin("fender")
    el = surfaces.FENDER_ELLIPSE
    t_fixed, t_moving = (3.0, 6.0) if quick else (15.0, 65.0)
    out = Path(out)
    # ellipse: learned on the plane (ratio 4, alpha 10, N 20), run across the crest
    skill, *_ = plane_skill("ellipse", alpha=10.0, period=el["period"], ratio=el["ratio"])
    g = face_centre_near(mesh, [0.0, 0.0, 0.0])
    start = start_at_distance(mesh, g, el["semi_major"], np.array([0.0, 1.0, 0.0]))
    traj, Q, run = iiwa_case(mesh, skill, start=start, centre=g, duration=t_fixed, out=out,
                             label="iiwa_fender_ellipse")
    res.rows.append(iiwa_row(f"ellipse, fixed centre, {t_fixed:g} s", traj, run, mesh))
    res.figures += plot_iiwa_tracking_and_limits(
        run, out, "iiwa_fender_ellipse",
        tracking_title="Fig. 3(b): ellipse on the fender, iiwa14: commanded (dashed) vs followed (solid)",
        limits_title="ellipse, fixed centre: contact force and joint-limit margins")
    res.figures.append(plot_crest_poses(mesh, run, out / "iiwa_fender_crest_poses.png",
                                        title="Fig. 4: end-effector poses crossing the crest"))
    # circle, centre moving at constant speed (Fig. 5)
    radius, period = IIWA_CIRCLE
    circle, *_ = plane_skill("ellipse", alpha=10.0, period=period, ratio=1.0)
    ga, gb = (face_centre_near(mesh, [x, y, 0.0]).position for x, y in IIWA_MOVE)
    start = start_at_distance(mesh, mesh.surface_point(ga), radius, np.array([0.0, 1.0, 0.0]))

    def centre(t, ga=ga, gb=gb, T=t_moving):
        s = np.clip(np.asarray(t, float) / T, 0.0, 1.0)[..., None]
        return ga + (gb - ga) * s

    traj2, Q2, run2 = iiwa_case(mesh, circle, start=start, centre=centre, duration=t_moving,
                                out=out, label="iiwa_fender_circle_moving")
    res.rows.append(iiwa_row(f"circle, centre moving, {t_moving:g} s", traj2, run2, mesh))
    res.figures += plot_iiwa_tracking_and_limits(
        run2, out, "iiwa_fender_moving",
        tracking_title="Fig. 5(b): circle with a moving centre, iiwa14: commanded (dashed) vs "
                       "followed (solid)",
        limits_title="circle, moving centre: contact force and joint-limit margins")
    h2 = run2.history
    xs = np.linspace(-0.25, 0.25, 101)
    crest = np.column_stack([xs, 0.4 * xs ** 2, np.zeros_like(xs)])
    res.figures.append(plot_top_view(
        mesh, {"followed": (h2["followed_position"], dict(color="tab:blue", lw=0.6)),
               "centre g(t)": (traj2.centres, dict(color="tab:orange", lw=2.0)),
               "crest (y = 0.4 x^2)": (crest, dict(color="tab:purple", lw=1.0, ls=":"))},
        out / "iiwa_fender_moving_top.png",
        title=f"Fig. 5(a): centre shifted from g_start to g_final in {t_moving:g} s (top view)"))
    speed = float(np.linalg.norm(gb - ga)) / t_moving
    res.notes.append(
        f"fender: {len(mesh.vertices)} v / {len(mesh.faces)} f, 0.5 m x 0.3 m, crest normal turn "
        f"{2 * np.degrees(np.arctan(surfaces.FENDER_CREST_SLOPE)):.0f} deg; part 0.6 m in front of the robot, its length across "
        f"it, top 0.3 m up; ellipse semi-axes {el['semi_major'] * 1e3:g}/{el['semi_major'] / el['ratio'] * 1e3:g} "
        f"mm, period {el['period']:g} s; circle radius {radius * 1e3:g} mm, period {period:g} s, centre moving "
        f"{speed * 1e3:.1f} mm/s")
    res.notes.append(
        "tangential = followed TCP vs commanded surface point in the commanded tool's x-y plane (the TCP "
        "stays ~press depth short of the set-point along z by design); limits: KUKA's LBR iiwa 14 R820 "
        "torque/speed and the URDF's positions, checked every 1 ms step; 'x real time' = simulated / "
        "compute seconds on this (shared) machine")
    res.notes.append(f"recordings with joint states and links (Foxglove): "
                     f"{out / 'iiwa_fender_ellipse.mcap'}, {out / 'iiwa_fender_circle_moving.mcap'}")
    res.seconds = time.perf_counter() - t0
    return res
