"""PNG pictures: commanded vs followed pose (paper Fig. 3(b)/5(b)), the path on the mesh, and
the pictures of ``meshdmp paper`` (Fig. 1, 2, 4, 5, the frames' error growth, an iiwa14 run's
force and joint-limit margins).

All drawing of the project is in this one module (the only matplotlib user), which is why it
stays one file beyond ~600 lines. matplotlib is imported lazily with the ``Agg`` backend (no
display needed).
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

import numpy as np

from meshdmp.mesh import Mesh
from meshdmp.rotations import quat_conjugate_many, quat_multiply_many, quat_to_rotvec_many

__all__ = ["plot_path_on_mesh", "plot_recording", "plot_rollout", "plot_tracking", "centre_coordinates",
           "pattern_frame", "pyplot", "save_png", "draw_faces", "frame_cube",
           "DEMO_STYLE", "ROLLOUT_STYLE", "plot_paths_3d", "plot_time_series", "plot_top_view",
           "plot_error_growth", "plot_iiwa_run", "plot_crest_poses", "plot_iiwa_tracking_and_limits"]

_AXES = ("x", "y", "z")
_COLORS = ("tab:red", "tab:green", "tab:blue")


def pyplot():
    """``matplotlib.pyplot`` on the ``Agg`` backend (files only, no display needed)."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def save_png(fig, out, *, tight: bool = True) -> Path:
    """Write ``fig`` as a PNG at ``out`` (creating its folder; after ``tight_layout`` when
    ``tight``) and close it; returns ``Path(out)``."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if tight:
        fig.tight_layout()
    fig.savefig(out, dpi=110)
    pyplot().close(fig)
    return out


def draw_faces(ax, tri: np.ndarray, *, light, shade: tuple[float, float] = (0.45, 0.45),
               alpha: float = 0.35, blue: float = 1.0) -> None:
    """Triangles as shaded translucent faces on a 3-D axis.

    Parameters
    ----------
    tri : array, shape (k, 3, 3)
        The triangles' corners.
    light : array, shape (3,)
        Each face's grey level is ``shade[0] + shade[1] * |n . light|`` (n its unit normal).
    alpha : float
        Opacity.
    blue : float
        The blue channel is the grey level times this (a slight tint when > 1).
    """
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    grey = shade[0] + shade[1] * np.abs(n @ np.asarray(light, dtype=float))
    ax.add_collection3d(Poly3DCollection(
        tri, facecolors=np.c_[grey, grey, grey * blue, np.full(len(tri), alpha)], edgecolors="none"))


def frame_cube(ax, centre, half: float) -> None:
    """Equal axes on a 3-D axis: the cube of half size ``half`` around ``centre`` (3,)."""
    c = np.asarray(centre, dtype=float)
    ax.set_xlim(c[0] - half, c[0] + half)
    ax.set_ylim(c[1] - half, c[1] + half)
    ax.set_zlim(c[2] - half, c[2] + half)
    ax.set_box_aspect((1, 1, 1))


def _relative_rotvec(q: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Rotation vectors (n, 3) of ``ref^-1 q``: the turn from ``ref`` in ``ref``'s frame."""
    return quat_to_rotvec_many(quat_multiply_many(quat_conjugate_many(ref), q))


