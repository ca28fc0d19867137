"""The Riemannian rollout: a MeshDMP's transformation system integrated on the mesh (paper
§III-C, eq. 13)::

    Nabla_z z = Omega * ( alpha * (beta * Log_y(g) - z) + r T f(phi) )
    y_dot     = Omega * z

by semi-implicit Euler on the manifold (``z`` updated in ``T_y``, ``y`` stepped by the
exponential map, ``z`` carried along by the walk's transport; the conventions are
:mod:`meshdmp.dmp`'s docstring):

=====================  ==================================================================
start                  :func:`initial_state` (amplitude, centre frame, initial velocity),
                       :func:`settled_state` (the same moved onto the settled orbit)
one step               :func:`transformation_step`, :func:`centre_frame_forcing`
the loop               :func:`integrate_reference` (readable), :func:`integrate_compiled`
                       (the same steps in one numba call, :mod:`meshdmp._rollout_fast`)
=====================  ==================================================================

A fitted skill's constants reach the loop as a :class:`SkillDynamics`; the result is a
:class:`Trajectory`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable, NamedTuple

import numpy as np

from . import _exp_map
from . import _rollout_fast
from .errors import SkillError
from .forcing_term import angular_frequency, canonical_phase, tangent_frame
from .geodesic import pack
from .mesh import Mesh
from .moving import CentreTrack
from .surface_point import SurfacePoint

if TYPE_CHECKING:
    from ._window_arrays import Windows

__all__ = [
    "SETTLE_MAX_CYCLES",
    "SETTLE_MIN_BUDGET",
    "SETTLE_TIME_CONSTANTS",
    "SETTLE_WINDOW",
    "DMPState",
    "Integrator",
    "SkillDynamics",
    "Trajectory",
    "centre_frame_forcing",
    "flat_around",
    "initial_state",
    "integrate_compiled",
    "integrate_reference",
    "settled_state",
    "transformation_step",
]

#: a settling warm-up runs this many time constants of the transformation system (whole periods)...
SETTLE_TIME_CONSTANTS = 20.0
#: ...and this fraction of a period either side of the start's phase to find the start on the orbit
SETTLE_WINDOW = 0.05
#: the warm-up takes at most this many whole periods, and at most max(2 x the rollout's steps,
#: SETTLE_MIN_BUDGET) steps: a slower decay settles only partly, a longer period not at all
SETTLE_MAX_CYCLES = 5
SETTLE_MIN_BUDGET = 20_000


def flat_around(mesh: Mesh, track: CentreTrack) -> bool:
    """Whether every face within the track's working radius of its centre is coplanar with the
    centre's face (then the demonstration's velocity is the orbit's, exactly)."""
    g = track.centres[0]
    near = np.linalg.norm(mesh.face_centroids - g.position, axis=1) - mesh.face_circumradii < track.radius
    return bool(np.all(mesh.face_normals[near] @ mesh.face_normals[g.face] >= 1.0 - 1e-12))


@dataclass
class Trajectory:
    """A rollout: arrays of one row per time step.

    Attributes
    ----------
    t : (n,) s
    positions : (n, 3) surface points
    velocities : (n, 3) m/s (``Omega * z``), tangent at each point
    normals : (n, 3) unit outward face normals
    faces : (n,) face indices, ``bary`` (n, 3) barycentric coordinates
    hit_boundary : (n,) bool, the step was stopped by the mesh boundary
    centres : (n, 3) the centre used at each step
    phase : (n,) canonical phase
    """

    t: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    normals: np.ndarray
    faces: np.ndarray
    bary: np.ndarray
    hit_boundary: np.ndarray
    centres: np.ndarray
    phase: np.ndarray
    info: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.t)

    def to_csv(self, path) -> None:
        """Write ``t,x,y,z,vx,vy,vz,nx,ny,nz,face,hit_boundary``."""
        cols = np.column_stack([self.t, self.positions, self.velocities, self.normals, self.faces, self.hit_boundary])
        header = "t,x,y,z,vx,vy,vz,nx,ny,nz,face,hit_boundary"
        fmt = ["%.6f"] + ["%.9g"] * 9 + ["%d", "%d"]
        np.savetxt(path, cols, delimiter=",", header=header, comments="", fmt=fmt)


