"""PNG pictures: commanded vs followed pose (paper Fig. 3(b)/5(b)) and the path on the mesh.

matplotlib is imported lazily with the ``Agg`` backend (no display needed).
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

import numpy as np

from meshdmp.rotations import quat_conjugate_many, quat_multiply_many, quat_to_rotvec_many

__all__ = ["plot_path_on_mesh", "plot_recording", "plot_rollout", "plot_tracking", "centre_coordinates",
           "pattern_frame", "pyplot", "save_png", "draw_faces", "frame_cube"]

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
