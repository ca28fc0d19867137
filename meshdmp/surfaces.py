"""Built-in surfaces and demonstrations, generated in code (no files needed).

==================  ==========================================================
``plane``           flat square with an irregular (jittered Delaunay) triangulation
``cylinder``        open cylinder (two boundary loops)
``sphere``          icosphere (subdivision 5 by default)
``torus``           torus R=2, r=1
``paper_surface``   the paper's §IV-A graph surface on a 28x28 grid (784 v / 1458 f)
``panel``           the same surface at workpiece scale: 0.4 m x 0.4 m, 0.15 m relief
                    (the service demo's part: its figure-8 moves at ~0.35 m/s)
``fender``          a car-fender-like part, 0.5 m x 0.3 m: doubly curved (convex both
                    ways) with a rounded crest along its length (the paper's §IV-B
                    workpiece, generated in code; :func:`fender`)
==================  ==========================================================
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from .errors import InvalidMeshError
from .mesh import Mesh

BUILTIN = ("paper_surface", "panel", "fender", "plane", "cylinder", "sphere", "torus")
#: metres per paper-surface unit for the ``panel``
PANEL_SCALE = 0.1


def _grid_faces(nu: int, nv: int, wrap_u: bool = False, wrap_v: bool = False) -> np.ndarray:
    """Two triangles per cell of an (nu x nv) vertex grid, index = i * nv + j."""
    iu = np.arange(nu if wrap_u else nu - 1)
    jv = np.arange(nv if wrap_v else nv - 1)
    gi, gj = np.meshgrid(iu, jv, indexing="ij")
    i, j = gi.ravel(), gj.ravel()
    i1, j1 = (i + 1) % nu, (j + 1) % nv
    a, b, c, d = i * nv + j, i1 * nv + j, i1 * nv + j1, i * nv + j1
    return np.vstack([np.column_stack([a, b, c]), np.column_stack([a, c, d])])


def paper_function(x, y):
    """f(x, y) = exp(-(x-1)^2 y^2) - 0.5 exp(-(x+1)^2 y^2) (paper §IV-A)."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    return np.exp(-((x - 1) ** 2) * y**2) - 0.5 * np.exp(-((x + 1) ** 2) * y**2)


def paper_surface(n: int = 28, extent: float = 2.0) -> Mesh:
    """The paper's generated surface: ``(x, y, f(x, y))`` on an ``n x n`` grid over
    ``[-extent, extent]^2`` (784 vertices / 1458 faces for n = 28)."""
    u = np.linspace(-extent, extent, n)
    X, Y = np.meshgrid(u, u, indexing="ij")
    V = np.column_stack([X.ravel(), Y.ravel(), paper_function(X, Y).ravel()])
    return Mesh(V, _grid_faces(n, n), name="paper_surface")


def panel(n: int = 64) -> Mesh:
    """The paper surface scaled to a workpiece: ``PANEL_SCALE`` m per unit (0.4 m square),
    on a finer grid than the paper's (64 x 64: 6 mm triangles, so the tool normal turns smoothly)."""
    m = paper_surface(n)
    return Mesh(m.vertices * PANEL_SCALE, m.faces, name="panel")


#: the fender's crest: flank slope (rise per run) and rounding half-width (m); the normal turns
#: by 2 atan(FENDER_CREST_SLOPE) = 33 deg across the crest, at a curvature of up to
#: slope / width = 3.75 /m there (a 0.27 m radius: a tool crossing it at 0.15 m/s turns at 0.56 rad/s,
#: which the iiwa's wrist follows within its joint speed limits)
FENDER_CREST_SLOPE = 0.3
FENDER_CREST_WIDTH = 0.08


