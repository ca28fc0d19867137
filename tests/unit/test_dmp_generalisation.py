"""Acceptance of MeshDMP (issue 3): reproduction, generalisation to other meshes, frames, storage.

* flat plane: a rollout reproduces its demonstration and is, step for step, the
  independent Euclidean rhythmic DMP written below (plain numpy);
* the paper's generated surface: reproduction and no rotation of the orbit;
* a plane-learned skill on tori and the bunny: finite, on the surface, orbit
  scaled by the start's distance, periodic;
* both forcing frames, the velocity frame's instability measured;
* save -> load -> rollout is bit-identical.

The real meshes are read from ``../shared/meshes`` (skipped with the reason when
absent); the built-in torus always runs.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from meshdmp import Mesh, MeshDMP, load_mesh, surfaces
from meshdmp.experiment import (
    cycle_rms,
    cycles,
    face_centre_near,
    orbit_extents,
    orbit_radius,
    plane_skill,
    start_at_distance,
    surface_offset,
)

PERIOD = 2.0
DT = 0.001
ALPHA = 22.0
N_BASIS = 20


# ---------------------------------------------------------------- an independent Euclidean rhythmic DMP
def euclidean_fit(X, dt, g, alpha=ALPHA, beta=ALPHA / 4, n_basis=N_BASIS, width=float(N_BASIS)):
    """Rhythmic DMP ``z' = W (a (b (g - y) - z) + f(phi)), y' = W z, phi' = W`` fitted to one period
    ``X`` (n, d) by least squares on ``exp(h (cos(phi - c_i) - 1))`` (normalised), periodic central
    differences for the velocity and the acceleration."""
    n = len(X)
    omega = 2 * np.pi / (n * dt)
    Xd = (np.roll(X, -1, axis=0) - np.roll(X, 1, axis=0)) / (2 * dt)
    Xdd = (np.roll(Xd, -1, axis=0) - np.roll(Xd, 1, axis=0)) / (2 * dt)
    fd = Xdd / omega**2 - alpha * (beta * (g - X) - Xd / omega)
    c = np.linspace(0.0, 2 * np.pi, n_basis, endpoint=False)
    phi = omega * dt * np.arange(n)
    psi = np.exp(width * (np.cos(phi[:, None] - c[None, :]) - 1.0))
    psi /= psi.sum(axis=1, keepdims=True)
    W = np.linalg.lstsq(psi, fd, rcond=None)[0]
    return dict(W=W, c=c, width=width, omega=omega, alpha=alpha, beta=beta, g=np.asarray(g, float), Xd=Xd)


def euclidean_rollout(m, y0, z0, phi0, n_steps, dt):
    """Semi-implicit Euler: update z, then y with the new z."""
    y, z = np.array(y0, float), np.array(z0, float)
    out = np.empty((n_steps, len(y)))
    for k in range(n_steps):
        out[k] = y
        psi = np.exp(m["width"] * (np.cos(phi0 + m["omega"] * k * dt - m["c"]) - 1.0))
        f = psi @ m["W"] / psi.sum()
        z = z + dt * m["omega"] * (m["alpha"] * (m["beta"] * (m["g"] - y) - z) + f)
        y = y + dt * m["omega"] * z
    return out


def rms(a, b) -> float:
    return float(np.sqrt(np.mean(np.sum((np.asarray(a) - np.asarray(b)) ** 2, axis=1))))


# ---------------------------------------------------------------- demonstrations on the plane
def _plane_demo(kind: str):
    """``(t, X, centre)``: one period (2 s, 1 ms) on the plane z = 0."""
    t = np.arange(0.0, PERIOD, DT)
    w = 2 * np.pi / PERIOD
    if kind == "figure8":
        uv, c = np.column_stack([np.cos(w * t), 0.5 * np.sin(2 * w * t)]), np.zeros(2)
    elif kind == "figure8_rotated":  # amplitude 1, turned 35 degrees, centre off the origin
        th = np.radians(35.0)
        R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
        c = np.array([0.3, -0.2])
        uv = c + np.column_stack([np.cos(w * t), 0.5 * np.sin(2 * w * t)]) @ R.T
    elif kind == "random":  # a seeded smooth closed curve of three harmonics, radius about 1
        rng = np.random.default_rng(2235)
        uv = np.zeros((len(t), 2))
        for h in (1, 2, 3):
            a, b = rng.normal(size=(2, 2)) / h
            uv += np.outer(np.cos(h * w * t), a) + np.outer(np.sin(h * w * t), b)
        uv /= np.abs(uv - uv.mean(axis=0)).max()
        c = uv.mean(axis=0)
    else:  # pragma: no cover
        raise ValueError(kind)
    return t, np.column_stack([uv, np.zeros(len(t))]), np.append(c, 0.0)


@pytest.fixture(scope="module")
def plane():
    return surfaces.plane()


@pytest.fixture(scope="module", params=["figure8", "figure8_rotated", "random"])
def plane_case(request, plane):
    t, X, c = _plane_demo(request.param)
    skill = MeshDMP(n_basis=N_BASIS, alpha=ALPHA, frame="centre").fit(plane, t, X)
    return request.param, t, X, c, skill


# ---------------------------------------------------------------- flat plane
def test_plane_rollout_reproduces_the_demonstration(plane, plane_case):
    kind, t, X, c, skill = plane_case
    assert skill.rmse_ <= 2e-3, (kind, skill.rmse_)
    # measured here, not trusted from the fit: one period from the demonstration's start
    traj = skill.rollout(plane, duration=PERIOD - DT, dt=DT)
    assert len(traj) == len(X)
    assert rms(traj.positions, X) <= 2e-3, kind
    # and stays on that orbit: the third period repeats the first
    traj3 = skill.rollout(plane, duration=3 * PERIOD, dt=0.002)
    assert cycle_rms(traj3.positions, PERIOD, 0.002, 3, 1) <= 2e-3


def test_builtin_plane_demo_reproduces():
    """The built-in demonstration (``figure8_demo``, amplitude 1) on the built-in plane."""
    plane = surfaces.plane()
    t, X = surfaces.figure8_demo(plane, period=PERIOD, dt=DT, amplitude=1.0)
    skill = MeshDMP(n_basis=N_BASIS, alpha=ALPHA).fit(plane, t, X)
    assert skill.rmse_ <= 2e-3
    assert rms(skill.rollout(plane, duration=PERIOD - DT, dt=DT).positions, X) <= 2e-3


def test_plane_equals_independent_euclidean_dmp(plane, plane_case):
    """Same alpha, beta, N, h = N, least squares and semi-implicit Euler: the trajectories agree."""
    kind, t, X, c, skill = plane_case
    g = X.mean(axis=0)  # the skill's default centre: the projection of the samples' mean
    np.testing.assert_allclose(skill.centre_, g, atol=1e-12)
    m = euclidean_fit(X, DT, g)
    n = 2 * len(X) + 1
    ref = euclidean_rollout(m, X[0], m["Xd"][0] / m["omega"], 0.0, n, DT)
    assert rms(ref[: len(X)], X) <= 2e-3  # the reference is itself a working DMP
    traj = skill.rollout(plane, duration=(n - 1) * DT, dt=DT)
    assert np.abs(traj.positions - ref).max() <= 1e-8, np.abs(traj.positions - ref).max()
    # the velocities too (MeshDMP reports Omega z)
    vref = np.diff(ref, axis=0) / DT
    np.testing.assert_allclose(traj.velocities[1:], vref, atol=1e-5)


def test_plane_start_elsewhere_is_the_euclidean_dmp_scaled_and_turned(plane, plane_case):
    """A start at a fraction ``s`` of the reference distance, turned by ``th`` about the centre,
    draws the Euclidean DMP's pattern scaled by ``s`` and turned by ``th`` (amplitude rule
    ``r = ||Log_y0(g)||`` and initial velocity from the skill)."""
    kind, t, X, c, skill = plane_case
    g = skill.centre_
    omega = 2 * np.pi / PERIOD
    k_ref = int(round(skill.reference_phase_ / (omega * DT)))
    m = euclidean_fit(X, DT, g)
    n = len(X) + 1
    ref = euclidean_rollout(m, X[k_ref], m["Xd"][k_ref] / omega, skill.reference_phase_, n, DT)
    for s, th in ((0.5, 0.6), (1.3, -2.0)):
        R = np.array([[np.cos(th), -np.sin(th), 0], [np.sin(th), np.cos(th), 0], [0, 0, 1]])
        start = g + s * R @ (X[k_ref] - g)
        traj = skill.rollout(plane, start=start, duration=(n - 1) * DT, dt=DT)
        want = g + s * (ref - g) @ R.T
        assert np.abs(traj.positions - want).max() <= 1e-8 * max(s, 1.0), (kind, s, th)
        assert traj.info["scale"] == pytest.approx(s, rel=1e-9)


# ---------------------------------------------------------------- the paper's generated surface
@pytest.fixture(scope="module")
def paper_skill():
    mesh = surfaces.paper_surface()
    assert (len(mesh.vertices), len(mesh.faces)) == (784, 1458)
    t, X = surfaces.figure8_demo(mesh, period=PERIOD, dt=DT)
    return mesh, t, X, MeshDMP(n_basis=N_BASIS, alpha=ALPHA).fit(mesh, t, X)


def test_paper_surface_reproduction(paper_skill):
    """Bounds about 1.5x the measured (deterministic) figures: RMSE 3.94e-3 against the
    projected demonstration, 5.78e-3 against the curve itself (README, `meshdmp paper`)."""
    mesh, t, X, skill = paper_skill
    assert skill.rmse_ <= 6e-3
    traj = skill.rollout(mesh, duration=PERIOD - DT, dt=DT)
    Y = mesh.project_many(X)[2]
    assert rms(traj.positions, Y) <= 6e-3
    assert rms(traj.positions, X) <= 8e-3  # also against the curve itself, off the flat faces


def test_paper_surface_orbit_does_not_rotate(paper_skill):
    """The paper reports an unsolved rotation of the orbit; the 10th cycle must be the 1st."""
    mesh, t, X, skill = paper_skill
    dt = 0.002
    traj = skill.rollout(mesh, duration=10 * PERIOD, dt=dt)
    assert cycle_rms(traj.positions, PERIOD, dt, 10, 1) <= 1e-3  # measured 3.9e-4
    C = cycles(traj.positions, PERIOD, dt)
    # orientation of the orbit: its principal axis in xy, cycle 1 against cycle 10
    ax = [np.linalg.svd(Ci[:, :2] - Ci[:, :2].mean(axis=0), full_matrices=False)[2][0] for Ci in (C[0], C[9])]
    assert abs(ax[0] @ ax[1]) >= np.cos(np.radians(0.5))
    assert surface_offset(mesh, traj.positions) <= 1e-9


# ---------------------------------------------------------------- generalisation to other meshes
@pytest.fixture(scope="module")
def figure8_skill():
    return plane_skill("figure8", alpha=ALPHA)[0]


#: (id, mesh source, centre hint, direction of the pattern's axis, start distances, centre on a vertex?)
GENERALISE = [
    ("builtin_torus", "builtin:torus", (3.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.8, 0.44), False),
    ("builtin_torus_inner", "builtin:torus", (0.0, 1.0, 0.0), (1.0, 0.0, 0.3), (0.5, 0.3), False),
    ("torus_simple", "small/paper_torus_simple.off", (3.0, 0.0, 0.0), (0.0, 0.0, 1.0), (0.8, 0.44), False),
    ("torus_24k", "bench/paper_torus.off", (0.0, 0.5, 2.87), (1.0, 0.0, 0.0), (0.7, 0.4), False),
    ("bunny_simple", "small/paper_bunny_simple.off", "top", (1.0, 0.0, 0.0), (0.3, 0.17), False),
    ("bunny_simple_side", "small/paper_bunny_simple.off", (0.99, -0.6, 0.17), (0.0, 0.0, 1.0), (0.25, 0.14), False),
    ("bunny_simple_vertex", "small/paper_bunny_simple.off", "top", (1.0, 0.0, 0.0), (0.3, 0.17), True),
]


def _mesh(src: str, shared_meshes_path) -> Mesh:
    if src.startswith("builtin:"):
        return surfaces.builtin(src.split(":", 1)[1])
    return load_mesh(shared_meshes_path / src)


@pytest.fixture(scope="module")
def mesh_cache():
    return {}


@pytest.mark.parametrize("case", GENERALISE, ids=[c[0] for c in GENERALISE])
def test_plane_skill_generalises(case, figure8_skill, mesh_cache, request):
    name, src, hint, direction, (d1, d2), on_vertex = case
    if src.startswith("builtin:"):
        shared = None
    else:
        shared = request.getfixturevalue("shared_meshes")
    if src not in mesh_cache:
        mesh_cache[src] = _mesh(src, shared)
    mesh = mesh_cache[src]
    if hint == "top":
        hint = mesh.face_centroids[np.argmax(mesh.face_centroids[:, 2])]
    if on_vertex:
        g = mesh.surface_point(mesh.vertices[np.argmin(np.linalg.norm(mesh.vertices - hint, axis=1))])
        assert np.isclose(g.bary.max(), 1.0)
    else:
        g = face_centre_near(mesh, hint)
    dt, n_cyc = 0.002, 10
    radii, dists = [], []
    for d in (d1, d2):
        start = start_at_distance(mesh, g, d, direction)
        dist = float(np.linalg.norm(mesh.log(start, g)))
        assert dist == pytest.approx(d, rel=0.02)  # the start is where we meant it
        traj = figure8_skill.rollout(mesh, start=start, centre=g, duration=n_cyc * PERIOD, dt=dt)
        P = traj.positions
        assert np.isfinite(P).all() and np.isfinite(traj.velocities).all()
        assert surface_offset(mesh, P[::4]) <= 1e-9 * mesh.diagonal  # on the surface
        assert not traj.hit_boundary.any()  # closed meshes
        # the centre used is the one asked for (a vertex centre is moved only a hair into a face)
        assert np.linalg.norm(traj.centres[0] - g.position) <= 1e-4 * mesh.mean_edge_length
        C = cycles(P, PERIOD, dt)
        assert len(C) == n_cyc
        radius = orbit_radius(mesh, C[-1], g)
        # the pattern's size is its start's distance (the figure-8 is farthest from its centre
        # at the start): measured within 0.54 % on every case (the bunny's vertex centre)
        assert radius == pytest.approx(dist, rel=1.5e-2), (name, radius, dist)
        # a limit cycle: cycle 10 repeats cycle 9 to rounding (measured 5.6e-15 of the radius)
        assert cycle_rms(P, PERIOD, dt, 10, 9) <= 1e-12 * radius, (name, cycle_rms(P, PERIOD, dt, 10, 9) / radius)
        radii.append(radius)
        dists.append(dist)
    # measured within 0.12 % (ratio 1.00 in the README)
    assert radii[1] / radii[0] == pytest.approx(dists[1] / dists[0], rel=4e-3), (name, radii, dists)


def test_a_centre_on_a_vertex_moves_into_a_face_only_where_the_mesh_is_curved(plane):
    from meshdmp.moving import into_face

    interior = np.flatnonzero((np.abs(plane.vertices[:, :2]) < 1.5).all(axis=1))[0]
    v = plane.surface_point(plane.vertices[interior])
    assert v.bary.max() == pytest.approx(1.0) and into_face(plane, v) is v  # flat: the exact Euclidean DMP
    torus = surfaces.torus()
    for p in (torus.surface_point(torus.vertices[10]), torus.point(7, [0.5, 0.5, 0.0])):
        q = into_face(torus, p)
        assert q.face == p.face and q.bary.min() > 0
        assert 0 < np.linalg.norm(q.position - p.position) <= 1e-4 * torus.mean_edge_length
    inside = torus.point(7, [0.2, 0.3, 0.5])
    assert into_face(torus, inside) is inside


def test_figure8_keeps_its_shape_on_the_torus(figure8_skill):
    """Across its axis the figure-8 is half as wide as along it, on the torus as on the plane."""
    mesh = surfaces.torus()
    g = face_centre_near(mesh, (3.0, 0.0, 0.0))
    start = start_at_distance(mesh, g, 0.8, (0.0, 1.0, 0.0))
    traj = figure8_skill.rollout(mesh, start=start, centre=g, duration=2 * PERIOD, dt=0.002)
    along, across = orbit_extents(mesh, cycles(traj.positions, PERIOD, 0.002)[-1], g, (0.0, 1.0, 0.0))
    assert along == pytest.approx(0.8, rel=0.05)
    assert across == pytest.approx(0.4, rel=0.1)


# ---------------------------------------------------------------- the two frames
def test_velocity_frame_rollout_on_a_torus():
    """The paper's frame T(y, z) runs off the plane too (alpha = 2, where it is stable)."""
    skill, *_ = plane_skill("figure8", alpha=2.0, frame="velocity")
    assert skill.frame == "velocity" and skill.rmse_ <= 5e-3  # measured 2.4e-3
    mesh = surfaces.torus()
    g = face_centre_near(mesh, (3.0, 0.0, 0.0))
    start = start_at_distance(mesh, g, 0.6, (0.0, 1.0, 0.0))
    traj = skill.rollout(mesh, start=start, centre=g, duration=4 * PERIOD, dt=0.002)
    assert np.isfinite(traj.positions).all()
    assert surface_offset(mesh, traj.positions[::4]) <= 1e-9 * mesh.diagonal
    radius = orbit_radius(mesh, cycles(traj.positions, PERIOD, 0.002)[-1], g)
    assert radius == pytest.approx(0.6, rel=0.04)  # measured 1.5 % larger


