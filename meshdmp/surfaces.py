"""Built-in surfaces and demonstrations, generated in code (no files needed).

==================  ==========================================================
``plane``           flat square with an irregular (jittered Delaunay) triangulation
``cylinder``        open cylinder (two boundary loops)
``sphere``          icosphere (subdivision 5 by default)
``torus``           torus R=2, r=1
``paper_surface``   the paper's §IV-A graph surface on a 28x28 grid (784 v / 1458 f)
``panel``           the same surface at workpiece scale: 0.4 m x 0.4 m, 0.15 m relief
                    (the service demo's part: its figure-8 moves at ~0.35 m/s)
==================  ==========================================================
"""

from __future__ import annotations

import numpy as np

from .mesh import Mesh

BUILTIN = ("paper_surface", "panel", "plane", "cylinder", "sphere", "torus")
#: metres per paper-surface unit for the ``panel``
PANEL_SCALE = 0.1


def _grid_faces(nu: int, nv: int, wrap_u: bool = False, wrap_v: bool = False) -> np.ndarray:
    """Two triangles per cell of an (nu x nv) vertex grid, index = i * nv + j."""
    iu = np.arange(nu if wrap_u else nu - 1)
    jv = np.arange(nv if wrap_v else nv - 1)
    i, j = np.meshgrid(iu, jv, indexing="ij")
    i, j = i.ravel(), j.ravel()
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


def plane(size: float = 4.0, n: int = 25, jitter: float = 0.35, seed: int = 2235) -> Mesh:
    """Flat square ``[-size/2, size/2]^2`` at z = 0, irregularly triangulated."""
    from scipy.spatial import Delaunay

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
    import trimesh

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


_FACTORIES = {
    "paper_surface": paper_surface,
    "panel": panel,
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
        from .errors import InvalidMeshError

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


#: peak speed (m/s) of the planning service's built-in figure-8, well inside the bridge's
#: default 1 m/s (a polishing speed; relief and the skill's reproduction add a little)
BUILTIN_DEMO_SPEED = 0.25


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