def fender_function(x, y):
    """Height of the :func:`fender` (m) over ``(x, y)`` (m): ``x`` along the crest, ``y`` across it.

    ``z = -x^2 / (2 * 0.8) - y^2 / (2 * 1.2) - s (sqrt(d^2 + w^2) - w)`` with ``d = y - 0.4 x^2``
    the distance across the (slightly bent) crest line, ``s`` = :data:`FENDER_CREST_SLOPE`,
    ``w`` = :data:`FENDER_CREST_WIDTH`: convex along (0.8 m radius) and across (1.2 m), and a crest
    whose flanks fall at slope ``s``.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    d = y - 0.4 * x**2
    s, w = FENDER_CREST_SLOPE, FENDER_CREST_WIDTH
    return -(x**2) / 1.6 - y**2 / 2.4 - s * (np.sqrt(d**2 + w**2) - w)


def fender(length: float = 0.5, width: float = 0.3, spacing: float = 0.005) -> Mesh:
    """A car-fender-like open part: :func:`fender_function` on a ``length x width`` grid (m)
    of ``spacing`` (5 mm: 101 x 61 vertices, 12000 faces), centred on the origin, crest at
    ``y = 0.4 x^2`` (its top at the origin, z = 0), normals up (+z)."""
    nu = int(round(length / spacing)) + 1
    nv = int(round(width / spacing)) + 1
    X, Y = np.meshgrid(np.linspace(-length / 2, length / 2, nu),
                       np.linspace(-width / 2, width / 2, nv), indexing="ij")
    V = np.column_stack([X.ravel(), Y.ravel(), fender_function(X, Y).ravel()])
    return Mesh(V, _grid_faces(nu, nv), name="fender")


def plane(size: float = 4.0, n: int = 25, jitter: float = 0.35, seed: int = 2235) -> Mesh:
    """Flat square ``[-size/2, size/2]^2`` at z = 0, irregularly triangulated."""
    from scipy.spatial import Delaunay  # lazy: ~0.6 s to import, only the plane needs it

    rng = np.random.default_rng(seed)
    u = np.linspace(-size / 2, size / 2, n)
    X, Y = np.meshgrid(u, u, indexing="ij")
    P = np.column_stack([X.ravel(), Y.ravel()])
    h = size / (n - 1)
    interior = (np.abs(P) < size / 2 - 1e-9).all(axis=1)
    P[interior] += rng.uniform(-jitter * h, jitter * h, size=(interior.sum(), 2))
    tri = Delaunay(P).simplices
    V = np.column_stack([P, np.zeros(len(P))])
    return Mesh(V, tri, name="plane")


def cylinder(radius: float = 1.0, height: float = 4.0, n_around: int = 96, n_along: int = 49) -> Mesh:
    """Open cylinder about the z axis, ``z`` in ``[-height/2, height/2]``."""
    th = np.linspace(0, 2 * np.pi, n_around, endpoint=False)
    z = np.linspace(-height / 2, height / 2, n_along)
    T, Z = np.meshgrid(th, z, indexing="ij")
    V = np.column_stack([radius * np.cos(T).ravel(), radius * np.sin(T).ravel(), Z.ravel()])
    return Mesh(V, _grid_faces(n_around, n_along, wrap_u=True), name="cylinder")


def sphere(subdivisions: int = 5, radius: float = 1.0) -> Mesh:
    """Icosphere (subdivision 5: 10242 vertices)."""
    import trimesh  # ~0.2 s to import: only for the sphere (import meshdmp does not need it)

    s = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    return Mesh(s.vertices, s.faces, name="sphere")


def torus(R: float = 2.0, r: float = 1.0, n_major: int = 96, n_minor: int = 48) -> Mesh:
    """Torus about the z axis with major radius ``R`` and minor radius ``r``."""
    u = np.linspace(0, 2 * np.pi, n_major, endpoint=False)
    v = np.linspace(0, 2 * np.pi, n_minor, endpoint=False)
    U, W = np.meshgrid(u, v, indexing="ij")
    V = np.column_stack(
        [((R + r * np.cos(W)) * np.cos(U)).ravel(), ((R + r * np.cos(W)) * np.sin(U)).ravel(), (r * np.sin(W)).ravel()]
    )
    return Mesh(V, _grid_faces(n_major, n_minor, wrap_u=True, wrap_v=True), name="torus")


_FACTORIES: dict[str, Callable[..., Mesh]] = {
    "paper_surface": paper_surface,
    "panel": panel,
    "fender": fender,
    "plane": plane,
    "cylinder": cylinder,
    "sphere": sphere,
    "torus": torus,
}


def builtin(name: str, **kwargs) -> Mesh:
    """A built-in surface by name (one of :data:`BUILTIN`)."""
    try:
        factory = _FACTORIES[name]
    except KeyError:
        raise InvalidMeshError(f"unknown built-in surface {name!r}; choose one of {', '.join(BUILTIN)}") from None
    return factory(**kwargs)


# ------------------------------------------------------------------ demonstrations
def figure8(t, period: float = 2.0, amplitude: float = 1.0) -> np.ndarray:
    """Planar figure-8 (lemniscate of Gerono) ``(a cos wt, a/2 sin 2wt)``, shape (n, 2).

    It starts at ``(a, 0)``, away from its centre, and crosses the centre twice
    per period."""
    w = 2 * np.pi / period
    t = np.asarray(t, dtype=float)
    return np.column_stack([amplitude * np.cos(w * t), 0.5 * amplitude * np.sin(2 * w * t)])


def ellipse(t, period: float = 2.0, a: float = 1.0, ratio: float = 4.0) -> np.ndarray:
    """Planar ellipse with semi-axes ``a`` and ``a / ratio``, shape (n, 2)."""
    w = 2 * np.pi / period
    t = np.asarray(t, dtype=float)
    return np.column_stack([a * np.cos(w * t), (a / ratio) * np.sin(w * t)])


def lift(mesh: Mesh, centre, uv: np.ndarray, axis=None) -> np.ndarray:
    """Place planar coordinates ``uv`` (n, 2) in the tangent plane at ``centre``
    (first axis along ``axis`` projected, default world x) and project onto ``mesh``.

    Returns Cartesian positions (n, 3) on the surface."""
    c = mesh.surface_point(centre)
    n = mesh.normal(c)
    a = np.array([1.0, 0.0, 0.0]) if axis is None else np.asarray(axis, dtype=float)
    a = a - (a @ n) * n
    if np.linalg.norm(a) < 1e-9:
        a = np.array([0.0, 1.0, 0.0]) - n[1] * n
    a /= np.linalg.norm(a)
    b = np.cross(n, a)
    X = c.position + uv[:, :1] * a + uv[:, 1:2] * b
    return mesh.project_many(X)[2]


#: peak speed (m/s) of the planning service's built-in figure-8: a polishing speed, inside
#: the bridge's default limits on every built-in mesh (1 m/s; and 6 rad/s of tool turn:
#: 3.2 rad/s on the panel's tightest bump at this speed, 7.4 at 0.25 m/s)
BUILTIN_DEMO_SPEED = 0.15


def builtin_demo_amplitude(mesh: Mesh, period: float = 2.0, *, centred: bool = False,
                           speed: float = BUILTIN_DEMO_SPEED) -> float:
    """Amplitude (m) of the service's built-in figure-8 on ``mesh``: :func:`figure8_demo`'s
    default, capped so that the planar curve peaks at ``speed``.

    The lemniscate ``(a cos wt, a/2 sin 2wt)`` moves at ``a w sqrt(sin^2 wt + cos^2 2wt)``,
    at most ``sqrt(2) a w`` (``w = 2 pi / period``).  ``centred``: a centre is given (the
    default is then 15 % of the diagonal on every mesh).
    """
    if mesh.name in ("paper_surface", "panel") and not centred:
        default = 1.0 if mesh.name == "paper_surface" else PANEL_SCALE
    else:
        default = 0.15 * mesh.diagonal
    return min(default, speed * period / (2 * np.pi * np.sqrt(2.0)))


def figure8_demo(
    mesh: Mesh,
    centre=None,
    period: float = 2.0,
    dt: float = 0.001,
    amplitude: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """One period of a figure-8 demonstration on ``mesh``: ``(t (n,), positions (n, 3))``.

    On the paper surface (and the ``panel``) it is the paper's ``Pi o eta`` (the
    planar curve lifted by ``z = f(x, y)``, amplitude 1 unit = 0.1 m); elsewhere the curve is laid in the tangent plane at
    ``centre`` (default: the vertex nearest the bounding-box centre) and
    projected onto the mesh.  ``amplitude`` defaults to 15 % of the diagonal."""
    t = np.arange(0.0, period, dt)
    if mesh.name in ("paper_surface", "panel") and centre is None:
        k = 1.0 if mesh.name == "paper_surface" else PANEL_SCALE
        a = 1.0 if amplitude is None else amplitude / k
        uv = figure8(t, period, a)
        return t, k * np.column_stack([uv, paper_function(uv[:, 0], uv[:, 1])])
    if centre is None:
        mid = 0.5 * (mesh.vertices.min(axis=0) + mesh.vertices.max(axis=0))
        centre = mesh.vertices[np.argmin(np.linalg.norm(mesh.vertices - mid, axis=1))]
    a = 0.15 * mesh.diagonal if amplitude is None else amplitude
    return t, lift(mesh, centre, figure8(t, period, a))


def figure8_recording(
    mesh: Mesh,
    duration: float = 10.0,
    period: float = 2.0,
    amplitude: float = 0.04,
    step: float = 0.001,
    jitter: float = 0.0,
    noise: float = 0.0,
    hover: float = 0.0,
    period_drift: float = 0.0,
    seed: int = 2235,
):
    """A synthetic kinesthetic recording of a figure-8 on the ``panel`` or ``paper_surface``.

    ``duration`` s of the curve ``Pi o eta`` (as :func:`figure8_demo`, ``amplitude`` m: 8 x 4 cm
    by default), timestamps ``step * (1 + U(-jitter, jitter))`` apart, Gaussian position noise
    ``noise`` (m, per coordinate), the tool tip ``hover`` m above the surface along its normal,
    and a period growing linearly by the fraction ``period_drift`` over the recording.

    Returns ``(t (n,), positions (n, 3), clean)`` where ``clean(phase)`` is the noise-free
    figure-8 on the surface (n, 3) at canonical phases ``phase`` (rad, 0 at ``t = 0``), and
    ``phase_at(t)`` is its attribute mapping times to those phases.
    """
    if mesh.name not in ("paper_surface", "panel"):
        raise ValueError("figure8_recording draws on the paper's graph surface: 'panel' or 'paper_surface'")
    k = 1.0 if mesh.name == "paper_surface" else PANEL_SCALE
    rng = np.random.default_rng(seed)
    n = int(np.ceil(duration / step)) + 2
    t = np.concatenate([[0.0], np.cumsum(step * (1.0 + rng.uniform(-jitter, jitter, n)))])
    t = t[t < duration]

    def phase_at(tt):
        tt = np.asarray(tt, dtype=float)
        if period_drift == 0.0:
            return 2 * np.pi * tt / period
        c = period_drift / duration  # T(t) = period (1 + c t)
        return 2 * np.pi * np.log1p(c * tt) / (period * c)

    def surface(phase, h=0.0):
        uv = figure8(np.asarray(phase) / (2 * np.pi), 1.0, amplitude / k)
        x, y = uv[:, 0], uv[:, 1]
        z = paper_function(x, y)
        if h == 0.0:
            return k * np.column_stack([x, y, z])
        e = 1e-6
        fx = (paper_function(x + e, y) - paper_function(x - e, y)) / (2 * e)
        fy = (paper_function(x, y + e) - paper_function(x, y - e)) / (2 * e)
        nrm = np.column_stack([-fx, -fy, np.ones_like(x)])
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
        return k * np.column_stack([x, y, z]) + h * nrm

    X = surface(phase_at(t), hover) + rng.normal(0.0, noise, (len(t), 3)) if noise else surface(phase_at(t), hover)

    return t, X, CleanCurve(surface, phase_at)


@dataclass(frozen=True)
class CleanCurve:
    """The noise-free curve of a synthetic recording (:func:`figure8_recording`):
    ``curve(phase)`` (n, 3) at canonical phases (rad); ``phase_at(t)`` maps the recording's
    times (s) to those phases."""

    surface: Callable[[np.ndarray], np.ndarray]
    phase_at: Callable[[Any], np.ndarray]

    def __call__(self, phase) -> np.ndarray:
        return self.surface(np.atleast_1d(phase))


#: the fender experiments' ellipse (paper §IV-B: diameter ratio 4): semi-major axis (m) across
#: the crest and period (s); peak speed 2 pi a / T = 0.126 m/s, a polishing speed
FENDER_ELLIPSE = {"semi_major": 0.05, "ratio": 4.0, "period": 2.5}


def fender_ellipse_demo(mesh: Mesh, centre=(0.0, 0.0, 0.0), period: float | None = None,
                        semi_major: float | None = None, ratio: float | None = None,
                        dt: float = 0.001, axis=(0.0, 1.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """One period of the fender experiments' ellipse on ``mesh``: ``(t (n,), positions (n, 3))``.

    The planar ellipse (:func:`ellipse`, :data:`FENDER_ELLIPSE` by default) laid in the tangent
    plane at ``centre`` with its major axis along ``axis`` (default across the :func:`fender`'s
    crest) and projected onto the mesh.
    """
    d = FENDER_ELLIPSE
    period = d["period"] if period is None else float(period)
    a = d["semi_major"] if semi_major is None else float(semi_major)
    ratio = d["ratio"] if ratio is None else float(ratio)
    t = np.arange(0.0, period, dt)
    return t, lift(mesh, centre, ellipse(t, period, a, ratio), axis=np.asarray(axis, float))
