"""Rollouts on the paper's 24k torus, beside a plain numpy Euclidean DMP loop.

* **fixed centre**: 15 s at 1 kHz (15,001 samples) around a centre on the outer
  equator, as in the paper's §IV-C (119 ms there);
* **moving centre**: 65 s at 1 kHz with the centre moved *every step* along the
  outer equator at constant speed (the paper: 133 s, moving it only 40 times);
* each **cold** (``mesh.cache.clear()`` first: every structure is built inside the
  timing) and **warm** (the same call again), with ``MeshDMP.rollout(fast=True)``
  (the compiled loop, :mod:`meshdmp._rollout_fast`) and ``fast=False`` (the
  readable reference loop) when the option exists;
* the **yardstick**: a plain numpy Euclidean rhythmic DMP, 15,000 steps, same
  alpha, beta, N and weights, one Python iteration per step (DESIGN-NOTES
  measured 160-245 ms for such a loop).

The skill is a figure-8 (amplitude 0.5) learned on the built-in plane, run on the
torus like the paper's Fig. 4.  Every trajectory is checked finite and on the
surface.  Acceptance (issue 4): fixed centre <= 0.5 x yardstick and < 119 ms;
65 s moving-centre cold <= 6.5 s.
"""

from __future__ import annotations

import inspect

import numpy as np
import pytest

from benchutil import REPEAT, SHARED_MESHES, fmt_ratio, fmt_time, print_table, seconds, verdict

FIXED_SECONDS, MOVING_SECONDS, DT = 15.0, 65.0, 0.001
#: the moving centre travels this many degrees of the torus' outer equator (radius 3) in 65 s
MOVING_DEGREES = (30.0, 60.0)
PAPER_FIXED, PAPER_MOVING = 0.119, 133.0


def euclidean_rhythmic_dmp(n_steps, dt, alpha, beta, omega, W, centres, width, g, y0, z0, r):
    """The yardstick: a rhythmic DMP in R^3 stepped by a plain numpy loop.

    ``z' = Omega (alpha (beta (g - y) - z) + r f(phi))``, ``y' = Omega z``,
    ``phi' = Omega``, ``f = sum Psi_i w_i / sum Psi_i`` with ``W`` (N, 3).

    Returns positions, shape (n_steps, 3).
    """
    y, z, phi = y0.copy(), z0.copy(), 0.0
    out = np.empty((n_steps, 3))
    for k in range(n_steps):
        out[k] = y
        psi = np.exp(width * (np.cos(phi - centres) - 1.0))
        f = psi @ W / psi.sum()
        z = z + dt * omega * (alpha * (beta * (g - y) - z) + r * f)
        y = y + dt * omega * z
        phi += dt * omega
    return out


@pytest.fixture(scope="module")
def torus():
    path = SHARED_MESHES / "bench" / "paper_torus.off"
    if not path.is_file():
        pytest.skip(f"the paper's 24k torus is not at {path} (../shared/meshes beside the project root)")
    from meshdmp import load_mesh

    return load_mesh(path)


@pytest.fixture(scope="module")
def skill():
    from meshdmp import MeshDMP, surfaces

    plane = surfaces.plane()
    t, X = surfaces.figure8_demo(plane, amplitude=0.5, dt=0.004)
    return MeshDMP(n_basis=20, alpha=22.0).fit(plane, t, X)


def _on_equator(mesh, deg):
    """A generic surface point (inside a face) on the paper torus' outer equator (axis y, radius 3)."""
    a = np.radians(deg)
    p = mesh.project([3.0 * np.cos(a), 0.0, 3.0 * np.sin(a)])
    return mesh.point(p.face, [0.3, 0.45, 0.25])


def _check_on_surface(mesh, traj):
    P = traj.positions
    assert np.isfinite(P).all() and np.isfinite(traj.velocities).all(), "trajectory not finite"
    B = traj.bary
    assert (B >= -1e-12).all() and np.allclose(B.sum(axis=1), 1.0), "barycentric coordinates off the face"
    recon = np.einsum("ki,kij->kj", B, mesh.vertices[mesh.faces[traj.faces]])
    assert np.abs(recon - P).max() <= 1e-9 * mesh.diagonal, "positions do not lie on their faces"
    _, _, _, d = mesh.project_many(P[::97])
    assert d.max() <= 1e-7 * mesh.diagonal, f"a sample lies {d.max():.3g} off the surface"