def plot_tracking(t, commanded_position, followed_position, out, *, commanded_orientation=None,
                  followed_orientation=None, title: str | None = None) -> Path:
    """Commanded (dashed) and followed (solid) pose over time, like the paper's Fig. 3(b).

    Parameters
    ----------
    t : array, shape (n,)
        Seconds.
    commanded_position, followed_position : array, shape (n, 3)
        Metres.
    out : path
        PNG file to write.
    commanded_orientation, followed_orientation : array, shape (n, 4), optional
        Quaternions x y z w; plotted as rotation vectors relative to the first
        commanded orientation (continuous, unlike Euler angles near the tool's
        z-down pose).
    title : str, optional

    Returns
    -------
    Path
        ``out``.
    """
    plt = pyplot()
    t = np.asarray(t, dtype=float)
    cp = np.asarray(commanded_position, dtype=float)
    fp = np.asarray(followed_position, dtype=float)
    has_q = commanded_orientation is not None and followed_orientation is not None and len(t)
    rows = 3 if has_q else 2
    fig, ax = plt.subplots(rows, 1, figsize=(9, 2.6 * rows), sharex=True)
    for i in range(3):
        ax[0].plot(t, cp[:, i], "--", color=_COLORS[i], lw=1.2, label=f"{_AXES[i]} commanded")
        ax[0].plot(t, fp[:, i], "-", color=_COLORS[i], lw=0.9, alpha=0.8, label=f"{_AXES[i]} followed")
    ax[0].set_ylabel("position (m)")
    ax[0].legend(ncol=3, fontsize=7, loc="upper right")
    err = np.linalg.norm(cp - fp, axis=1) * 1e3
    ax[1].plot(t, err, color="k", lw=0.9)
    ax[1].set_ylabel("position error (mm)")
    if has_q:
        cq = np.asarray(commanded_orientation, dtype=float)
        fq = np.asarray(followed_orientation, dtype=float)
        ref = cq[0]
        rc, rf = _relative_rotvec(cq, ref), _relative_rotvec(fq, ref)
        for i in range(3):
            ax[2].plot(t, rc[:, i], "--", color=_COLORS[i], lw=1.2, label=f"r{_AXES[i]} commanded")
            ax[2].plot(t, rf[:, i], "-", color=_COLORS[i], lw=0.9, alpha=0.8, label=f"r{_AXES[i]} followed")
        ax[2].set_ylabel("orientation (rad,\nrot. vector vs start)")
        ax[2].legend(ncol=3, fontsize=7, loc="upper right")
    ax[-1].set_xlabel("time (s)")
    if title:
        ax[0].set_title(title)
    return save_png(fig, out)


def _draw_mesh(ax, V: np.ndarray, F: np.ndarray, paths: Mapping[str, np.ndarray], *,
               around: tuple[np.ndarray, float] | None, max_faces: int) -> None:
    """Shaded translucent mesh and paths on a 3-D axis, with equal axes.

    ``around = (centre (3,), half_size)`` frames the cube of that half size (only the faces
    that reach into it are drawn); None frames the whole mesh.
    """
    if around is not None:
        c, r = np.asarray(around[0], dtype=float), float(around[1])
        tri = V[F]
        inside = (tri.max(axis=1) >= c - r).all(axis=1) & (tri.min(axis=1) <= c + r).all(axis=1)
        F = F[inside]
    else:
        lo, hi = V.min(axis=0), V.max(axis=0)
        c, r = (lo + hi) / 2, (hi - lo).max() / 2
    if len(F) > max_faces:
        F = F[:: int(np.ceil(len(F) / max_faces))]
    draw_faces(ax, V[F], light=[0.3, 0.4, 0.87], blue=1.02)
    palette = ("tab:blue", "tab:orange", "tab:purple", "tab:green", "tab:red")
    for i, (name, P) in enumerate(paths.items()):
        P = np.asarray(P, dtype=float).reshape(-1, 3)
        if len(P):
            ax.plot(P[:, 0], P[:, 1], P[:, 2], color=palette[i % len(palette)], lw=1.3, label=name)
    frame_cube(ax, c, r)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    if paths:
        ax.legend(fontsize=8, loc="upper left")  # "best" is slow (and warns) on big meshes


