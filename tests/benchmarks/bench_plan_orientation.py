"""What the plan's tool orientation and limit check cost, beside the rollout they follow.

A 15 s plan at 1 kHz (15,001 samples) of the built-in figure-8 on the ``panel``, slowed to a
polishing speed (period 10 s): the rollout itself (baseline), the paper's orientation as it was
(face normals, step-to-step minimal twist, low-pass), and the plan's steps now: smooth normals,
the reference-frame orientation with the crease limiter and the periodic warm-up, the motion
peaks; then a whole ``handle_plan`` at the old demo's speed with ``time_scaling`` (re-rolled
until it fits) against one without.
"""

from __future__ import annotations

import numpy as np

from benchutil import fmt_ratio, fmt_time, median_seconds, print_table

DT, DURATION, PERIOD = 0.001, 15.0, 10.0


def test_bench_plan_orientation_and_peaks(tmp_path):
    from meshdmp import MeshDMP, surfaces
    from meshdmp.limits import MotionLimits, motion_peaks
    from meshdmp.orientation import tool_orientation
    from meshdmp.protocol import messages
    from meshdmp.server import handlers, workers
    from meshdmp.server.config import ServerConfig, mesh_spec

    m = surfaces.builtin("panel")
    t, X = surfaces.figure8_demo(m, period=PERIOD)
    skill = MeshDMP().fit(m, t, X)
    skill.rollout(m, duration=1.0, dt=DT)  # compile and warm
    tr = skill.rollout(m, duration=DURATION, dt=DT)
    n1 = int(round(PERIOD / DT))
    N = m.smooth_normals(tr.faces, tr.bary)
    tool_orientation(tr.positions[:10], N[:10], DT)  # compile

    def paper():  # face normals, no limiter, no warm-up (the construction before issue 13)
        tool_orientation(tr.positions, tr.normals, DT)

    def now():
        Ns = m.smooth_normals(tr.faces, tr.bary)
        res = tool_orientation(tr.positions, Ns, DT, max_curvature=100.0, warm_up=n1)
        motion_peaks(tr.t, tr.positions, res.quaternions, tr.velocities)

    t_roll = median_seconds(lambda: skill.rollout(m, duration=DURATION, dt=DT))
    t_normals = median_seconds(lambda: m.smooth_normals(tr.faces, tr.bary))
    t_paper = median_seconds(paper)
    res = tool_orientation(tr.positions, N, DT, max_curvature=100.0, warm_up=n1)
    t_orient = median_seconds(
        lambda: tool_orientation(tr.positions, N, DT, max_curvature=100.0, warm_up=n1))
    t_peaks = median_seconds(
        lambda: motion_peaks(tr.t, tr.positions, res.quaternions, tr.velocities))
    t_now = median_seconds(now)
    rows = [["rollout, 15 s (baseline)", fmt_time(t_roll), "1.00x"],
            ["orientation as in the paper (face normals, minimal twist, low-pass)",
             fmt_time(t_paper), fmt_ratio(t_paper / t_roll)],
            ["smooth normals (interpolated vertex normals)", fmt_time(t_normals),
             fmt_ratio(t_normals / t_roll)],
            ["orientation now (reference frame, limiter, warm-up of one period)",
             fmt_time(t_orient), fmt_ratio(t_orient / t_roll)],
            ["motion peaks", fmt_time(t_peaks), fmt_ratio(t_peaks / t_roll)],
            ["all of the plan's orientation and limit work now", fmt_time(t_now),
             fmt_ratio(t_now / t_roll)]]

    db = tmp_path / "skills.sqlite"
    cat = workers.build_catalog(ServerConfig(server_id="b", meshes=[mesh_spec("panel")],
                                             skills_db=str(db), worker_nice=0))
    sid = handlers.handle_fit(cat, "panel", messages.FitRequest())["skill"]["id"]
    roomy = MotionLimits(max_angular_speed=100.0, max_angle_jump=1.0)
    plain = messages.PlanRequest(skill=sid, duration=DURATION, limits=roomy)
    # a third of the plan's peak speed (0.15 m/s), so it must be slowed down to fit
    tight = MotionLimits(max_speed=0.05, max_angular_speed=100.0, max_angle_jump=1.0)
    scaled = messages.PlanRequest(skill=sid, duration=DURATION, limits=tight, time_scaling=True)
    handlers.handle_plan(cat, "panel", plain)
    t_plain = median_seconds(lambda: handlers.handle_plan(cat, "panel", plain))
    t_scaled = median_seconds(lambda: handlers.handle_plan(cat, "panel", scaled))
    factor = handlers.handle_plan(cat, "panel", scaled)[0]["time_scaling"]["factor"]
    rows += [["handle_plan 15 s within roomy limits (baseline 2)", fmt_time(t_plain), "-"],
             [f"handle_plan 15 s, time-scaled {factor:.2f}x to 0.05 m/s",
              fmt_time(t_scaled), fmt_ratio(t_scaled / t_plain) + " of baseline 2"]]
    print_table("plan: tool orientation and limits (15,001 samples, panel)",
                ["step", "time", "vs the rollout"], rows,
                [f"limiter held {int(res.limited.sum())} samples; median axis error "
                 f"{np.degrees(np.median(res.axis_error)):.2f} deg (the 5 Hz filter's lag)"])
