"""The paper's §IV-B stand-in (``meshdmp paper --only fender``): an ellipse (ratio 4,
alpha 10) on the scanned car panel ``noether_raw_mesh.ply``, at a fixed centre and with the
centre shifted at constant speed."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from meshdmp.experiment import (FENDER_CLEAN, FENDER_FIXED, FENDER_MOVE, cycles, fender_point,
                                logs_between, orbit_extents, plane_skill, start_at_distance,
                                stuck_steps, surface_offset)

from .paper_result import ExperimentResult, default_shared, timed
from .plots import ROLLOUT_STYLE, plot_paths_3d, plot_time_series, plot_top_view

__all__ = ["run_fender"]


def run_fender(out: Path, *, shared: Path | None = None, quick: bool = False) -> ExperimentResult:
    """§IV-B stand-in: an ellipse (ratio 4, alpha 10) on the scanned car panel."""
    from meshdmp import load_mesh

    t0 = time.perf_counter()
    res = ExperimentResult("fender", "§IV-B stand-in: ellipse (ratio 4, alpha 10, N 20) on the scanned car panel")
    shared = default_shared() if shared is None else Path(shared)
    path = shared / "bench" / "noether_raw_mesh.ply"
    if not path.is_file():
        res.skipped = f"shared mesh absent: {path} (the fender stand-in needs it)"
        res.seconds = time.perf_counter() - t0
        return res
    skill, _plane, _t, _X = plane_skill("ellipse", alpha=10.0)
    mesh, t_load = timed(load_mesh, path, repair=True)
    res.notes.append(
        f"skill: ellipse with semi-axes 1 and 0.25 on the built-in plane, fit RMSE {skill.rmse_:.2g}; "
        f"panel {len(mesh.vertices)} v / {len(mesh.faces)} f after repair ({t_load:.2f} s), "
        f"{mesh.info()['n_boundary_edges']} boundary edges in {mesh.report.n_boundary_loops} loops; "
        + "; ".join(r for r in mesh.report.repairs if r.startswith(("zipped", "filled")))
    )
    dt = 0.001
    t_fixed, t_moving = (6.0, 20.0) if quick else (15.0, 65.0)
    semi = 0.08
    x_axis = np.array([1.0, 0.0, 0.0])

    def row(label, traj, secs, build, centre_travel=0.0):
        C = cycles(traj.positions, skill.period_, dt)
        n = C.shape[1]
        last = slice((len(C) - 1) * n, len(C) * n)
        gl = mesh.surface_point(traj.centres[last][n // 2])  # the centre at mid-cycle
        start = mesh.surface_point(traj.positions[0])
        along, across = orbit_extents(mesh, traj.positions[last], gl,
                                      logs_between(mesh, start, mesh.surface_point(traj.centres[0]))[1],
                                      centres=traj.centres[last] if centre_travel else None)
        return {
            "case": label,
            "duration s": float(traj.t[-1]),
            "start dist": float(np.linalg.norm(mesh.log(start, mesh.surface_point(traj.centres[0])))),
            "semi-axes (last cycle)": f"{along:.3g}/{across:.3g}",
            "ratio": along / across if across > 0 else float("inf"),
            "centre travel": centre_travel,
            "boundary hits": int(traj.hit_boundary.sum()),
            "stuck steps": stuck_steps(traj),
            "off surface": surface_offset(mesh, traj.positions[::10]),
            "structures s": build,
            "rollout s": secs,
            "us/step excl. structures": 1e6 * (secs - build) / len(traj),
        }

    fixed_runs = []
    for label, xy in (("fixed centre, across the crest", FENDER_FIXED), ("fixed centre, smooth area", FENDER_CLEAN)):
        g = fender_point(mesh, xy)
        start = start_at_distance(mesh, g, semi, x_axis)
        b0 = mesh.cache.stats().build_seconds
        traj, secs = timed(skill.rollout, mesh, start=start, centre=g, duration=t_fixed, dt=dt)
        res.rows.append(row(label, traj, secs, mesh.cache.stats().build_seconds - b0))
        fixed_runs.append((label, g, traj))
    ga, gb = (fender_point(mesh, xy).position for xy in FENDER_MOVE)
    start = start_at_distance(mesh, mesh.surface_point(ga), semi, x_axis)

    def centre(t, ga=ga, gb=gb, T=t_moving):
        return ga + (gb - ga) * min(t / T, 1.0)

    b0 = mesh.cache.stats().build_seconds
    moving, secs = timed(skill.rollout, mesh, start=start, centre=centre, duration=t_moving, dt=dt)
    travel = float(np.linalg.norm(np.diff(moving.centres, axis=0), axis=1).sum())
    res.rows.append(row("centre shifted at constant speed", moving, secs, mesh.cache.stats().build_seconds - b0,
                        travel))
    res.notes.append(
        f"paper: 15 s fixed centre in 119 ms, 65 s moving centre in 133 s (2 ms/step, centre moved 40 times); "
        f"here the centre moves every step ({travel / t_moving * 1000:.1f} mm/s)"
    )
    res.notes.append(
        "'stuck steps' counts steps flagged on the boundary that did not move: a point that reaches a hole "
        "with its step pointing into the hole stays there (reported to the lead); semi-axes of the moving run "
        "are measured relative to the moving centre"
    )
    hit_pts = lambda tr: tr.positions[tr.hit_boundary]  # noqa: E731
    for label, g, traj in fixed_runs:
        stem = "fender_fixed_crest" if "crest" in label else "fender_fixed_smooth"
        res.figures.append(plot_paths_3d(
            mesh, {"MeshDMP": (traj.positions, ROLLOUT_STYLE)}, out / f"{stem}.png", title=f"fender stand-in: {label}",
            centre=g.position, radius=2.0 * semi, view_normal=mesh.normal(g), overview=False,
        ))
        res.figures.append(plot_top_view(
            mesh, {"MeshDMP": (traj.positions, ROLLOUT_STYLE)}, out / f"{stem}_top.png", hits=hit_pts(traj),
            title=f"fender stand-in, {label}: top view (red: holes)",
            window=(g.position[0] - 2.5 * semi, g.position[0] + 2.5 * semi,
                    g.position[1] - 1.5 * semi, g.position[1] + 1.5 * semi),
        ))
        res.figures.append(plot_time_series(traj.t, traj.positions, out / f"{stem}_xyz.png",
                                            title=f"fender stand-in, {label}: set-point positions"))
    res.figures.append(plot_top_view(
        mesh, {"MeshDMP": (moving.positions, dict(color="tab:blue", lw=0.6)),
               "centre g(t)": (moving.centres, dict(color="tab:orange", lw=2.0))},
        out / "fender_moving_top.png", hits=hit_pts(moving),
        title=f"fender stand-in: centre shifted from g_start to g_final in {t_moving:g} s (top view)",
    ))
    res.figures.append(plot_time_series(moving.t, moving.positions, out / "fender_moving_xyz.png",
                                        centres=moving.centres,
                                        title="fender stand-in, moving centre: set-points (solid), centre (dotted)"))
    res.seconds = time.perf_counter() - t0
    return res
