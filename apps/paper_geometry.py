"""The paper's geometry experiments (``meshdmp paper``): §IV-A on the generated surface
(``paper_surface``), the forcing frames' stability on a plane (``frames``) and Fig. 2, a
plane-learned figure-8 on tori and the bunny (``fig2``)."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from meshdmp.experiment import (cycle_rms, cycles, face_centre_near, logs_between, orbit_extents,
                                orbit_radius, plane_skill, start_at_distance, surface_offset)
from meshdmp.mesh import Mesh
from meshdmp.surface_point import SurfacePoint

from .paper_result import ExperimentResult, default_shared, timed
from .plots import DEMO_STYLE, ROLLOUT_STYLE, plot_error_growth, plot_paths_3d, plot_time_series

__all__ = ["FIG2_CASES", "PAPER_RMSE", "generalise", "run_fig2", "run_frames", "run_paper_surface"]

#: the paper's reproduction RMSE on the generated surface (§IV-A), metres
PAPER_RMSE = 8e-2


# ------------------------------------------------------------------ §IV-A
def run_paper_surface(out: Path, *, shared: Path | None = None, quick: bool = False) -> ExperimentResult:
    """§IV-A: figure-8 on the generated surface; RMSE and Fig. 1(a)/(b)."""
    from meshdmp import surfaces
    from meshdmp.dmp import MeshDMP

    t0 = time.perf_counter()
    res = ExperimentResult("paper_surface", "§IV-A: figure-8 on the generated surface (alpha 22, beta alpha/4, N 20)")
    mesh = surfaces.paper_surface()
    t, X = surfaces.figure8_demo(mesh, period=2.0, dt=0.001)
    skill, t_fit = timed(MeshDMP(n_basis=20, alpha=22.0).fit, mesh, t, X)
    dt = 0.002 if quick else 0.001
    n_cyc = 10
    traj, t_roll = timed(skill.rollout, mesh, duration=n_cyc * skill.period_, dt=dt)
    step = int(round(dt / 0.001))
    Y = skill.demo_positions_[::step]
    C = cycles(traj.positions, skill.period_, dt)
    res.rows.append({
        "mesh": f"{mesh.name} ({len(mesh.vertices)} v / {len(mesh.faces)} f)",
        "RMSE fit (m)": skill.rmse_,
        "paper RMSE (m)": PAPER_RMSE,
        "dt (s)": dt,
        "RMSE vs raw demo": float(np.sqrt(np.mean(np.sum((C[0] - X[::step]) ** 2, axis=1)))),
        "cycle 1 vs demo": float(np.sqrt(np.mean(np.sum((C[0] - Y) ** 2, axis=1)))),
        "cycle 10 vs demo": float(np.sqrt(np.mean(np.sum((C[9] - Y) ** 2, axis=1)))),
        "cycle 10 vs 1 RMS": cycle_rms(traj.positions, skill.period_, dt, 10, 1),
        "orbit radius": orbit_radius(mesh, C[9], skill.centre_),
        "off surface": surface_offset(mesh, traj.positions),
        "fit s": t_fit,
        "rollout s": t_roll,
        "us/step": 1e6 * t_roll / len(traj),
    })
    res.figures.append(plot_paths_3d(
        mesh, {"MeshDMP (10 cycles)": (traj.positions, ROLLOUT_STYLE), "demonstration": (skill.demo_positions_, DEMO_STYLE)},
        out / "fig1a_paper_surface.png", title="Fig. 1(a): demonstration (orange) and MeshDMP path (blue)",
        overview=True,
    ))
    n2 = 2 * len(Y)
    res.figures.append(plot_time_series(
        traj.t[:n2], traj.positions[:n2], out / "fig1b_paper_surface_xyz.png", demo=np.vstack([Y, Y]),
        title=f"Fig. 1(b): demonstration (dashed) and MeshDMP (solid), RMSE {skill.rmse_:.2g} m (paper 8e-2)",
    ))
    res.notes.append(
        "the demonstration is the paper's Pi o eta: the planar figure-8 (cos wt, sin 2wt / 2) lifted by "
        "z = f(x, y); RMSE fit = one period rolled out from the demonstration's start against the demonstration "
        "projected onto the mesh; 'vs raw demo' against the curve itself (off the piecewise-flat mesh)"
    )
    res.seconds = time.perf_counter() - t0
    return res


# ------------------------------------------------------------------ frames
def run_frames(out: Path, *, shared: Path | None = None, quick: bool = False) -> ExperimentResult:
    """Stability of the two forcing frames on a flat plane (figure-8, amplitude 1)."""
    t0 = time.perf_counter()
    res = ExperimentResult("frames", "forcing frames on a flat plane: centre frame vs the paper's T(y, z)")
    dt = 0.002 if quick else 0.001
    n_cyc = 5
    series = {}
    for alpha in (22.0, 10.0, 2.0):
        for frame in ("centre", "velocity"):
            skill, plane, t, X = plane_skill(alpha=alpha, frame=frame)
            traj, t_roll = timed(skill.rollout, plane, duration=n_cyc * skill.period_, dt=dt)
            step = int(round(dt / 0.001))
            Y = skill.demo_positions_[::step]
            C = cycles(traj.positions, skill.period_, dt)
            err = np.linalg.norm(C - Y[None], axis=2).reshape(-1)
            above = np.flatnonzero(err > 1e-2)
            per = np.sqrt(np.mean(np.linalg.norm(C - Y[None], axis=2) ** 2, axis=1))
            series[(alpha, frame)] = (traj.t[: len(err)], err)
            res.rows.append({
                "alpha": alpha,
                "frame": frame,
                "fit RMSE": skill.rmse_,
                "cycle 1 RMS err": per[0],
                f"cycle {n_cyc} RMS err": per[-1],
                "max err": float(err.max()),
                "err at 0.1/0.5/1 s": "/".join(f"{err[int(round(tk / dt))]:.2g}" for tk in (0.1, 0.5, 1.0)),
                "first t err > 1e-2 (s)": float(above[0] * dt) if len(above) else "never",
                f"cycle {n_cyc} vs {n_cyc - 1}": cycle_rms(traj.positions, skill.period_, dt, n_cyc, n_cyc - 1),
                "us/step": 1e6 * t_roll / len(traj),
            })
    res.figures.append(plot_error_growth(
        series, out / "frames_error_growth.png",
        title="figure-8 (amplitude 1 m) on a flat plane: error growth per frame"))
    res.notes.append(
        "the velocity frame T(y, z) = [z/|z|, n x z/|z|] makes the figure-8 an unstable orbit of the closed loop "
        "at alpha = 22 (DESIGN-NOTES §4); the centre frame is exactly a Euclidean DMP on a plane"
    )
    res.seconds = time.perf_counter() - t0
    return res


# ------------------------------------------------------------------ Fig. 2
#: (label, file under ../shared/meshes or "builtin:torus", centre hint, direction of e1, start distance)
FIG2_CASES = (
    ("torus (simple)", "small/paper_torus_simple.off", (3.0, 0.0, 0.0), (0.0, 0.0, 1.0), 0.8, "face"),
    ("torus (24k)", "bench/paper_torus.off", (3.0, 0.0, 0.0), (0.0, 0.0, 1.0), 0.8, "face"),
    ("bunny (simple)", "small/paper_bunny_simple.off", "top", (1.0, 0.0, 0.0), 0.3, "face"),
    ("bunny (simple), centre on a vertex", "small/paper_bunny_simple.off", "top", (1.0, 0.0, 0.0), 0.3, "vertex"),
    ("built-in torus", "builtin:torus", (3.0, 0.0, 0.0), (0.0, 1.0, 0.0), 0.8, "face"),
)


def _case_centre(mesh: Mesh, hint, where: str) -> SurfacePoint:
    if isinstance(hint, str) and hint == "top":  # the highest face: the back of the bunny
        hint = mesh.face_centroids[int(np.argmax(mesh.face_centroids[:, 2]))]
    if where == "vertex":
        return mesh.surface_point(mesh.vertices[int(np.argmin(np.linalg.norm(mesh.vertices - hint, axis=1)))])
    return face_centre_near(mesh, hint)


def generalise(skill, mesh: Mesh, centre: SurfacePoint, direction, distances, n_cycles: int = 10,
               dt: float = 0.002) -> list[dict]:
    """Run ``skill`` on ``mesh`` about ``centre`` from starts at each geodesic distance.

    Returns one dict per start: the trajectory (``traj``), the start, and the
    measurements (orbit radius and extents of the last cycle, cycle ``n`` vs
    ``n-1`` RMS, largest distance to the surface, boundary hits, timing).
    """
    out = []
    for d in distances:
        start = start_at_distance(mesh, centre, d, direction)
        b0 = mesh.cache.stats().build_seconds
        traj, secs = timed(skill.rollout, mesh, start=start, centre=centre, duration=n_cycles * skill.period_,
                            dt=dt)
        build = mesh.cache.stats().build_seconds - b0
        C = cycles(traj.positions, skill.period_, dt)
        axis = logs_between(mesh, start, centre)[1]
        along, across = orbit_extents(mesh, C[-1], centre, axis)
        out.append({
            "traj": traj,
            "start": start,
            "start distance": float(np.linalg.norm(mesh.log(start, centre))),
            "orbit radius": orbit_radius(mesh, C[-1], centre),
            "extent along": along,
            "extent across": across,
            "last vs previous cycle": cycle_rms(traj.positions, skill.period_, dt, len(C), len(C) - 1),
            "finite": bool(np.isfinite(traj.positions).all()),
            "off surface": surface_offset(mesh, traj.positions[::5]),
            "boundary hits": int(traj.hit_boundary.sum()),
            "structures s": build,
            "rollout s": secs,
            "us/step excl. structures": 1e6 * (secs - build) / len(traj),
        })
    return out


def run_fig2(out: Path, *, shared: Path | None = None, quick: bool = False) -> ExperimentResult:
    """Fig. 2: a plane-learned figure-8 on tori and the bunny."""
    from meshdmp import load_mesh, surfaces

    t0 = time.perf_counter()
    res = ExperimentResult("fig2", "Fig. 2: figure-8 learned on a plane (amplitude 1, alpha 22), run on other meshes")
    shared = default_shared() if shared is None else Path(shared)
    skill, plane, _t, X = plane_skill()
    res.notes.append(f"skill: figure-8 of amplitude 1 on the built-in plane, fit RMSE {skill.rmse_:.2g}")
    dt = 0.002 if quick else 0.001
    missing = []
    for label, src, hint, direction, dist, where in FIG2_CASES:
        if quick and src.startswith("bench/"):
            continue
        if src.startswith("builtin:"):
            mesh = surfaces.builtin(src.split(":", 1)[1])
        else:
            path = shared / src
            if not path.is_file():
                missing.append(str(path))
                continue
            mesh = load_mesh(path)
        g = _case_centre(mesh, np.asarray(hint, dtype=float) if not isinstance(hint, str) else hint, where)
        runs = generalise(skill, mesh, g, direction, (dist, dist / 2), n_cycles=10, dt=dt)
        r1, r2 = runs
        for r in runs:
            res.rows.append({
                "mesh": f"{label} ({len(mesh.vertices)} v)",
                "start dist": r["start distance"],
                "orbit radius": r["orbit radius"],
                "along/across": f"{r['extent along']:.3g}/{r['extent across']:.3g}",
                "radius ratio / start ratio": (r["orbit radius"] / r1["orbit radius"])
                / (r["start distance"] / r1["start distance"]),
                "cycle 10 vs 9 / radius": r["last vs previous cycle"] / r["orbit radius"],
                "off surface": r["off surface"],
                "boundary hits": r["boundary hits"],
                "structures s": r["structures s"],
                "us/step excl. structures": r["us/step excl. structures"],
            })
        stem = "fig2_" + "_".join("".join(ch if ch.isalnum() else " " for ch in label).split())
        res.figures.append(plot_paths_3d(
            mesh,
            {f"start at {r1['start distance']:.2g}": (r1["traj"].positions, ROLLOUT_STYLE),
             f"start at {r2['start distance']:.2g}": (r2["traj"].positions, dict(color="tab:purple", lw=1.1))},
            out / f"{stem}.png", title=f"Fig. 2: plane-learned figure-8 on {label}",
            centre=g.position, radius=1.8 * dist, view_normal=mesh.normal(g),
            overview=len(mesh.faces) <= 60_000,
        ))
    res.figures.insert(0, plot_paths_3d(
        plane, {"demonstration": (X, DEMO_STYLE), "MeshDMP": (skill.rollout(plane, duration=skill.period_).positions,
                                                            ROLLOUT_STYLE)},
        out / "fig2_plane_demo.png", title="the figure-8 learned on the plane", overview=False,
        centre=np.zeros(3), radius=1.3, view_normal=np.array([0.0, 0.0, 1.0]),
    ))
    if missing:
        res.skipped = f"shared meshes absent, skipped: {', '.join(dict.fromkeys(missing))}"
    res.notes.append(
        "orbit radius = largest geodesic distance from the centre over cycle 10; 'radius ratio / start ratio' "
        "is 1 when the pattern scales with the start's distance; along/across = half-extents of Log_g(y) "
        "along the centre->start axis and across it (figure-8: a and a/2)"
    )
    res.seconds = time.perf_counter() - t0
    return res