def plot_path_on_mesh(vertices, faces, paths: Mapping[str, np.ndarray], out, *,
                      title: str | None = None, max_faces: int = 40_000, arms=()) -> Path:
    """The mesh (shaded, translucent) with paths drawn on it, in 3-D (and an arm's poses).

    Parameters
    ----------
    vertices : array, shape (n, 3)
    faces : array, shape (m, 3)
    paths : mapping of name -> array, shape (k, 3)
        E.g. ``{"plan": traj.positions, "followed": ...}``.
    out : path
        PNG file to write.
    max_faces : int
        Larger meshes are drawn with every n-th face (the picture, not the data).
    arms : sequence of array, shape (k, 3)
        Arm poses to draw (joint origins from base to tool tip, e.g. ``/robot/arm``); the
        view then takes in the arm.
    """
    plt = pyplot()
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    V = np.asarray(vertices, dtype=float)
    _draw_mesh(ax, V, np.asarray(faces, dtype=np.int64), paths, around=None, max_faces=max_faces)
    if len(arms):
        lo, hi = V.min(axis=0), V.max(axis=0)
        for k, A in enumerate(arms):
            A = np.asarray(A, dtype=float).reshape(-1, 3)
            shade = 0.25 + 0.6 * k / max(1, len(arms) - 1)
            ax.plot(A[:, 0], A[:, 1], A[:, 2], "-o", color=(0.3 + 0.5 * shade, 0.3, 0.3),
                    lw=4, ms=4, alpha=0.8, label="arm" if k == 0 else None)
            lo, hi = np.minimum(lo, A.min(axis=0)), np.maximum(hi, A.max(axis=0))
        frame_cube(ax, (lo + hi) / 2, (hi - lo).max() / 2)
        ax.legend(fontsize=8, loc="upper left")
    if title:
        ax.set_title(title)
    return save_png(fig, out, tight=False)


def centre_coordinates(mesh, centre, points, e1=None) -> tuple[np.ndarray, np.ndarray]:
    """The points in the centre's geodesic coordinates: ``Log_g(y)`` in a frame of ``T_g``.

    ``Log_g(y) = -P_{y->g} Log_y(g)`` (the geodesic from g to y, reversed and carried to g).

    Parameters
    ----------
    mesh : Mesh
    centre : point or SurfacePoint
        The centre ``g``.
    points : array, shape (k, 3)
        Points on the surface.
    e1 : array, shape (3,), optional
        First axis of the frame (projected onto ``T_g``); default: towards the first point.

    Returns
    -------
    uv : ndarray, shape (k, 2)
        Coordinates along ``e1`` and ``n x e1`` (m).
    frame : ndarray, shape (3, 2)
        ``[e1, n x e1]``.
    """
    g = mesh.surface_point(centre)
    L = np.array([-mesh.transport(y, g, mesh.log(y, g)) for y in np.asarray(points, float)])
    n = mesh.normal(g)
    a = L[0] if e1 is None else np.asarray(e1, dtype=float)
    a = a - (a @ n) * n
    if np.linalg.norm(a) < 1e-15:
        a = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    E = np.stack([a, np.cross(n, a)], axis=1)
    return L @ E, E


def pattern_frame(positions, mesh) -> tuple[np.ndarray, float]:
    """The cube (centre (3,), half size, m) that frames a path: its bounding box plus 20 %,
    at least two mean edge lengths wide."""
    P = np.asarray(positions, dtype=float)
    lo, hi = P.min(axis=0), P.max(axis=0)
    return (lo + hi) / 2, 0.6 * max(float((hi - lo).max()), 2 * mesh.mean_edge_length)