def _variants():
    params = inspect.signature(__import__("meshdmp").MeshDMP.rollout).parameters
    if "fast" not in params:
        return [("rollout (only implementation)", {})]
    out = [("fast=True (compiled)", {"fast": True}), ("fast=False (reference)", {"fast": False})]
    if "settle" in params:  # the warm-up that starts a curved-surface rollout on its orbit (~1 period)
        out.insert(1, ("fast=True, settle=False (no warm-up)", {"fast": True, "settle": False}))
    return out


def _time_rollout(mesh, skill, kw, repeat, **args):
    """(cold s, warm s, builds in the cold run, trajectory)."""
    colds, warms, builds = [], [], []
    traj = None
    for _ in range(repeat):
        mesh.cache.clear()
        b0 = mesh.cache.stats().builds
        box = []
        colds.append(seconds(lambda: box.append(skill.rollout(mesh, dt=DT, **args, **kw))))
        builds.append(mesh.cache.stats().builds - b0)
        warms.append(seconds(lambda: skill.rollout(mesh, dt=DT, **args, **kw)))
        traj = box[0]
    return float(np.median(colds)), float(np.median(warms)), int(np.median(builds)), traj


def test_rollouts(torus, skill):
    mesh = torus
    g = _on_equator(mesh, 0.0)
    n = mesh.normal(g)
    u = np.array([0.0, 1.0, 0.0]) - n[1] * n
    start = mesh.exp(g, 0.5 * u / np.linalg.norm(u))
    # compile/load every numba kernel once, outside the timings (a one-off per process)
    jit = {label: seconds(lambda: skill.rollout(mesh, start=start, centre=g, duration=0.05, dt=DT, **kw))
           for label, kw in _variants()}
    # -- the yardstick
    E = np.column_stack([np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])])
    W3 = skill.weights_ @ E.T
    omega = 2 * np.pi / skill.period_
    n_yard = int(FIXED_SECONDS / DT)
    y0 = np.array([0.5, 0.0, 0.0])
    z0 = np.array([0.0, 0.5, 0.0])
    yard_args = (n_yard, DT, skill.alpha, skill.beta, omega, W3, skill.centres_phase, skill.width, np.zeros(3), y0, z0, 0.5)
    yard = float(np.median([seconds(lambda: euclidean_rhythmic_dmp(*yard_args)) for _ in range(REPEAT)]))
    assert np.isfinite(euclidean_rhythmic_dmp(*yard_args)).all()

    from meshdmp.moving import CentreTrack

    radius = CentreTrack.create(mesh, skill, g, 1, DT, start=start).radius
    rows, acc, parts = [], [], []
    for label, kw in _variants():
        rep = REPEAT if kw.get("fast", True) else 1
        cold, warm, builds, traj = _time_rollout(mesh, skill, kw, rep, start=start, centre=g, duration=FIXED_SECONDS)
        _check_on_surface(mesh, traj)
        assert len(traj) == 15001
        rows.append([f"fixed centre, 15 s ({len(traj)} steps)", label, fmt_time(cold), fmt_time(warm), str(builds),
                     fmt_ratio(warm / yard), fmt_ratio(warm / PAPER_FIXED), fmt_time(PAPER_FIXED),
                     f"{warm / len(traj) * 1e6:.2f} us"])
        if kw.get("fast", True) and kw.get("settle", True):
            acc.append(["15,000 fixed-centre steps (warm) / numpy yardstick", fmt_ratio(warm / yard), "<= 0.5x",
                        verdict(warm <= 0.5 * yard)])
            acc.append(["15,000 fixed-centre steps (warm) vs the paper", fmt_time(warm), "< 119 ms",
                        verdict(warm < PAPER_FIXED)])
            acc.append(["15,000 fixed-centre steps, cold (structure build included)", fmt_time(cold), "(for information)",
                        ""])
    for deg in MOVING_DEGREES:
        arc = np.radians(deg) * 3.0

        def centre(t, deg=deg):
            a = np.radians(deg) * t / MOVING_SECONDS
            return np.array([3.0 * np.cos(a), 0.0, 3.0 * np.sin(a)])

        for label, kw in _variants():
            if "settle" in kw:  # a moving centre never settles: the same run
                continue
            rep = REPEAT if kw.get("fast", True) else 1
            cold, warm, builds, traj = _time_rollout(mesh, skill, kw, rep, start=start, centre=centre,
                                                     duration=MOVING_SECONDS)
            _check_on_surface(mesh, traj)
            assert len(traj) == 65001
            moved = np.linalg.norm(traj.centres[-1] - traj.centres[0])
            assert moved > 0.9 * 2 * 3.0 * np.sin(np.radians(deg) / 2), "the centre did not move"
            rows.append([f"moving centre, 65 s, {deg:g} deg of equator ({arc:.2f} units), every step", label,
                         fmt_time(cold), fmt_time(warm), str(builds),
                         fmt_ratio(warm / yard), fmt_ratio(cold / PAPER_MOVING), fmt_time(PAPER_MOVING),
                         f"{warm / len(traj) * 1e6:.2f} us"])
            if kw.get("fast", True) and kw.get("settle", True):
                acc.append([f"65 s moving centre ({deg:g} deg), cold", fmt_time(cold), "<= 6.5 s",
                            verdict(cold <= 6.5)])
                parts.append(_moving_breakdown(mesh, skill, centre, start, deg, cold))
    print_table(
        f"Rollouts on the 24k torus (dt = 1 ms; median of {REPEAT} for the compiled loop, 1 run for the reference)",
        ["rollout", "implementation", "cold (fresh cache)", "warm", "structures built (cold)", "warm / yardstick",
         "vs paper (fixed: warm, moving: cold)", "paper", "warm per step"],
        rows,
        notes=[
            f"yardstick: numpy Euclidean rhythmic DMP, {n_yard} steps, N = {skill.n_basis}, alpha = {skill.alpha:g}, "
            f"beta = {skill.beta:g}, per-step Python loop: {fmt_time(yard)} (DESIGN-NOTES: 160-245 ms).",
            "first call in the process (numba kernels loaded from their on-disk cache, 50 steps): "
            + ", ".join(f"{k}: {fmt_time(v)}" for k, v in jit.items()) + ".",
            f"working radius chosen by meshdmp.moving.CentreTrack: {radius:.3g} mesh units (the cache's default "
            f"would be {mesh.cache.default_radius:.3g}); moving centre: anchors placed by meshdmp.moving's default "
            "spacing (see the breakdown table).",
        ],
    )
    print_table(
        "Where the cold 65 s moving-centre rollout spends its time (compiled loop; one run each)",
        ["path", "cold total (median above)", "CentreTrack.create, cold", "of which structure builds",
         f"of which projecting the {int(MOVING_SECONDS / DT) + 1} centre samples", "of which calling centre(t)",
         "anchors", "rest: integration etc."],
        parts,
        notes=["CentreTrack.create (meshdmp.moving) evaluates the callable at every step, projects every sample "
               "(Mesh.project_many), builds one structure per anchor and one offset per step; the rest is "
               "meshdmp.dmp.integrate_compiled."],
    )
    print_table("Acceptance, rollouts", ["criterion", "measured", "bound", "verdict"], acc)


