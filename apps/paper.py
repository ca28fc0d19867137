"""Reproduce the paper's experiments (§IV-A/B) with numbers and PNG pictures.

Each experiment is a function ``run_<name>(out, *, shared=None, quick=False)``
returning an :class:`ExperimentResult` (table rows, figures written, notes);
:func:`run` runs a selection and ``meshdmp paper`` prints the tables.

==================  ===========================================================
``paper_surface``   §IV-A: the generated surface (28 x 28 grid), a figure-8
                    demonstration, alpha = 22, beta = alpha / 4, N = 20; the
                    reproduction RMSE (paper: 8e-2) and Fig. 1(a)/(b)
``frames``          the forcing frames on a flat plane: ``"centre"`` against the
                    paper's velocity frame ``T(y, z)``, error growth per cycle
                    for alpha = 22, 10, 2 (DESIGN-NOTES §4)
``fig2``            Fig. 2: a figure-8 learned on a plane, run on the two tori
                    and the simplified bunny (``../shared/meshes``) and on the
                    built-in torus, from two starts at different distances
``fender``          §IV-B stand-in: an ellipse (diameter ratio 4, alpha = 10)
                    on the scanned car panel ``noether_raw_mesh.ply``, with a
                    fixed centre (15 s) and a centre shifted at constant speed (65 s)
``iiwa_fender``     §IV-B/C on the paper's robot: the built-in ``fender`` in front
                    of a simulated KUKA LBR iiwa 14 (pybullet, Cartesian impedance,
                    ~10 N press); the ellipse (ratio 4, alpha = 10, beta = alpha / 4,
                    N = 20) 15 s at a fixed centre on the crest and a circle 65 s with
                    the centre moving at constant speed; tracking, contact force and
                    joint-limit margins; Fig. 3(b), 4 and 5(b)
==================  ===========================================================

Conventions of the measurements (also used by the tests):

* a *cycle* is one period of samples of a rollout whose period is a whole
  number of steps; cycle ``i`` (1-based) is ``positions[(i-1) n : i n]``;
* the *orbit radius* of a cycle is the largest geodesic distance
  ``||Log_y(g)||`` from the centre over (a subsample of) the cycle; the orbit's
  *extents* are the half-widths of ``Log_g(y)`` along the pattern's axis ``e1``
  (centre -> start) and across it;
* centres are put at a face's centroid, not on a vertex: at a cone vertex
  (angle deficit) the centre frame transported to ``y`` depends on which side of
  the vertex the geodesic passes, and the orbit then wanders by about 0.5-1 % of
  its size from cycle to cycle (measured on the bunny, ``fig2`` shows both).

matplotlib is imported lazily with the Agg backend (no display needed).
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from meshdmp.mesh import Mesh, SurfacePoint

from .plots import draw_faces, frame_cube, plot_tracking, pyplot, save_png

__all__ = [
    "EXPERIMENTS",
    "ExperimentResult",
    "cycle_rms",
    "cycles",
    "default_shared",
    "face_centre_near",
    "fender_point",
    "orbit_extents",
    "orbit_radius",
    "run",
    "start_at_distance",
    "surface_offset",
]

#: the paper's reproduction RMSE on the generated surface (§IV-A), metres
PAPER_RMSE = 8e-2


# ------------------------------------------------------------------ results
@dataclass
class ExperimentResult:
    """What one experiment measured.

    Attributes
    ----------
    name : str
    title : str
    rows : list of dict
        One table row per case (JSON-able values).
    figures : list of Path
        PNG files written.
    notes : list of str
        Remarks printed under the table (choices made, paper figures beside ours).
    seconds : float
        Wall time of the whole experiment.
    skipped : str or None
        Why the experiment (or part of it) did not run, e.g. ``../shared`` absent.
    """

    name: str
    title: str
    rows: list = field(default_factory=list)
    figures: list = field(default_factory=list)
    notes: list = field(default_factory=list)
    seconds: float = 0.0
    skipped: str | None = None

    def table(self) -> str:
        """The rows as a fixed-width text table."""
        if not self.rows:
            return "(no rows)"
        cols: list[str] = []
        for r in self.rows:
            cols += [c for c in r if c not in cols]
        cells = [[_fmt(r.get(c, "")) for c in cols] for r in self.rows]
        w = [max(len(c), *(len(row[i]) for row in cells)) for i, c in enumerate(cols)]
        line = "  ".join(c.ljust(w[i]) for i, c in enumerate(cols))
        sep = "  ".join("-" * w[i] for i in range(len(cols)))
        body = ["  ".join(row[i].ljust(w[i]) for i in range(len(cols))) for row in cells]
        return "\n".join([line, sep, *body])

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "title": self.title,
            "rows": self.rows,
            "figures": [str(p) for p in self.figures],
            "notes": self.notes,
            "seconds": self.seconds,
            "skipped": self.skipped,
        }


def _fmt(v) -> str:
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        v = float(v)
        if v == 0.0:
            return "0"
        if not np.isfinite(v):
            return str(v)
        return f"{v:.3g}" if 1e-3 <= abs(v) < 1e5 else f"{v:.2e}"
    return str(v)


# ------------------------------------------------------------------ measurements
def default_shared() -> Path:
    """The shared real-mesh folder: ``$MESHDMP_SHARED_MESHES``, else ``../shared/meshes``
    beside the project root (the directory holding this package)."""
    env = os.environ.get("MESHDMP_SHARED_MESHES")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[1].parent / "shared" / "meshes"


def cycles(positions: np.ndarray, period: float, dt: float) -> np.ndarray:
    """Whole cycles of a rollout, shape ``(n_cycles, steps_per_cycle, 3)``.

    Raises
    ------
    ValueError
        ``period`` is not a whole number of steps ``dt``.
    """
    n = period / dt
    if abs(n - round(n)) > 1e-6 * n:
        raise ValueError(f"period {period} s is not a whole number of steps of {dt} s")
    n = int(round(n))
    P = np.asarray(positions, dtype=float)
    k = len(P) // n
    return P[: k * n].reshape(k, n, P.shape[1])


def cycle_rms(positions: np.ndarray, period: float, dt: float, i: int, j: int) -> float:
    """RMS distance between cycle ``i`` and cycle ``j`` (1-based), sample by sample (same phase)."""
    C = cycles(positions, period, dt)
    if max(i, j) > len(C):
        raise ValueError(f"cycle {max(i, j)} asked for, the rollout holds {len(C)} whole cycles")
    return float(np.sqrt(np.mean(np.sum((C[i - 1] - C[j - 1]) ** 2, axis=1))))


def _log_to(mesh: Mesh, y, g: SurfacePoint) -> tuple[np.ndarray, np.ndarray]:
    """``Log_y(g)`` (tangent at y) and ``Log_g(y)`` (tangent at g) for a surface point y."""
    y = mesh.surface_point(y)
    v = mesh.log(y, g)
    # Log_g(y) is minus the geodesic's (parallel) tangent carried from y to g
    return v, -mesh.transport(y, g, v)


def orbit_radius(mesh: Mesh, positions: np.ndarray, centre, n_samples: int = 120) -> float:
    """Largest geodesic distance from ``centre`` over ``positions`` (subsampled to ``n_samples``)."""
    g = mesh.surface_point(centre)
    P = np.asarray(positions, dtype=float)
    idx = np.unique(np.linspace(0, len(P) - 1, min(n_samples, len(P))).round().astype(int))
    return float(max(np.linalg.norm(mesh.log(mesh.surface_point(p), g)) for p in P[idx]))


def orbit_extents(mesh: Mesh, positions: np.ndarray, centre, axis, n_samples: int = 120,
                  centres: np.ndarray | None = None) -> tuple[float, float]:
    """Half-extents of ``Log_g(y)`` along ``axis`` (projected into ``T_g``) and across it.

    ``centres`` (same length as ``positions``): a moving centre; its own motion
    ``Log_g(c_k)`` is subtracted sample by sample (first order in the travel).

    Returns
    -------
    along, across : float
        For a figure-8 ``(a cos wt, a/2 sin 2wt)``: ``(a, a/2)``; for an ellipse
        of semi-axes ``a, b`` started on its major axis: ``(a, b)``.
    """
    g = mesh.surface_point(centre)
    n = mesh.normal(g)
    e1 = np.asarray(axis, dtype=float) - (np.asarray(axis, dtype=float) @ n) * n
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)
    P = np.asarray(positions, dtype=float)
    idx = np.unique(np.linspace(0, len(P) - 1, min(n_samples, len(P))).round().astype(int))
    U = np.array([_log_to(mesh, P[k], g)[1] for k in idx])
    if centres is not None:
        U -= np.array([_log_to(mesh, centres[k], g)[1] for k in idx])
    u, w = U @ e1, U @ e2
    return float((u.max() - u.min()) / 2), float((w.max() - w.min()) / 2)


def surface_offset(mesh: Mesh, positions: np.ndarray) -> float:
    """Largest distance from ``positions`` (k, 3) to the mesh surface."""
    return float(mesh.project_many(np.asarray(positions, dtype=float))[3].max())


def face_centre_near(mesh: Mesh, point) -> SurfacePoint:
    """The centroid of the face nearest ``point``: a centre inside a face, never on a vertex."""
    p = mesh.project(point)
    return mesh.point(p.face, np.full(3, 1.0 / 3.0))


def start_at_distance(mesh: Mesh, centre, distance: float, direction) -> SurfacePoint:
    """The point at geodesic ``distance`` from ``centre`` along ``direction``
    (projected into the tangent plane at the centre): ``Exp_g(distance * d)``."""
    g = mesh.surface_point(centre)
    n = mesh.normal(g)
    d = np.asarray(direction, dtype=float)
    d = d - (d @ n) * n
    if np.linalg.norm(d) < 1e-12:
        raise ValueError("direction is normal to the surface at the centre: choose a tangent one")
    return mesh.exp(g, distance * d / np.linalg.norm(d))


def _timed(fn: Callable, *a, **kw):
    t0 = time.perf_counter()
    out = fn(*a, **kw)
    return out, time.perf_counter() - t0


def _stuck_steps(traj) -> int:
    """Steps flagged on the boundary that did not move at all (the point is trapped)."""
    step = np.linalg.norm(np.diff(traj.positions, axis=0), axis=1)
    return int(np.count_nonzero(traj.hit_boundary[:-1] & (step == 0.0)))


# ------------------------------------------------------------------ pictures
_DEMO = dict(color="tab:orange", lw=2.0, ls="--")
_ROLL = dict(color="tab:blue", lw=1.1)


def _faces_near(mesh: Mesh, centre: np.ndarray, radius: float | None, max_faces: int) -> np.ndarray:
    idx = np.arange(len(mesh.faces))
    if radius is not None:
        d = np.linalg.norm(mesh.face_centroids - centre, axis=1)
        idx = idx[d <= radius]
    if len(idx) > max_faces:
        idx = idx[:: int(np.ceil(len(idx) / max_faces))]
    return idx


def _draw_surface(ax, mesh: Mesh, centre=None, radius=None, view_normal=None, max_faces: int = 30_000):
    """Shaded translucent faces (all, or those within ``radius`` of ``centre``); view along ``view_normal``."""
    V = mesh.vertices
    c = 0.5 * (V.min(axis=0) + V.max(axis=0)) if centre is None else np.asarray(centre, dtype=float)
    idx = _faces_near(mesh, c, radius, max_faces)
    light = np.array([0.3, 0.4, 0.87]) if view_normal is None else 0.6 * np.asarray(view_normal) + [0.2, 0.2, 0.3]
    draw_faces(ax, V[mesh.faces[idx]], light=light / np.linalg.norm(light), shade=(0.5, 0.4), alpha=0.55)
    half = (V.max(axis=0) - V.min(axis=0)).max() / 2 if radius is None else radius
    if radius is None:
        c = 0.5 * (V.min(axis=0) + V.max(axis=0))
    frame_cube(ax, c, half)
    if view_normal is not None:
        vn = np.asarray(view_normal, dtype=float)
        ax.view_init(elev=float(np.degrees(np.arcsin(np.clip(vn[2], -1, 1)))),
                     azim=float(np.degrees(np.arctan2(vn[1], vn[0]))))
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_zlabel("z")


def _lifted(mesh: Mesh, P: np.ndarray, amount: float) -> np.ndarray:
    """``P`` moved ``amount`` along the face normals (so a path is drawn above the faces)."""
    f = mesh.project_many(P)[0]
    return P + amount * mesh.face_normals[f]


def _oblique(n):
    """A view direction 35 degrees off ``n`` (None stays None), to show the shape around a pattern."""
    if n is None:
        return None
    n = np.asarray(n, dtype=float)
    t = np.cross(n, [0.0, 0.0, 1.0])
    if np.linalg.norm(t) < 0.3:
        t = np.cross(n, [1.0, 0.0, 0.0])
    v = n + 0.7 * t / np.linalg.norm(t)
    return v / np.linalg.norm(v)


def plot_paths_3d(mesh: Mesh, paths: dict, out, *, title: str, centre=None, radius=None, view_normal=None,
                  overview: bool = True) -> Path:
    """Paths on the mesh in 3-D: an overview (whole mesh) and/or a close-up around ``centre``.

    Parameters
    ----------
    paths : dict of label -> (array (k, 3), style dict)
    centre, radius : close-up region (metres); omitted: only the overview
    """
    plt = pyplot()
    panels = ([("whole mesh", None, None)] if overview else []) + (
        [("close-up", centre, radius)] if centre is not None else []
    )
    fig = plt.figure(figsize=(6.2 * len(panels), 6))
    lift = 0.004 * mesh.diagonal
    lifted = {k: (_lifted(mesh, P, lift), st) for k, (P, st) in paths.items()}
    for i, (sub, c, r) in enumerate(panels):
        ax = fig.add_subplot(1, len(panels), i + 1, projection="3d")
        _draw_surface(ax, mesh, c, r, view_normal if c is not None else _oblique(view_normal))
        for label, (P, style) in lifted.items():
            ax.plot(P[:, 0], P[:, 1], P[:, 2], label=label, **style)
        if c is not None:
            g = np.asarray(c) + lift * (np.zeros(3) if view_normal is None else view_normal)
            ax.scatter(*g, color="k", s=14, label="centre")
        ax.set_title(f"{title}\n({sub})", fontsize=9)
        ax.legend(fontsize=7, loc="upper left")
    return save_png(fig, out)


def plot_time_series(t: np.ndarray, rollout: np.ndarray, out, *, title: str, demo: np.ndarray | None = None,
                     centres: np.ndarray | None = None) -> Path:
    """x, y, z over time: MeshDMP solid, demonstration dashed (paper Fig. 1(b))."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 4))
    for c, name, col in zip(range(3), "xyz", ("tab:red", "tab:green", "tab:blue")):
        ax.plot(t, rollout[:, c], color=col, lw=1.2, label=f"{name} MeshDMP")
        if demo is not None:
            ax.plot(t[: len(demo)], demo[: len(t), c], color=col, lw=1.6, ls="--", label=f"{name} demonstration")
        if centres is not None:
            ax.plot(t, centres[:, c], color=col, lw=0.8, ls=":", label=f"{name} centre")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("position (m)")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7, ncol=3)
    ax.grid(True, alpha=0.3)
    return save_png(fig, out)