def plot_rollout(mesh, traj, out, *, skill=None, demo=None, title: str | None = None,
                 max_points: int = 600) -> Path:
    """A rollout framed for the pattern, and the pattern in the centre's geodesic coordinates.

    Left: the path in 3-D with equal axes, framed around the pattern (not the whole part),
    with the mesh patch around it. Right: the path in ``Log_g`` coordinates of its (first)
    centre, over the demonstration's (``demo``: samples on ``mesh``) and, with ``skill``,
    over the learned pattern at the same size (the skill rolled out on a plane from a start
    at the same distance: the Euclidean DMP the skill is on a flat part).

    Parameters
    ----------
    mesh : Mesh
    traj : Trajectory
        ``positions`` (n, 3), ``centres`` (n, 3), ``t`` (n,).
    out : path
        PNG file to write.
    skill : MeshDMP, optional
    demo : array, shape (m, 3), optional
    max_points : int
        At most this many samples per path go into the ``Log_g`` picture.
    """
    plt = pyplot()
    P = np.asarray(traj.positions, dtype=float)
    g = np.asarray(traj.centres[0], dtype=float)
    fig = plt.figure(figsize=(12, 5.4))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    paths = {"MeshDMP": P}
    if demo is not None:
        paths = {"demonstration": np.asarray(demo, float), **paths}
    _draw_mesh(ax, mesh.vertices, mesh.faces, paths, around=pattern_frame(P, mesh),
               max_faces=40_000)
    ax.scatter(*g, color="k", s=12)
    hit = np.asarray(getattr(traj, "hit_boundary", np.zeros(len(P), bool)), bool)
    if hit.any():
        ax.scatter(*P[hit].T, color="tab:red", s=4, label=f"boundary hits ({int(hit.sum())})")
        ax.legend(fontsize=8, loc="upper left")
    n = mesh.normal(g)  # look at the pattern from above the surface, tilted
    elev = float(min(abs(np.degrees(np.arcsin(np.clip(n[2], -1, 1)))), 55.0))
    azim = float(np.degrees(np.arctan2(n[1], n[0]))) if abs(n[2]) < 0.95 else -60.0
    ax.view_init(elev=elev, azim=azim)
    ax.set_title(title or f"MeshDMP on {mesh.name}")
    ax2 = fig.add_subplot(1, 2, 2)

    def thin(X):
        X = np.asarray(X, float)
        return X[:: max(1, -(-len(X) // max_points))]

    uv, E = centre_coordinates(mesh, g, thin(P))
    if skill is not None:
        from meshdmp import surfaces

        d = float(np.linalg.norm(uv[0]))
        plane = surfaces.plane(size=max(8 * d, 1e-3), n=9, jitter=0.0)
        ref = skill.rollout(plane, start=[d, 0.0, 0.0], centre=[0.0, 0.0, 0.0],
                            duration=skill.period_, dt=0.002)
        R, _ = centre_coordinates(plane, [0.0, 0.0, 0.0], thin(ref.positions))
        ax2.plot(R[:, 0], R[:, 1], ":", color="0.45", lw=1.4, label="learned pattern (on a plane)")
    if demo is not None:
        dv, _ = centre_coordinates(mesh, g, thin(demo), e1=E[:, 0])
        ax2.plot(dv[:, 0], dv[:, 1], "--", color="tab:orange", lw=1.2, label="demonstration")
    ax2.plot(uv[:, 0], uv[:, 1], color="tab:blue", lw=1.0, label="MeshDMP")
    ax2.plot([0], [0], "k+", ms=10)
    ax2.set_aspect("equal", adjustable="datalim")
    ax2.set_xlabel("Log_g, e1 (m): towards the start")
    ax2.set_ylabel("Log_g, e2 = n x e1 (m)")
    ax2.set_title("in the centre's geodesic coordinates")
    ax2.legend(fontsize=8, loc="upper right")
    ax2.grid(alpha=0.3)
    return save_png(fig, out)


def plot_recording(path, out) -> list[Path]:
    """Pictures of an MCAP recording (see :mod:`meshdmp.protocol.recording`).

    Writes ``out`` (commanded ``/setpoints`` vs followed ``/robot/pose`` over time)
    when both topics are present, and ``<out stem>-3d.png`` (the ``/mesh`` scene
    with ``/plan``, ``/setpoints`` and ``/robot/pose`` paths, and five poses of the arm from
    ``/robot/arm`` when recorded) when the mesh is.

    Returns
    -------
    list of Path
        The files written.
    """
    from meshdmp.protocol.recording import read_recording

    rec = read_recording(path)
    topics = rec.topics()
    out = Path(out)
    written: list[Path] = []
    paths: dict[str, np.ndarray] = {}
    if "/setpoints" in topics:
        tc, cp, cq = rec.poses("/setpoints")
        paths["commanded"] = cp
        if "/robot/pose" in topics:
            tf, fp, fq = rec.poses("/robot/pose")
            # the bridge records both at the same ticks; match by time stamp anyway
            common, ic, jf = np.intersect1d(tc, tf, assume_unique=False, return_indices=True)
            if len(common):
                t = (common - common[0]) / 1e9
                written.append(plot_tracking(t, cp[ic], fp[jf], out, commanded_orientation=cq[ic],
                                             followed_orientation=fq[jf],
                                             title=f"{Path(path).name}: commanded (dashed) vs followed"))
            paths["followed"] = fp
    for _, msg in rec.decoded("/plan") if "/plan" in topics else []:
        for ent in msg["entities"]:
            for line in ent["lines"]:
                paths[ent["id"]] = np.array([[p["x"], p["y"], p["z"]] for p in line["points"]])
    if "/mesh" in topics:
        (_, msg), *_ = rec.decoded("/mesh")
        ent = msg["entities"][0]
        if ent["triangles"]:
            tri = ent["triangles"][0]
            V = np.array([[p["x"], p["y"], p["z"]] for p in tri["points"]])
            F = np.reshape(tri["indices"], (-1, 3)) if tri["indices"] else \
                np.arange(len(V)).reshape(-1, 3)
            arms = []
            if "/robot/arm" in topics:
                snaps = rec.decoded("/robot/arm")
                for i in np.linspace(0, len(snaps) - 1, min(5, len(snaps))).astype(int):
                    line = snaps[i][1]["entities"][0]["lines"][0]
                    arms.append(np.array([[p["x"], p["y"], p["z"]] for p in line["points"]]))
            out3 = out.with_name(out.stem + "-3d" + out.suffix)
            written.append(plot_path_on_mesh(V, F, paths, out3, title=Path(path).name, arms=arms))
    return written


# ------------------------------------------------------------------ the paper's pictures (meshdmp paper)
#: how the paper's pictures draw a demonstration and a MeshDMP rollout
DEMO_STYLE = dict(color="tab:orange", lw=2.0, ls="--")
ROLLOUT_STYLE = dict(color="tab:blue", lw=1.1)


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


def plot_error_growth(series: dict, out, *, title: str) -> Path:
    """|rollout - demonstration| over time on a log scale, one line per (alpha, frame) of
    ``series`` ({(alpha, frame): (t, error)}): solid for the centre frame, dashed otherwise."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 4))
    for (alpha, frame), (tt, e) in series.items():
        ax.semilogy(tt, np.maximum(e, 1e-16), lw=1, ls="-" if frame == "centre" else "--",
                    label=f"{frame}, alpha {alpha:g}")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("|rollout - demonstration| (m)")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7, ncol=3)
    ax.grid(True, alpha=0.3)
    return save_png(fig, out)


def plot_iiwa_run(run, out, *, title: str) -> Path:
    """Contact force (20 ms mean, with the 10 N +- 30 % band) and the joint-limit ratios over
    time: |speed| / limit and |torque| / limit per joint, and the distance to the position limits."""
    from meshdmp.client.robot import IIWA14_LIMITS
    from meshdmp.client.robot.iiwa_tracking import moving_mean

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
    pose over time, :func:`plot_tracking`) and
    ``out/<label>_force_limits.png`` (:func:`plot_iiwa_run`)."""
    h = run.history
    return [plot_tracking(h["t"], h["commanded_position"], h["followed_position"],
                          out / f"{label}_tracking.png",
                          commanded_orientation=h["commanded_orientation"],
                          followed_orientation=h["followed_orientation"], title=tracking_title),
            plot_iiwa_run(run, out / f"{label}_force_limits.png", title=limits_title)]