def _moving_breakdown(mesh, skill, centre, start, deg, cold_total):
    """One row: the cold moving-centre rollout's main costs, timed separately."""
    from meshdmp.moving import CentreTrack

    n = int(MOVING_SECONDS / DT) + 1
    t = np.arange(n) * DT
    G = []
    t_call = seconds(lambda: G.extend(centre(float(tk)) for tk in t))
    t_proj = seconds(lambda: mesh.project_many(np.array(G)))
    mesh.cache.clear()
    b0 = mesh.cache.stats().build_seconds
    box = []
    t_create = seconds(lambda: box.append(CentreTrack.create(mesh, skill, centre, n, DT, start=start)))
    t_build = mesh.cache.stats().build_seconds - b0
    return [f"{deg:g} deg", fmt_time(cold_total), fmt_time(t_create), fmt_time(t_build), fmt_time(t_proj),
            fmt_time(t_call), f"{len(box[0].centres)} (radius {box[0].radius:.3g})",
            fmt_time(cold_total - t_create) if cold_total > t_create else "~0 (noise)"]


def test_taught_size_per_new_centre():
    """Issue 12: a skill taught at 1 m and one taught at 4.5 cm, both run at 4.5 cm on the repaired
    car panel: the time per new centre (structure build) of each, cold cache, fixed and moving centre.
    Before the fix the 1 m skill asked for a 1.52 m working radius (the whole part) and took 1.5 s per
    centre against 22 ms; the baseline here is the 4.5 cm skill, measured in the same run."""
    from meshdmp import load_mesh
    from meshdmp.moving import CentreTrack
    from meshdmp.experiment import face_centre_near, plane_skill, start_at_distance

    path = SHARED_MESHES / "bench" / "noether_raw_mesh.ply"
    if not path.is_file():
        pytest.skip(f"the scanned car panel is not at {path} (../shared/meshes beside the project root)")
    mesh = load_mesh(path, repair=True)
    rho, travel, duration = 0.045, 0.0245, 4.0
    g = face_centre_near(mesh, [0.2, 0.9, 0.8])
    start = start_at_distance(mesh, g, rho, [1.0, 0.0, 0.0])
    gb = mesh.project(g.position + travel * np.array([0.0, 1.0, 0.0])).position

    def moving(t, ga=g.position.copy()):
        return ga + (gb - ga) * np.minimum(np.asarray(t, dtype=float)[..., None] / duration, 1.0)

    skills = {name: plane_skill("ellipse", alpha=10.0, amplitude=a)[0] for name, a in (("1 m", 1.0), ("4.5 cm", rho))}
    skills["4.5 cm"].rollout(mesh, start=start, centre=g, duration=0.05)  # numba kernels loaded outside the timing
    rows, per = [], {}
    for case, centre in (("fixed", g), (f"moving {travel * 100:g} cm", moving)):
        trajs = {}
        for name, skill in skills.items():
            times, totals = [], []
            for _ in range(REPEAT):
                mesh.cache.clear()
                s0 = mesh.cache.stats()
                box = []
                totals.append(seconds(lambda: box.append(skill.rollout(mesh, start=start, centre=centre,
                                                                       duration=duration, dt=DT))))
                s1 = mesh.cache.stats()
                times.append((s1.build_seconds - s0.build_seconds) / max(s1.builds - s0.builds, 1))
                builds = s1.builds - s0.builds
            trajs[name] = box[0].positions
            track = CentreTrack.create(mesh, skill, centre, int(duration / DT) + 1, DT, start=start)
            per[case, name] = float(np.median(times))
            rows.append([case, f"taught at {name}", f"{track.radius:.4g}", str(builds), fmt_time(per[case, name]),
                         fmt_time(float(np.median(totals))), ""])
        rows[-2][-1] = fmt_ratio(per[case, "1 m"] / per[case, "4.5 cm"])
        rows[-1][-1] = f"traj. max diff {np.abs(trajs['1 m'] - trajs['4.5 cm']).max() / rho:.1e} rho"
    print_table(
        f"Taught size vs the size as run: ellipse at rho = {rho * 100:g} cm on the repaired car panel "
        f"({len(mesh.vertices)} v), {duration:g} s, cold cache (median of {REPEAT})",
        ["centre", "skill", "working radius (m)", "structures built", "per new centre", "rollout, cold",
         "1 m / 4.5 cm per centre"],
        rows,
        notes=["acceptance: per-new-centre time within 2x of each other; trajectories equal to 1e-3 rho "
               "(tests/unit/test_taught_size.py checks the radius and the trajectories)."],
    )