def plot_top_view(mesh: Mesh, paths: dict, out, *, title: str, hits: np.ndarray | None = None,
                  window: tuple | None = None) -> Path:
    """The mesh seen from +z (shaded by the normal's x component), its boundary in red, paths on top."""
    plt = pyplot()
    V, F = mesh.vertices, mesh.faces
    fig, ax = plt.subplots(figsize=(11, 5.5))
    ax.tripcolor(V[:, 0], V[:, 1], F, facecolors=mesh.face_normals[:, 0], cmap="gray", shading="flat")
    from matplotlib.collections import LineCollection

    ax.add_collection(LineCollection(V[mesh.boundary_edges][:, :, :2], colors="red", linewidths=0.5,
                                     label="mesh boundary (holes)"))
    for label, (P, style) in paths.items():
        ax.plot(P[:, 0], P[:, 1], label=label, **style)
    if hits is not None and len(hits):
        ax.plot(hits[:, 0], hits[:, 1], "m.", ms=3, label="boundary hits")
    if window is not None:
        ax.set_xlim(window[0], window[1])
        ax.set_ylim(window[2], window[3])
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7, loc="upper right")
    return save_png(fig, out)


# ------------------------------------------------------------------ skills used by several experiments
def plane_skill(shape: str = "figure8", alpha: float = 22.0, frame: str = "centre", dt: float = 0.001,
                period: float = 2.0, amplitude: float = 1.0, ratio: float = 4.0):
    """A skill learned on the built-in plane: a figure-8 of ``amplitude`` or an ellipse
    of semi-axes ``amplitude`` and ``amplitude / ratio``, centred at the origin.

    Returns
    -------
    skill : MeshDMP
    plane : Mesh
    t : (n,) s, X : (n, 3) the demonstration
    """
    from meshdmp import surfaces
    from meshdmp.dmp import MeshDMP

    plane = surfaces.plane()
    t = np.arange(0.0, period, dt)
    if shape == "figure8":
        uv = surfaces.figure8(t, period, amplitude)
    elif shape == "ellipse":
        uv = surfaces.ellipse(t, period, amplitude, ratio)
    else:
        raise ValueError(f"shape must be 'figure8' or 'ellipse', got {shape!r}")
    X = np.column_stack([uv, np.zeros(len(t))])
    skill = MeshDMP(n_basis=20, alpha=alpha, frame=frame).fit(plane, t, X, centre=np.zeros(3))
    return skill, plane, t, X


