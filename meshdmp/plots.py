"""PNG pictures: commanded vs followed pose (paper Fig. 3(b)/5(b)) and the path on the mesh.

matplotlib is imported lazily with the ``Agg`` backend (no display needed).
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

import numpy as np

__all__ = ["plot_path_on_mesh", "plot_recording", "plot_tracking"]

_AXES = ("x", "y", "z")
_COLORS = ("tab:red", "tab:green", "tab:blue")


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _relative_rotvec(q: np.ndarray, ref: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return (Rotation.from_quat(ref).inv() * Rotation.from_quat(q)).as_rotvec()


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
    plt = _plt()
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
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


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
    plt = _plt()
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    V = np.asarray(vertices, dtype=float)
    F = np.asarray(faces, dtype=np.int64)
    if len(F) > max_faces:
        F = F[:: int(np.ceil(len(F) / max_faces))]
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    tri = V[F]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    shade = 0.45 + 0.45 * np.abs(n @ np.array([0.3, 0.4, 0.87]))
    coll = Poly3DCollection(tri, facecolors=np.c_[shade, shade, shade * 1.02, np.full(len(F), 0.35)],
                            edgecolors="none")
    ax.add_collection3d(coll)
    palette = ("tab:blue", "tab:orange", "tab:purple", "tab:green", "tab:red")
    for i, (name, P) in enumerate(paths.items()):
        P = np.asarray(P, dtype=float).reshape(-1, 3)
        if len(P):
            ax.plot(P[:, 0], P[:, 1], P[:, 2], color=palette[i % len(palette)], lw=1.3, label=name)
    lo, hi = V.min(axis=0), V.max(axis=0)
    for k, A in enumerate(arms):
        A = np.asarray(A, dtype=float).reshape(-1, 3)
        shade = 0.25 + 0.6 * k / max(1, len(arms) - 1)
        ax.plot(A[:, 0], A[:, 1], A[:, 2], "-o", color=(0.3 + 0.5 * shade, 0.3, 0.3),
                lw=4, ms=4, alpha=0.8, label="arm" if k == 0 else None)
        lo, hi = np.minimum(lo, A.min(axis=0)), np.maximum(hi, A.max(axis=0))
    c, r = (lo + hi) / 2, (hi - lo).max() / 2
    ax.set_xlim(c[0] - r, c[0] + r)
    ax.set_ylim(c[1] - r, c[1] + r)
    ax.set_zlim(c[2] - r, c[2] + r)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    if paths or len(arms):
        ax.legend(fontsize=8, loc="upper right")
    if title:
        ax.set_title(title)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def plot_recording(path, out) -> list[Path]:
    """Pictures of an MCAP recording (see :mod:`meshdmp.recording`).

    Writes ``out`` (commanded ``/setpoints`` vs followed ``/robot/pose`` over time)
    when both topics are present, and ``<out stem>-3d.png`` (the ``/mesh`` scene
    with ``/plan``, ``/setpoints`` and ``/robot/pose`` paths, and five poses of the arm from
    ``/robot/arm`` when recorded) when the mesh is.

    Returns
    -------
    list of Path
        The files written.
    """
    from .recording import read_recording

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