def test_centre_frame_is_the_stable_one_at_alpha_22(plane):
    """DESIGN-NOTES §4: with T(y, z) the figure-8 is an unstable orbit at alpha = 22 on a plane;
    with the centre frame the error stays at the fit's residual.  Error growth, measured:"""
    errs = {}
    dt = 0.002
    for frame in ("centre", "velocity"):
        skill, pl, t, X = plane_skill("figure8", alpha=ALPHA, frame=frame)
        traj = skill.rollout(pl, duration=5 * PERIOD, dt=dt)
        C = cycles(traj.positions, PERIOD, dt)
        e = np.linalg.norm(C - X[::2][None], axis=2)
        errs[frame] = e
        print(frame, "max error per cycle:", np.array2string(e.max(axis=1), precision=2),
              "at 0.1/0.5/1 s:", [float(f"{e.reshape(-1)[int(tk / dt)]:.2g}") for tk in (0.1, 0.5, 1.0)])
    assert errs["centre"].max() <= 2e-3
    assert errs["centre"][-1].max() <= 1.5 * errs["centre"][0].max()  # does not grow
    assert np.isfinite(errs["velocity"]).all()
    assert errs["velocity"].max() >= 100 * errs["centre"].max()  # the measured instability


# ---------------------------------------------------------------- storage
@pytest.mark.parametrize("frame", ["centre", "velocity"])
def test_save_load_rollout_identical(tmp_path, frame):
    skill, *_ = plane_skill("figure8", alpha=10.0, frame=frame)
    path = tmp_path / "skill.json"
    skill.save(path)
    loaded = MeshDMP.load(path)
    assert json.loads(path.read_text()) == json.loads(json.dumps(loaded.to_dict()))
    mesh = surfaces.torus()
    g = face_centre_near(mesh, (3.0, 0.0, 0.0))
    start = start_at_distance(mesh, g, 0.5, (0.0, 1.0, 0.0))
    for kw in ({"start": start, "centre": g}, {"start": start, "centre": lambda t: g.position + [0, 0, 0.05 * t]}):
        a = skill.rollout(mesh, duration=1.5, dt=0.002, **kw)
        b = loaded.rollout(mesh, duration=1.5, dt=0.002, **kw)
        for attr in ("positions", "velocities", "faces", "bary", "hit_boundary", "centres"):
            assert np.array_equal(getattr(a, attr), getattr(b, attr)), attr