# ------------------------------------------------------------------ §IV-A
def run_paper_surface(out: Path, *, shared: Path | None = None, quick: bool = False) -> ExperimentResult:
    """§IV-A: figure-8 on the generated surface; RMSE and Fig. 1(a)/(b)."""
    from meshdmp import surfaces
    from meshdmp.dmp import MeshDMP

    t0 = time.perf_counter()
    res = ExperimentResult("paper_surface", "§IV-A: figure-8 on the generated surface (alpha 22, beta alpha/4, N 20)")
    mesh = surfaces.paper_surface()
    t, X = surfaces.figure8_demo(mesh, period=2.0, dt=0.001)
    skill, t_fit = _timed(MeshDMP(n_basis=20, alpha=22.0).fit, mesh, t, X)
    dt = 0.002 if quick else 0.001
    n_cyc = 10
    traj, t_roll = _timed(skill.rollout, mesh, duration=n_cyc * skill.period_, dt=dt)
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
        mesh, {"MeshDMP (10 cycles)": (traj.positions, _ROLL), "demonstration": (skill.demo_positions_, _DEMO)},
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
            traj, t_roll = _timed(skill.rollout, plane, duration=n_cyc * skill.period_, dt=dt)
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
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 4))
    for (alpha, frame), (tt, e) in series.items():
        ax.semilogy(tt, np.maximum(e, 1e-16), lw=1, ls="-" if frame == "centre" else "--",
                    label=f"{frame}, alpha {alpha:g}")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("|rollout - demonstration| (m)")
    ax.set_title("figure-8 (amplitude 1 m) on a flat plane: error growth per frame", fontsize=9)
    ax.legend(fontsize=7, ncol=3)
    ax.grid(True, alpha=0.3)
    res.figures.append(save_png(fig, out / "frames_error_growth.png"))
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
        traj, secs = _timed(skill.rollout, mesh, start=start, centre=centre, duration=n_cycles * skill.period_,
                            dt=dt)
        build = mesh.cache.stats().build_seconds - b0
        C = cycles(traj.positions, skill.period_, dt)
        axis = _log_to(mesh, start, centre)[1]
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
            {f"start at {r1['start distance']:.2g}": (r1["traj"].positions, _ROLL),
             f"start at {r2['start distance']:.2g}": (r2["traj"].positions, dict(color="tab:purple", lw=1.1))},
            out / f"{stem}.png", title=f"Fig. 2: plane-learned figure-8 on {label}",
            centre=g.position, radius=1.8 * dist, view_normal=mesh.normal(g),
            overview=len(mesh.faces) <= 60_000,
        ))
    res.figures.insert(0, plot_paths_3d(
        plane, {"demonstration": (X, _DEMO), "MeshDMP": (skill.rollout(plane, duration=skill.period_).positions,
                                                            _ROLL)},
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


# ------------------------------------------------------------------ fender
#: centre of the fixed-centre run (next to the panel's crest), and the moving centre's ends, xy in metres
FENDER_FIXED = (0.0, 1.0)
FENDER_CLEAN = (0.2, 0.9)
FENDER_MOVE = ((0.3, 0.85), (-0.4, 0.85))


def fender_point(mesh: Mesh, xy) -> SurfacePoint:
    """The centroid of the face whose centroid is nearest ``xy`` seen from above (+z)."""
    C = mesh.face_centroids
    return mesh.point(int(np.argmin(np.linalg.norm(C[:, :2] - np.asarray(xy), axis=1))), np.full(3, 1.0 / 3.0))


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
    mesh, t_load = _timed(load_mesh, path, repair=True)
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
                                      _log_to(mesh, start, mesh.surface_point(traj.centres[0]))[1],
                                      centres=traj.centres[last] if centre_travel else None)
        return {
            "case": label,
            "duration s": float(traj.t[-1]),
            "start dist": float(np.linalg.norm(mesh.log(start, mesh.surface_point(traj.centres[0])))),
            "semi-axes (last cycle)": f"{along:.3g}/{across:.3g}",
            "ratio": along / across if across > 0 else float("inf"),
            "centre travel": centre_travel,
            "boundary hits": int(traj.hit_boundary.sum()),
            "stuck steps": _stuck_steps(traj),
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
        traj, secs = _timed(skill.rollout, mesh, start=start, centre=g, duration=t_fixed, dt=dt)
        res.rows.append(row(label, traj, secs, mesh.cache.stats().build_seconds - b0))
        fixed_runs.append((label, g, traj))
    ga, gb = (fender_point(mesh, xy).position for xy in FENDER_MOVE)
    start = start_at_distance(mesh, mesh.surface_point(ga), semi, x_axis)

    def centre(t, ga=ga, gb=gb, T=t_moving):
        return ga + (gb - ga) * min(t / T, 1.0)

    b0 = mesh.cache.stats().build_seconds
    moving, secs = _timed(skill.rollout, mesh, start=start, centre=centre, duration=t_moving, dt=dt)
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
            mesh, {"MeshDMP": (traj.positions, _ROLL)}, out / f"{stem}.png", title=f"fender stand-in: {label}",
            centre=g.position, radius=2.0 * semi, view_normal=mesh.normal(g), overview=False,
        ))
        res.figures.append(plot_top_view(
            mesh, {"MeshDMP": (traj.positions, _ROLL)}, out / f"{stem}_top.png", hits=hit_pts(traj),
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


# ------------------------------------------------------------------ §IV-B/C on the iiwa14
#: the moving-centre run's circle (radius m, period s) and centre ends on the built-in fender (m)
IIWA_CIRCLE = (0.03, 2.0)
IIWA_MOVE = ((-0.12, -0.05), (0.12, 0.05))


def tool_orientations(mesh: Mesh, traj, robot, dt: float = 0.001) -> np.ndarray:
    """Orientation set-points (n, 4) of ``traj`` as the server plans them (the smooth normal
    field, :func:`~meshdmp.orientation.orientation_setpoints`), started at the arm's tool
    orientation carried onto the first normal (no turn at the start)."""
    from meshdmp.orientation import orientation_setpoints

    normals = mesh.smooth_normals(traj.faces, traj.bary)
    return orientation_setpoints(traj.positions, normals, dt,
                                 initial=robot.tool_orientation_at(normals[0]))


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


def _iiwa_row(label: str, traj, run, mesh: Mesh) -> dict:
    import math

    tr = run.tracking
    speed = np.linalg.norm(traj.velocities, axis=1)
    return {
        "case": label,
        "duration s": float(traj.t[-1]),
        "peak speed m/s": float(speed.max()),
        "tangential rms mm": tr.position_rms * 1e3,
        "tangential max mm": tr.position_max * 1e3,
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


def plot_iiwa_run(run, out, *, title: str) -> Path:
    """Contact force (20 ms mean, with the 10 N +- 30 % band) and the joint-limit ratios over
    time: |speed| / limit and |torque| / limit per joint, and the distance to the position limits."""
    from meshdmp.client.robot.iiwa import IIWA14_LIMITS, moving_mean

    plt = pyplot()
    h = run.history
    t = h["t"]
    lim = IIWA14_LIMITS
    fig, ax = plt.subplots(4, 1, figsize=(9, 10), sharex=True)
    f = moving_mean(h["force"], 20)
    target = run.tracking.force_target
    ax[0].fill_between(t, 0.7 * target, 1.3 * target, color="tab:green", alpha=0.15,
                       label="10 N +- 30 %")
    ax[0].plot(t, h["force"], color="0.7", lw=0.5, label="contact force (1 ms)")
    ax[0].plot(t, f, color="k", lw=1.0, label="20 ms mean")
    ax[0].set_ylabel("normal force (N)")
    ax[0].legend(fontsize=7, ncol=3, loc="upper right")
    colors = plt.cm.tab10(np.arange(7))
    for j in range(7):
        ax[1].plot(t, np.abs(h["qd"][:, j]) / lim.speed[j], color=colors[j], lw=0.8, label=f"A{j + 1}")
        ax[2].plot(t, np.abs(h["tau"][:, j]) / lim.torque[j], color=colors[j], lw=0.8)
        margin = np.minimum(h["q"][:, j] - lim.lower[j], lim.upper[j] - h["q"][:, j])
        ax[3].plot(t, np.degrees(margin), color=colors[j], lw=0.8)
    for a in ax[1:3]:
        a.axhline(1.0, color="r", lw=1.0, ls="--")
    ax[1].set_ylabel("|joint speed| / limit")
    ax[1].legend(fontsize=7, ncol=7, loc="upper right")
    ax[2].set_ylabel("|torque| / limit")
    ax[3].axhline(0.0, color="r", lw=1.0, ls="--")
    ax[3].set_ylabel("to position limit (deg)")
    ax[3].set_xlabel("time (s)")
    ax[0].set_title(title, fontsize=9)
    return save_png(fig, out)


def plot_crest_poses(mesh: Mesh, run, out, *, title: str, n_poses: int = 5) -> Path:
    """Fig. 4: the arm crossing the crest, ``n_poses`` snapshots around the first crossing of
    the crest line (``y = 0.4 x^2`` on the built-in fender): the whole arm in 3-D, and the
    tool (TCP to flange) over the surface's cross-section."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    from meshdmp.surfaces import fender_function

    plt = pyplot()
    A = run.arm
    tcp = A[:, -1]
    d = tcp[:, 1] - 0.4 * tcp[:, 0] ** 2
    k = np.flatnonzero(np.sign(d[1:]) != np.sign(d[:-1]))
    k0 = int(k[0]) if len(k) else len(A) // 2
    # snapshots spread over the crest's rounded band (|d| < 2 crest widths)
    band = np.flatnonzero(np.abs(d) < 0.12)
    seg = band[(band >= k0 - 40) & (band <= k0 + 40)]
    lo = seg[0] if len(seg) else max(0, k0 - 10)
    hi = seg[-1] if len(seg) else min(len(A) - 1, k0 + 10)
    # the stretch of contiguous samples around the crossing
    while lo > 0 and abs(d[lo - 1]) < 0.06 and k0 - lo < 40:
        lo -= 1
    idx = np.unique(np.linspace(max(lo, k0 - 12), min(hi, k0 + 12), n_poses).astype(int))
    fig = plt.figure(figsize=(13, 5.5))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    V, F = mesh.vertices, mesh.faces[::2]
    ax.add_collection3d(Poly3DCollection(V[F], facecolors=(0.7, 0.72, 0.75, 0.35), edgecolors="none"))
    cmap = plt.cm.viridis(np.linspace(0, 1, len(idx)))
    for c, i in zip(cmap, idx):
        ax.plot(*A[i].T, "-o", color=c, lw=3, ms=3, label=f"t = {run.arm_t[i]:.2f} s")
    ax.plot(*tcp[max(0, k0 - 60):k0 + 60].T, color="tab:blue", lw=1.0)
    allp = np.vstack([V, A[idx].reshape(-1, 3)])
    frame_cube(ax, 0.5 * (allp.min(0) + allp.max(0)), 0.5 * (allp.max(0) - allp.min(0)).max())
    ax.set_title("the arm (base -> joints -> flange -> TCP)", fontsize=9)
    ax.legend(fontsize=7, loc="upper left")
    ax2 = fig.add_subplot(1, 2, 2)
    x_mid = float(np.mean(tcp[idx, 0]))
    y = np.linspace(-0.15, 0.15, 300)
    ax2.plot(y, fender_function(np.full_like(y, x_mid), y), color="0.3", lw=1.5,
             label=f"surface at x = {x_mid * 1e3:.0f} mm")
    for c, i in zip(cmap, idx):
        tool = A[i, -2:]  # flange, TCP
        ax2.plot(tool[:, 1], tool[:, 2], "-", color=c, lw=3)
        ax2.plot(tool[1, 1], tool[1, 2], "o", color=c, ms=5)
    ax2.axvline(0.4 * x_mid ** 2, color="tab:purple", lw=0.8, ls=":", label="crest")
    ax2.set_aspect("equal")
    ax2.set_xlabel("y (m, across the crest)")
    ax2.set_ylabel("z (m)")
    ax2.set_title("the tool (flange -> TCP) following the surface normal over the crest", fontsize=9)
    ax2.legend(fontsize=7, loc="upper right")
    fig.suptitle(title, fontsize=10)
    return save_png(fig, out)


def plot_iiwa_tracking_and_limits(run, out: Path, label: str, *, tracking_title: str,
                                  limits_title: str) -> list[Path]:
    """The two figures of one iiwa14 run: ``out/<label>_tracking.png`` (commanded vs followed
    pose over time, :func:`meshdmp.apps.plots.plot_tracking`) and
    ``out/<label>_force_limits.png`` (:func:`plot_iiwa_run`)."""
    h = run.history
    return [plot_tracking(h["t"], h["commanded_position"], h["followed_position"],
                          out / f"{label}_tracking.png",
                          commanded_orientation=h["commanded_orientation"],
                          followed_orientation=h["followed_orientation"], title=tracking_title),
            plot_iiwa_run(run, out / f"{label}_force_limits.png", title=limits_title)]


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
    res.rows.append(_iiwa_row(f"ellipse, fixed centre, {t_fixed:g} s", traj, run, mesh))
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
    res.rows.append(_iiwa_row(f"circle, centre moving, {t_moving:g} s", traj2, run2, mesh))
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


EXPERIMENTS: dict[str, Callable[..., ExperimentResult]] = {
    "paper_surface": run_paper_surface,
    "frames": run_frames,
    "fig2": run_fig2,
    "fender": run_fender,
    "iiwa_fender": run_iiwa_fender,
}


def run(out, only=None, *, shared=None, quick: bool = False, echo: Callable[[str], None] | None = None
        ) -> list[ExperimentResult]:
    """Run the experiments named in ``only`` (default all), write PNGs and ``results.json`` to ``out``.

    Parameters
    ----------
    out : path
        Folder for the pictures and ``results.json``.
    only : iterable of str, optional
        Names from :data:`EXPERIMENTS`.
    shared : path, optional
        The real-mesh folder (default :func:`default_shared`).
    quick : bool
        dt = 2 ms, shorter fender runs (and iiwa runs of 3 s / 6 s), no 24k-vertex torus.
    echo : callable, optional
        Called with each experiment's printed report as it finishes.
    """
    names = list(EXPERIMENTS) if not only else list(only)
    unknown = [n for n in names if n not in EXPERIMENTS]
    if unknown:
        raise ValueError(f"unknown experiment(s) {', '.join(unknown)}; choose from {', '.join(EXPERIMENTS)}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    results = []
    for name in names:
        r = EXPERIMENTS[name](out, shared=shared, quick=quick)
        results.append(r)
        if echo is not None:
            echo(report(r))
    (out / "results.json").write_text(json.dumps([r.to_dict() for r in results], indent=1, default=_json_default))
    return results


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def report(r: ExperimentResult) -> str:
    """The printed form of one experiment: title, table, notes, figures, time."""
    lines = [f"== {r.name}: {r.title}", r.table()]
    if r.skipped:
        lines.append(f"SKIPPED: {r.skipped}")
    lines += [f"note: {n}" for n in r.notes]
    lines += [f"figure: {p}" for p in r.figures]
    lines.append(f"({r.seconds:.1f} s)")
    return "\n".join(lines) + "\n"