@dataclass(frozen=True)
class SkillDynamics:
    """The constants of a fitted skill's transformation system (eq. 13), what a rollout reads.

    Attributes
    ----------
    alpha, beta : float
        Gains.
    weights : array, shape (N, 2)
        The forcing term's weights ``w_i`` (per unit reference radius).
    centres : array, shape (N,)
        Basis phases ``c_i``.
    width : float
        Basis width ``h``.
    frame : {"centre", "velocity"}
        The forcing's local frame (module docstring).
    reference_radius : float
        The demonstration's reference radius (the rollout's ``scale`` is ``r`` over it).
    """

    alpha: float
    beta: float
    weights: np.ndarray
    centres: np.ndarray
    width: float
    frame: str
    reference_radius: float


class DMPState(NamedTuple):
    """A rollout's initial state: ``y0``, ``z0`` (3,) in ``T_{y0}``, the phase ``phase0``, the
    centre frame ``E`` (3, 2) at the (first) centre and the amplitude ``r``."""

    y: SurfacePoint
    z: np.ndarray
    phase: float
    E: np.ndarray
    r: float


def initial_state(mesh: Mesh, track: CentreTrack, start, scale: float | None, *, demo_start: np.ndarray,
                  start_velocity: np.ndarray, reference_phase: float, initial_velocity: np.ndarray,
                  axis: np.ndarray, reference_radius: float) -> DMPState:
    """Start point, initial ``z``, phase, centre frame ``E`` (3, 2) and amplitude ``r`` of a
    rollout (module docstring: amplitude, initial velocity), from the skill's learned values."""
    g = track.point(0)
    if start is None:
        y0, phase0, zloc = mesh.project(demo_start), 0.0, start_velocity
    else:
        y0, phase0, zloc = mesh.surface_point(start), reference_phase, initial_velocity
    L0, R0 = mesh.log_and_transport(y0, g)
    d0 = float(np.linalg.norm(L0))
    ng = mesh.face_normals[g.face]
    if start is None and reference_phase != 0.0:
        # the demonstration starts at its centre (r = 0): learned orientation and size
        E, s = tangent_frame(ng, axis), 1.0
    else:
        if d0 <= 1e-9 * mesh.diagonal:
            raise SkillError(
                "the start lies on the centre, so the pattern's size and orientation are "
                "undefined: pass a start away from the centre"
            )
        E, s = tangent_frame(ng, -(R0 @ L0)), d0 / reference_radius
    if scale is not None:  # checked by MeshDMP.rollout()
        s = float(scale)
    r = s * reference_radius
    z0 = _exp_map.project_to_face_plane(mesh.face_normals, y0.face, R0.T @ (E @ zloc) * r)
    return DMPState(y0, z0, phase0, E, r)


Integrator = Callable[[Mesh, CentreTrack, DMPState, int, float, float, SkillDynamics], Trajectory]