# ---------------------------------------------------------------- boundaries (open meshes)
def test_a_hole_on_the_path_does_not_trap_the_rollout():
    skill, plane, t, X = plane_skill("figure8")
    keep = np.linalg.norm(plane.face_centroids[:, :2] - [0.5, 0.433], axis=1) > 0.12
    holed = Mesh(plane.vertices, plane.faces[keep], name="plane_with_hole")
    assert (~keep).sum() >= 1
    traj = skill.rollout(holed, duration=4.0, dt=0.002)
    assert traj.hit_boundary.any()  # the pattern does meet the hole
    step = np.linalg.norm(np.diff(traj.positions, axis=0), axis=1)
    assert np.count_nonzero(traj.hit_boundary[:-1] & (step == 0.0)) <= 5
    # and it is back on its orbit away from the hole: the last cycle reaches the far lobe
    assert traj.positions[-1000:, 0].min() <= -0.9


# ---------------------------------------------------------------- the measuring helpers themselves
def test_measuring_helpers_on_known_curves(plane):
    t = np.arange(0.0, 3 * PERIOD, 0.01)
    P = np.column_stack([np.cos(np.pi * t), 0.25 * np.sin(np.pi * t), np.zeros(len(t))])
    assert cycles(P, PERIOD, 0.01).shape == (3, 200, 3)
    assert cycle_rms(P, PERIOD, 0.01, 3, 1) == pytest.approx(0.0, abs=1e-12)
    Q = P.copy()
    Q[400:] += [0.0, 0.1, 0.0]
    assert cycle_rms(Q, PERIOD, 0.01, 3, 1) == pytest.approx(0.1)
    with pytest.raises(ValueError, match="whole number"):
        cycles(P, 2.005, 0.01)
    g = face_centre_near(plane, (0.0, 0.0, 0.0))
    P[:, :2] += g.position[:2]
    assert orbit_radius(plane, P[:200], g) == pytest.approx(1.0, abs=1e-3)
    along, across = orbit_extents(plane, P[:200], g, (1.0, 0.0, 0.0))
    assert (along, across) == (pytest.approx(1.0, abs=1e-3), pytest.approx(0.25, abs=1e-3))
    s = start_at_distance(plane, g, 0.7, (0.0, 1.0, 0.0))
    np.testing.assert_allclose(s.position, g.position + [0, 0.7, 0], atol=1e-12)
    assert g.bary.min() > 0.3  # a face centroid, not a vertex


def test_paper_command_writes_figures(tmp_path):
    from meshdmp.apps.cli import main

    assert main(["paper", "--only", "paper_surface", "--quick", "--out", str(tmp_path)]) == 0
    res = json.loads((tmp_path / "results.json").read_text())
    assert res[0]["name"] == "paper_surface" and res[0]["rows"][0]["RMSE fit (m)"] <= 1e-2
    for name in ("fig1a_paper_surface.png", "fig1b_paper_surface_xyz.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["paper", "--only", "nope", "--out", str(tmp_path)]) == 1