def settled_state(integrate: Integrator, mesh: Mesh, track: CentreTrack, init: DMPState, dt: float,
                  period: float, dyn: SkillDynamics, budget: int, rescale: bool = True) -> DMPState:
    """The initial state moved onto the settled orbit (paper: "the algorithm determines
    the proper initial velocity").

    The demonstration's velocity, carried to a curved surface, is not the
    orbit's (up to ~13 % off on the bunny): the rollout then starts with a
    transient of up to ~1e-2 of the pattern.  Instead a warm-up from
    ``init`` runs ``SETTLE_TIME_CONSTANTS`` of the transformation system's
    slowest decay (rounded up to whole periods, at least one, at most
    ``SETTLE_MAX_CYCLES`` and ``budget`` steps; none if a period does not
    fit) and a little more; the point of its last cycle nearest the start (linear between
    samples) gives the phase and the velocity ``z`` the rollout starts with,
    at the start itself (``y0`` is kept; ``z`` is put in its tangent plane,
    length kept).  That orbit passes ~1e-3 of the pattern beside the start
    (curvature changes the orbit's size a little): with ``rescale`` the
    amplitude ``r`` and ``z`` are scaled by the ratio of the start's and that
    orbit point's distances from the centre, so the orbit passes through the
    start (measured: cycle 1 within 1.3e-4 of cycle 10 on the bunny and spot,
    ``tests/unit/test_curved_scans.py``).

    Returns a :class:`DMPState` like :func:`initial_state`.
    """
    y0, _, phase0, E, r = init
    omega = angular_frequency(period)
    a, b = dyn.alpha, dyn.beta
    decay = omega * (a - np.sqrt(max(a * a - 4 * a * b, 0.0))) / 2  # slowest eigenvalue of (y, z)
    n_period = int(round(period / dt))
    settle_s = SETTLE_TIME_CONSTANTS / max(decay, 1e-9)  # beta <= 0 never settles: capped below
    cycles = min(SETTLE_MAX_CYCLES, max(1, int(np.ceil(min(settle_s / period, 1e9)))))
    window = max(2, int(np.ceil(SETTLE_WINDOW * n_period)))
    cycles = min(cycles, (budget - window - 1) // max(n_period, 1))
    if cycles < 1 or n_period < 4:  # no whole period fits the budget: keep the demonstration's velocity
        return init
    warm = integrate(mesh, track, init, cycles * n_period + window + 1, dt, period, dyn)
    lo = cycles * n_period - window
    P = warm.positions[lo:]
    d = P[1:] - P[:-1]
    w = np.einsum("ij,ij->i", y0.position - P[:-1], d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-300)
    w = np.clip(w, 0.0, 1.0)
    k = int(np.argmin(np.linalg.norm(P[:-1] + w[:, None] * d - y0.position, axis=1)))
    v = (1 - w[k]) * warm.velocities[lo + k] + w[k] * warm.velocities[lo + k + 1]
    z = _exp_map.project_to_face_plane(mesh.face_normals, y0.face, v / omega)
    nz = np.linalg.norm(z)
    if nz > 0:
        z *= np.linalg.norm(v / omega) / nz
    s = 1.0
    if rescale:  # the orbit passes beside the start: scale it (amplitude, velocity) through it
        g = track.centres[0].position
        s = float(np.linalg.norm(y0.position - g) / np.linalg.norm(P[k] + w[k] * d[k] - g))
    return DMPState(y0, z * s, phase0 + omega * dt * (lo + k + w[k]), E, r * s)


def centre_frame_forcing(f2, E: np.ndarray, R: np.ndarray, r: float) -> np.ndarray:
    """The forcing ``r T f`` at ``y`` (3,) in the centre frame: ``f2`` (2,) in the frame
    ``E`` (3, 2) at the centre, carried to ``T_y`` by ``R^T`` (``R`` (3, 3): ``T_y -> T_g``)."""
    return r * _exp_map.mtv3(R, E[:, 0] * f2[0] + E[:, 1] * f2[1])


def transformation_step(mesh: Mesh, face: int, bary: np.ndarray, pos: np.ndarray, z: np.ndarray, hit: bool,
                        log_g: np.ndarray, fw: np.ndarray, alpha: float, beta: float, omega: float, dt: float,
                        path: np.ndarray) -> tuple[int, np.ndarray, np.ndarray, np.ndarray, bool]:
    """One semi-implicit Euler step of the transformation system (eq. 13) on the mesh.

    ``z`` (3,) is updated in ``T_y``: ``z + dt Omega (alpha (beta Log_y(g) - z) + fw)`` with
    ``log_g`` and the forcing ``fw`` (3,) at ``y``; ``y`` (``face``, ``bary`` (3,), ``pos``
    (3,)) steps by ``Exp_y(dt Omega z)`` (the straightest walk), and ``z`` is carried along by
    the walk's transport.  On the boundary (``hit``) the step keeps only the velocity along it
    or inwards (module docstring).  ``path`` (2, 3) is the walk's scratch buffer.

    Returns the new ``(face, bary, pos, z, hit)``.
    """
    V, F, FN, ADJ = mesh.vertices, mesh.faces, mesh.face_normals, mesh.adjacency
    zt = z + dt * omega * (alpha * (beta * log_g - z) + fw)
    zt = _exp_map.tangent_part(zt, FN[face])
    if hit:  # on the boundary: step along it or inwards, never out
        zt = _exp_map.keep_inside(V, F, FN, ADJ, face, bary, zt, _rollout_fast.BOUNDARY_MARGIN)
    face, bary, pos, hit, _, Rw, _, _ = _exp_map.walk(V, F, FN, ADJ, face, bary, dt * omega * zt, path, False)
    z = _exp_map.tangent_part(_exp_map.mv3(Rw, zt), FN[face])
    if hit:  # keep only the velocity along the boundary (or inwards)
        z = _exp_map.keep_inside(V, F, FN, ADJ, face, bary, z, 0.0)
    return face, bary, pos, z, hit


def _trajectory(mesh: Mesh, t: np.ndarray, positions: np.ndarray, velocities: np.ndarray, faces: np.ndarray,
                bary: np.ndarray, hit: np.ndarray, centres: np.ndarray, init: DMPState, period: float, dt: float,
                dyn: SkillDynamics) -> Trajectory:
    return Trajectory(
        t=t, positions=positions, velocities=velocities, normals=np.array(mesh.face_normals[faces]), faces=faces,
        bary=bary, hit_boundary=hit, centres=centres, phase=canonical_phase(t, period, init.phase),
        info={"scale": init.r / dyn.reference_radius, "frame": dyn.frame, "period": period, "dt": dt},
    )


def integrate_reference(mesh: Mesh, track: CentreTrack, init: DMPState, n_steps: int, dt: float, period: float,
                        dyn: SkillDynamics) -> Trajectory:
    """The readable reference integrator: ``n_steps`` samples from ``init``, one
    :func:`transformation_step` per step (the forcing term at the canonical phase, in the
    centre frame transported along the centre's path or in the velocity frame)."""
    FN = mesh.face_normals
    omega = angular_frequency(period)
    y, z, phase0, E0, r = init
    out_p = np.empty((n_steps, 3))
    out_v = np.empty((n_steps, 3))
    out_f = np.empty(n_steps, dtype=np.int64)
    out_b = np.empty((n_steps, 3))
    out_hit = np.zeros(n_steps, dtype=bool)
    out_c = np.empty((n_steps, 3))
    path = np.empty((2, 3))
    face, bary, pos = y.face, y.bary.copy(), y.position.copy()
    zdir = z / np.linalg.norm(z) if np.linalg.norm(z) > 0 else None
    hit = False
    for k in range(n_steps):
        out_p[k], out_v[k], out_f[k], out_b[k], out_hit[k] = pos, omega * z, face, bary, hit
        out_c[k] = track.point(k).position
        if k == n_steps - 1:
            break
        L, R = track.log(k, SurfacePoint(face, bary, pos))
        f2 = np.array(_rollout_fast.basis_forcing(phase0 + omega * k * dt, dyn.centres, dyn.width, dyn.weights))
        if dyn.frame == "centre":
            fw = centre_frame_forcing(f2, track.frame(k, E0), R, r)
        else:
            zn = np.linalg.norm(z)
            if zn > 1e-12:
                zdir = z / zn
            fw = _rollout_fast.velocity_forcing(FN[face], zdir, f2[0], f2[1], r)
        face, bary, pos, z, hit = transformation_step(mesh, face, bary, pos, z, hit, L, fw, dyn.alpha, dyn.beta,
                                                      omega, dt, path)
    t = np.arange(n_steps) * dt
    return _trajectory(mesh, t, out_p, out_v, out_f, out_b, out_hit, out_c, init, period, dt, dyn)


def _windows_of(structs: list) -> "Windows":
    """The windows the compiled loop reads: one structure's own (a fixed centre: packing a
    single structure would copy every window array, 13 % of a 1 s plan's CPU on the fender),
    else all of them packed (:func:`meshdmp.geodesic.pack`)."""
    return structs[0].windows if len(structs) == 1 else pack(structs)


def integrate_compiled(mesh: Mesh, track: CentreTrack, init: DMPState, n_steps: int, dt: float, period: float,
                       dyn: SkillDynamics) -> Trajectory:
    """The compiled integrator (:func:`meshdmp._rollout_fast.integrate`): the same steps as
    :func:`integrate_reference`, bit for bit.  When the point leaves the area an anchor's
    structure covers, the loop returns; that structure is grown and the loop resumes."""
    omega = angular_frequency(period)
    y, z, phase0, E0, r = init
    A = len(track.centres)
    structs = [mesh.cache.get(c, track.radius) for c in track.centres]
    windows = _windows_of(structs)
    covered = np.stack([s.covered for s in structs])
    anchor_face = np.array([c.face for c in track.centres], dtype=np.int64)
    anchor_pos = np.array([c.position for c in track.centres])
    if track.anchor_of_step is None:
        anchor_of_step = np.zeros(n_steps, dtype=np.int64)
        offsets = np.zeros((n_steps, 3))
    else:
        assert track.offsets is not None and track.step_points is not None  # a moving centre has them
        anchor_of_step = np.asarray(track.anchor_of_step, dtype=np.int64)
        offsets = track.offsets
    first_step = np.searchsorted(anchor_of_step, np.arange(A))  # anchors are in path order
    frames = np.stack([track.frame(int(k), E0) for k in first_step])
    out = _rollout_fast.RolloutBuffers(np.empty((n_steps, 3)), np.empty((n_steps, 3)),
                                       np.empty(n_steps, dtype=np.int64), np.empty((n_steps, 3)),
                                       np.zeros(n_steps, dtype=bool))
    geometry = _rollout_fast.mesh_arrays(mesh)
    consts = _rollout_fast.LoopConstants(dyn.weights, dyn.centres, float(dyn.width), float(dyn.alpha),
                                         float(dyn.beta), float(omega), float(dt), float(r), float(phase0),
                                         dyn.frame == "velocity")
    nz = np.linalg.norm(z)
    state = _rollout_fast.LoopState(0, int(y.face), y.bary.copy(), y.position.copy(), z,
                                    z / nz if nz > 0 else np.zeros(3), False)
    while True:
        arrays = _rollout_fast.CentreArrays(windows, covered, anchor_face, anchor_pos, anchor_of_step, offsets,
                                            frames)
        state = _rollout_fast.integrate(geometry, arrays, consts, state, out)
        if state.k >= n_steps:
            break
        a = int(anchor_of_step[state.k])  # left the covered area: grow that anchor's radius, resume
        here = SurfacePoint(int(state.face), state.bary, state.pos)
        if covered[a, here.face]:  # covered, yet no answer: a defect, reported (never guessed)
            mesh.log_and_transport(here, track.centres[a])
        structs[a] = mesh.cache.for_point(here, track.centres[a])
        windows = _windows_of(structs)
        covered[a] = structs[a].covered
    t = np.arange(n_steps) * dt
    if track.step_points is None:
        centres = np.broadcast_to(track.centres[0].position, (n_steps, 3)).copy()
    else:
        centres = track.step_points[2].copy()
    return _trajectory(mesh, t, *out, centres, init, period, dt, dyn)
