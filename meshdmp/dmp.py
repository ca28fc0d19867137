"""MeshDMP: a rhythmic DMP whose state lives on a triangle mesh (paper §III-C/D).

Transformation and canonical systems (eq. 13 with DESIGN-NOTES §1)::

    Nabla_z z = Omega * ( alpha * (beta * Log_y(g) - z) + forcing(y, z, phi) )
    y_dot     = Omega * z
    phi_dot   = Omega,               Omega = 2 pi / period

with the forcing ``r * T * f(phi)``, ``f(phi) = sum_i Psi_i w_i / sum_i Psi_i``,
``Psi_i = exp(h (cos(phi - c_i) - 1))`` (eq. 14) and ``w_i`` in R^2: the forcing is
a 2-D vector expressed in a local frame ``T``:

``frame="centre"`` (default)
    a frame ``E = [e1, e2]`` fixed in the tangent plane at the centre ``g`` and
    carried to ``y`` by parallel transport along the geodesic, ``T = P_{g->y} E``.
    The forcing then depends on the phase and the position only; on a flat mesh
    it is exactly a Euclidean rhythmic DMP.  ``e1`` points from the centre towards
    the start (the *reference* sample of the demonstration), so a start elsewhere
    around the centre rotates the pattern with it.
``frame="velocity"``
    the paper's ``T(y, z) = [z/|z|, n x z/|z|]``.  Measured less stable (see
    README §Skills and DESIGN-NOTES §4): kept for comparison.

Conventions the paper leaves open (DESIGN-NOTES §5-7), as implemented here:

* **amplitude** ``r = ||Log_{y0}(g)||``.  The skill stores its *reference
  radius*: the distance from the centre of the reference sample, which is the
  demonstration's first sample unless that lies within 25 % of the largest
  centre distance (a figure-8 starting at its crossing point, ``r = 0``); then
  the sample farthest from the centre is the reference and a rollout from a given
  ``start`` begins at that sample's phase.  The rollout's scale is
  ``||Log_{start}(g)|| / reference radius`` (1 on the demonstration itself).
* **initial velocity** (paper: "the algorithm determines the proper initial
  velocity"): the demonstration's velocity at the starting phase, expressed in
  the centre frame and scaled like the pattern, transported to the start: the
  orbit's own on a flat neighbourhood.  On a curved one (with a ``start`` and a
  fixed centre) it is not (up to ~13 % off on the bunny, a first-cycle
  transient of ~1.5e-2 of the pattern), so the rollout reads the velocity and
  the phase from a warm-up run's settled orbit at the point nearest the start,
  and scales the amplitude (by ~1e-3) so the orbit passes through the start
  (:func:`settled_state`, ``settle=True``).  Either way the rollout
  starts on the orbit instead of converging to it.
* **integration**: semi-implicit Euler on the manifold: ``z`` is updated in the
  tangent plane at ``y``, ``y`` steps with the exponential map (straightest walk),
  and ``z`` is carried to the new point by the walk's own parallel transport.
* **boundary**: a step that reaches the mesh boundary stops on it and keeps only
  the velocity component along the boundary (or inwards); the next step leaves
  along the edge or inwards, never out, so the path slides along a hole's rim
  instead of sticking to it.  Such samples are flagged in ``hit_boundary``.

The mathematics is in free functions; :class:`MeshDMP` is a thin class holding a fitted
skill's values and calling them:

=================================  ========================================================
canonical system                   :func:`angular_frequency`, :func:`canonical_phase`
forcing term (eq. 14)              :func:`basis_centres`, :func:`basis`, :func:`forcing`
learning (eqs. 15-18)              :func:`learn_forcing` = :func:`samples_on_mesh` (closest
                                   points, tangent velocities, covariant accelerations),
                                   :func:`logs_to_centre`, :func:`reference_sample`,
                                   :func:`target_forcing` (eq. 17, world frame),
                                   :func:`tangent_frame`, :func:`local_forcing`,
                                   :func:`fit_weights` (least squares)
transformation system (eq. 13)     :func:`transformation_step` (one step),
                                   :func:`centre_frame_forcing`
rollout                            :func:`initial_state`, :func:`settled_state`,
                                   :func:`integrate_reference` (readable loop),
                                   :func:`integrate_compiled` (the same steps, compiled);
                                   the constants in a :class:`SkillDynamics`
=================================  ========================================================
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Callable, NamedTuple

import numpy as np

from . import _exp_map as K
from . import _rollout_fast as RF
from .demonstration import Demonstration, FitReport, prepare_demonstration
from .errors import SkillError
from .geodesic import pack
from .mesh import Mesh
from .moving import CentreTrack, into_face
from .surface_point import SurfacePoint

if TYPE_CHECKING:
    from ._window_propagation import Windows

__all__ = [
    "SETTLE_MAX_CYCLES",
    "SETTLE_MIN_BUDGET",
    "SETTLE_TIME_CONSTANTS",
    "SETTLE_WINDOW",
    "SKILL_FORMAT",
    "SKILL_VERSION",
    "SKILL_VERSIONS_READ",
    "DMPState",
    "LearnedForcing",
    "MeshDMP",
    "MeshSamples",
    "SkillDynamics",
    "Trajectory",
    "angular_frequency",
    "basis",
    "basis_centres",
    "canonical_phase",
    "centre_frame_forcing",
    "fit_weights",
    "flat_around",
    "forcing",
    "initial_state",
    "integrate_compiled",
    "integrate_reference",
    "learn_forcing",
    "local_forcing",
    "logs_to_centre",
    "reference_sample",
    "reproduction_rmse",
    "samples_on_mesh",
    "settled_state",
    "tangent_frame",
    "target_forcing",
    "transformation_step",
]

SKILL_FORMAT = "meshdmp.skill"
SKILL_VERSION = 2
#: skill file versions this meshdmp reads (1: before the fit record; 2: with ``"fit"``)
SKILL_VERSIONS_READ = (1, 2)
#: the reference sample is the first one unless it is this close to the centre (fraction of max)
NEAR_CENTRE = 0.25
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


# ------------------------------------------------------- canonical system and forcing term
def angular_frequency(period: float) -> float:
    """``Omega = 2 pi / period`` (rad/s), the canonical system's rate (eq. 12: ``phi_dot = Omega``)."""
    return 2 * np.pi / period


def canonical_phase(t, period: float, phase0: float = 0.0) -> np.ndarray:
    """The canonical system's phase ``phi(t) = phase0 + Omega t``, shape of ``t`` (rad)."""
    return phase0 + angular_frequency(period) * np.asarray(t, dtype=float)


def basis_centres(n_basis: int) -> np.ndarray:
    """Phases ``c_i`` of the basis functions, evenly spaced on [0, 2 pi)."""
    return np.linspace(0.0, 2 * np.pi, n_basis, endpoint=False)


def basis(phi, centres: np.ndarray, width: float) -> np.ndarray:
    """Normalised periodic Gaussian basis ``Psi_i / sum Psi`` (eq. 14), shape (n, N)."""
    phi = np.atleast_1d(np.asarray(phi, dtype=float))
    psi = np.exp(width * (np.cos(phi[:, None] - centres[None, :]) - 1.0))
    return psi / psi.sum(axis=1, keepdims=True)


def forcing(phi, weights: np.ndarray, centres: np.ndarray, width: float) -> np.ndarray:
    """The local forcing ``f(phi) = sum_i Psi_i w_i / sum_i Psi_i`` (eq. 14, per unit radius),
    shape (n, 2), for ``weights`` (N, 2), basis ``centres`` (N,) and ``width`` ``h``."""
    return basis(phi, centres, width) @ weights


def tangent_frame(n: np.ndarray, e1: np.ndarray) -> np.ndarray:
    """(3, 2) orthonormal frame ``[e1, n x e1]`` of the plane normal to ``n`` (3,), ``e1`` (3,)
    first projected into that plane."""
    e1 = e1 - (e1 @ n) * n
    e1 = e1 / np.linalg.norm(e1)
    return np.column_stack([e1, np.cross(n, e1)])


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


# ---------------------------------------------------------------- learning (eqs. 15-18)
@dataclass
class MeshSamples:
    """The used samples of a demonstration on the mesh (``D`` of §III-D), one row per sample.

    Attributes
    ----------
    points : list of SurfacePoint, length n
        ``y_k``, the closest surface points of the demonstration's samples.
    positions : array, shape (n, 3)
        Their positions.
    velocities : array, shape (n, 3)
        ``y_dot_k``, projected onto ``T_{y_k}`` preserving their norm.
    accelerations : array, shape (n, 3)
        ``Nabla_{y_dot} y_dot`` at ``y_k``: the neighbours' velocities transported to ``y_k``
        along the chord's walk, centred difference (eq. 18).
    phase : array, shape (n,)
        Canonical phase of each sample (rad).
    omega : array, shape (n,)
        ``dphi/dt`` of each sample (rad/s).
    """

    points: list
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    phase: np.ndarray
    omega: np.ndarray


def samples_on_mesh(mesh: Mesh, demo: Demonstration) -> MeshSamples:
    """Project a demonstration (:func:`meshdmp.demonstration.prepare_demonstration`) onto the
    mesh: closest points, tangent velocities, covariant accelerations (eq. 18); the used
    samples only."""
    faces, bary, Y, _ = mesh.project_many(demo.positions)
    use = np.flatnonzero(demo.used)
    pts = [SurfacePoint(int(f), b, y) for f, b, y in zip(faces, bary, Y)]
    FN = mesh.face_normals
    Yd = np.array([K.project_to_face_plane(FN, p.face, v) for p, v in zip(pts, demo.velocities)])
    # covariant acceleration: transport neighbours' velocities to y_k along the short walk
    nxt = np.array([_transport_sample(mesh, pts[demo.next[k]], pts[k], Yd[demo.next[k]]) for k in use])
    prv = np.array([_transport_sample(mesh, pts[demo.prev[k]], pts[k], Yd[demo.prev[k]]) for k in use])
    A = (nxt - prv) / (2 * demo.step)
    return MeshSamples([pts[k] for k in use], Y[use], Yd[use], A, demo.phase[use], demo.omega[use])


def _transport_sample(mesh: Mesh, p: SurfacePoint, q: SurfacePoint, v: np.ndarray) -> np.ndarray:
    """Transport ``v`` from ``p`` to a nearby ``q`` along the walk that follows the chord
    (consecutive samples are a few faces apart at most), landing in ``q``'s plane."""
    if p.face == q.face:
        return v
    R = mesh.log_and_transport(p, q, path="chord")[1]
    return K.project_to_face_plane(mesh.face_normals, q.face, R @ v)


def logs_to_centre(mesh: Mesh, samples: MeshSamples, g: SurfacePoint) -> tuple[np.ndarray, np.ndarray]:
    """``Log_{y_k}(g)`` (n, 3) and the transports ``T_{y_k} -> T_g`` (n, 3, 3) of every sample,
    from one geodesic structure of ``g`` covering the whole demonstration."""
    radius = 2.0 * np.linalg.norm(samples.positions - g.position, axis=1).max() + 4 * mesh.mean_edge_length
    mesh.cache.get(g, radius)
    n = len(samples.points)
    L = np.empty((n, 3))
    Rs = np.empty((n, 3, 3))
    for k, p in enumerate(samples.points):
        L[k], Rs[k] = mesh.log_and_transport(p, g)
    return L, Rs


def reference_sample(dist: np.ndarray) -> int:
    """Index of the reference sample among the centre distances ``dist`` (n,): the first
    sample, unless it lies within ``NEAR_CENTRE`` of the largest distance (a figure-8 starting
    at its crossing): then the farthest one."""
    return 0 if dist[0] >= NEAR_CENTRE * dist.max() else int(np.argmax(dist))


def target_forcing(samples: MeshSamples, log_g: np.ndarray, alpha: float, beta: float) -> np.ndarray:
    """The desired forcing in world coordinates (eq. 17), shape (n, 3)::

        f_k = Nabla y_dot_k / Omega_k^2 - alpha (beta Log_{y_k}(g) - y_dot_k / Omega_k)
    """
    omega = samples.omega[:, None]
    return samples.accelerations / omega**2 - alpha * (beta * log_g - samples.velocities / omega)


def local_forcing(mesh: Mesh, samples: MeshSamples, fw: np.ndarray, Rs: np.ndarray, E: np.ndarray,
                  frame: str, r_ref: float) -> np.ndarray:
    """The desired forcing in the local frame per unit reference radius (eq. 17's ``T_k^-1``),
    shape (n, 2): ``E^T P_{y_k -> g} f_k / r`` with ``frame="centre"`` (``E`` (3, 2) the centre
    frame, ``Rs`` (n, 3, 3) the transports to ``g``), or in the velocity frame
    ``[y_dot/|y_dot|, n x y_dot/|y_dot|]`` of each sample with ``frame="velocity"``."""
    if frame == "centre":
        return np.einsum("ji,kj->ki", E, np.einsum("kij,kj->ki", Rs, fw)) / r_ref
    FN = mesh.face_normals
    return np.array([tangent_frame(FN[p.face], v).T @ f
                     for p, v, f in zip(samples.points, samples.velocities, fw)]) / r_ref


def fit_weights(phi: np.ndarray, floc: np.ndarray, centres: np.ndarray, width: float) -> tuple[np.ndarray, float]:
    """Least-squares weights ``W`` (N, 2) of the forcing term reproducing ``floc`` (n, 2) at the
    phases ``phi`` (n,), and the fit's RMS residual (per unit radius)."""
    Psi = basis(phi, centres, width)
    W, *_ = np.linalg.lstsq(Psi, floc, rcond=None)
    return W, float(np.sqrt(np.mean(np.sum((Psi @ W - floc) ** 2, axis=1))))


@dataclass
class LearnedForcing:
    """What fitting the forcing term from a demonstration learns (:func:`learn_forcing`).

    Attributes
    ----------
    weights : array, shape (N, 2)
    reference_radius : float
        Centre distance of the reference sample (:func:`reference_sample`).
    reference_phase : float
        Its phase (rad).
    extent : float
        The largest centre distance over the reference radius.
    axis : array, shape (3,)
        ``e1`` of the centre frame at ``g``: from the centre towards the reference sample.
    initial_velocity, start_velocity : array, shape (2,)
        ``z`` at the reference sample and at the first sample, in the centre frame per unit
        reference radius.
    forcing_rmse : float
        RMS residual of the least-squares forcing fit (mesh units / s^2 scaled as ``z``).
    samples : MeshSamples
        The used samples the weights were fitted on.
    """

    weights: np.ndarray
    reference_radius: float
    reference_phase: float
    extent: float
    axis: np.ndarray
    initial_velocity: np.ndarray
    start_velocity: np.ndarray
    forcing_rmse: float
    samples: MeshSamples


def learn_forcing(mesh: Mesh, demo: Demonstration, g: SurfacePoint, alpha: float, beta: float,
                  frame: str, centres: np.ndarray, width: float) -> LearnedForcing:
    """Fit the forcing term of a MeshDMP with centre ``g`` to a demonstration (eqs. 15-18):
    :func:`samples_on_mesh`, :func:`logs_to_centre`, :func:`reference_sample`,
    :func:`target_forcing`, the centre frame, :func:`local_forcing`, :func:`fit_weights`."""
    samples = samples_on_mesh(mesh, demo)
    L, Rs = logs_to_centre(mesh, samples, g)
    dist = np.linalg.norm(L, axis=1)
    if dist.max() <= 1e-12 * mesh.diagonal:
        raise SkillError("the demonstration does not move away from its centre: nothing to learn")
    k_ref = reference_sample(dist)
    r_ref = float(dist[k_ref])
    fw = target_forcing(samples, L, alpha, beta)
    # e1: from the centre towards the reference sample, in T_g
    E = tangent_frame(mesh.face_normals[g.face], -(Rs[k_ref] @ L[k_ref]))
    floc = local_forcing(mesh, samples, fw, Rs, E, frame, r_ref)
    W, rmse = fit_weights(samples.phase, floc, centres, width)
    Yd, w0, wr = samples.velocities, float(samples.omega[0]), float(samples.omega[k_ref])
    return LearnedForcing(
        weights=W,
        reference_radius=r_ref,
        reference_phase=float(samples.phase[k_ref]),
        extent=float(dist.max() / r_ref),
        axis=E[:, 0].copy(),
        initial_velocity=E.T @ (Rs[k_ref] @ (Yd[k_ref] / wr)) / r_ref,
        start_velocity=E.T @ (Rs[0] @ (Yd[0] / w0)) / r_ref,
        forcing_rmse=rmse * r_ref,
        samples=samples,
    )


def reproduction_rmse(roll: "Trajectory", samples: MeshSamples) -> float:
    """RMS distance (mesh units) between a rollout of one period and every used sample at its
    phase (sample for sample when the rollout is on the samples' grid, else interpolated)."""
    phi, Y = samples.phase, samples.positions
    if len(roll.t) == len(phi) and np.allclose(phi, roll.phase, rtol=0, atol=1e-9):
        err = roll.positions - Y  # one period of uniform samples: sample for sample
    else:
        ph = np.append(roll.phase, 2 * np.pi)
        rp = np.vstack([roll.positions, roll.positions[:1]])
        at = np.mod(phi, 2 * np.pi)
        err = np.column_stack([np.interp(at, ph, rp[:, c]) for c in range(3)]) - Y
    return float(np.sqrt(np.mean(np.sum(err**2, axis=1))))


# ---------------------------------------------------------------- execution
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
    z0 = K.project_to_face_plane(mesh.face_normals, y0.face, R0.T @ (E @ zloc) * r)
    return DMPState(y0, z0, phase0, E, r)


Integrator = Callable[[Mesh, CentreTrack, DMPState, int, float, float, SkillDynamics], "Trajectory"]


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
    z = K.project_to_face_plane(mesh.face_normals, y0.face, v / omega)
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
    return r * K.mtv3(R, E[:, 0] * f2[0] + E[:, 1] * f2[1])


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
    zt = K.tangent_part(zt, FN[face])
    if hit:  # on the boundary: step along it or inwards, never out
        zt = K.keep_inside(V, F, FN, ADJ, face, bary, zt, RF.BOUNDARY_MARGIN)
    face, bary, pos, hit, _, Rw, _, _ = K.walk(V, F, FN, ADJ, face, bary, dt * omega * zt, path, False)
    z = K.tangent_part(K.mv3(Rw, zt), FN[face])
    if hit:  # keep only the velocity along the boundary (or inwards)
        z = K.keep_inside(V, F, FN, ADJ, face, bary, z, 0.0)
    return face, bary, pos, z, hit


def _trajectory(mesh: Mesh, t: np.ndarray, positions: np.ndarray, velocities: np.ndarray, faces: np.ndarray,
                bary: np.ndarray, hit: np.ndarray, centres: np.ndarray, init: DMPState, period: float, dt: float,
                dyn: SkillDynamics) -> "Trajectory":
    return Trajectory(
        t=t, positions=positions, velocities=velocities, normals=np.array(mesh.face_normals[faces]), faces=faces,
        bary=bary, hit_boundary=hit, centres=centres, phase=canonical_phase(t, period, init.phase),
        info={"scale": init.r / dyn.reference_radius, "frame": dyn.frame, "period": period, "dt": dt},
    )


def integrate_reference(mesh: Mesh, track: CentreTrack, init: DMPState, n_steps: int, dt: float, period: float,
                        dyn: SkillDynamics) -> "Trajectory":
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
        f2 = np.array(RF.basis_forcing(phase0 + omega * k * dt, dyn.centres, dyn.width, dyn.weights))
        if dyn.frame == "centre":
            fw = centre_frame_forcing(f2, track.frame(k, E0), R, r)
        else:
            zn = np.linalg.norm(z)
            if zn > 1e-12:
                zdir = z / zn
            fw = RF.velocity_forcing(FN[face], zdir, f2[0], f2[1], r)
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
                       dyn: SkillDynamics) -> "Trajectory":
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
    out = RF.RolloutBuffers(np.empty((n_steps, 3)), np.empty((n_steps, 3)), np.empty(n_steps, dtype=np.int64),
                            np.empty((n_steps, 3)), np.zeros(n_steps, dtype=bool))
    geometry = RF.mesh_arrays(mesh)
    consts = RF.LoopConstants(dyn.weights, dyn.centres, float(dyn.width), float(dyn.alpha), float(dyn.beta),
                              float(omega), float(dt), float(r), float(phase0), dyn.frame == "velocity")
    nz = np.linalg.norm(z)
    state = RF.LoopState(0, int(y.face), y.bary.copy(), y.position.copy(), z, z / nz if nz > 0 else np.zeros(3), False)
    while True:
        arrays = RF.CentreArrays(windows, covered, anchor_face, anchor_pos, anchor_of_step, offsets, frames)
        state = RF.integrate(geometry, arrays, consts, state, out)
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


class MeshDMP:
    """A rhythmic skill on meshes: learn it on one surface, run it on any.

    A thin class over this module's functions: :meth:`fit` holds what
    :func:`learn_forcing` returns, :meth:`rollout` runs :func:`initial_state`,
    :func:`settled_state` and :func:`integrate_compiled` (or
    :func:`integrate_reference`) with :attr:`dynamics`.

    Parameters
    ----------
    n_basis : int
        Number ``N`` of periodic Gaussian basis functions.
    alpha, beta : float
        Gains of the transformation system (``beta`` defaults to ``alpha / 4``).
    frame : {"centre", "velocity"}
        Local frame of the forcing term (module docstring).
    width : float, optional
        Basis width ``h`` (default ``N``; DESIGN-NOTES §6).
    """

    def __init__(
        self,
        n_basis: int = 20,
        alpha: float = 22.0,
        beta: float | None = None,
        frame: str = "centre",
        width: float | None = None,
    ) -> None:
        if int(n_basis) < 2:
            raise SkillError(f"n_basis must be at least 2, got {n_basis}")
        if not (np.isfinite(alpha) and alpha > 0):
            raise SkillError(f"alpha must be a positive number, got {alpha}")
        if frame not in ("centre", "velocity"):
            raise SkillError(f"frame must be 'centre' or 'velocity', got {frame!r}")
        self.n_basis = int(n_basis)
        self.alpha = float(alpha)
        self.beta = float(alpha) / 4.0 if beta is None else float(beta)
        self.frame = frame
        self.width = float(self.n_basis if width is None else width)
        self.centres_phase = basis_centres(self.n_basis)
        self.weights_: np.ndarray | None = None
        self.fit_report_: FitReport | None = None

    # ------------------------------------------------------------- learning
    def _check_fitted(self) -> np.ndarray:
        """The weights, or a :class:`SkillError` when the skill has not been fitted."""
        if self.weights_ is None:
            raise SkillError("this MeshDMP has not been fitted: call fit() or MeshDMP.load()")
        return self.weights_

    @property
    def dynamics(self) -> SkillDynamics:
        """The fitted transformation system's constants (:class:`SkillDynamics`)."""
        W = self._check_fitted()
        return SkillDynamics(self.alpha, self.beta, W, self.centres_phase, self.width, self.frame,
                             self.reference_radius_)

    def fit(self, mesh: Mesh, t, positions, centre=None, period: float | None = None) -> "MeshDMP":
        """Learn the forcing term from a recording of one or several cycles (eqs. 15-18).

        The recording is analysed by :func:`meshdmp.demonstration.prepare_demonstration`
        (uneven timestamps resampled to the median step, gaps reported, the period found and
        refined over whole cycles, noise smoothed, a hovering tool projected); what it found
        is ``self.fit_report_``.  Then: the samples are projected onto the mesh (closest
        point), their velocities onto the tangent planes preserving their norm, the covariant
        acceleration by transporting the neighbours' velocities (eq. 18, centred), and the
        weights of every used sample of every cycle by one least-squares fit, each sample with
        its own ``Omega = dphi/dt`` (:func:`learn_forcing`, whose steps are the free functions of
        this module); then one period is rolled out to measure ``rmse_``.

        Parameters
        ----------
        mesh : Mesh
        t : array, shape (n,)
            Sample times (s), strictly increasing.  One period of uniform samples (the period
            is then ``n * dt``) fits exactly as it always did.
        positions : array, shape (n, 3)
            Cartesian samples, on the part or within ``mesh.offset_tolerance`` of it.
        centre : point or SurfacePoint, optional
            The centre ``g``; default the projection of the used samples' mean.
        period : float, optional
            The cycle period (s), if known; default: estimated from the recording.
        """
        demo = prepare_demonstration(mesh, t, positions, period=period)
        used = demo.positions[demo.used]
        # the rollout moves a centre off a curved vertex/edge (moving.into_face): so does the fit
        g = into_face(mesh, mesh.surface_point(used.mean(axis=0) if centre is None else centre))
        learned = learn_forcing(mesh, demo, g, self.alpha, self.beta, self.frame, self.centres_phase, self.width)
        self.weights_ = learned.weights
        self.period_ = float(demo.report.period)
        self.dt_ = demo.step
        self.centre_ = g.position.copy()
        self.start_ = learned.samples.positions[0].copy()
        self.axis_ = learned.axis
        self.reference_radius_ = learned.reference_radius
        self.reference_phase_ = learned.reference_phase
        self.extent_ = learned.extent
        self.initial_velocity_ = learned.initial_velocity
        self.start_velocity_ = learned.start_velocity
        self.fit_mesh_ = mesh.name
        self.fit_report_ = demo.report
        self.forcing_rmse_ = learned.forcing_rmse
        # reproduction: one period rolled out from the start, against every used sample at its phase
        roll = self.rollout(mesh, centre=g, duration=self.period_ - 0.5 * self.dt_, dt=self.dt_)
        self.rmse_ = reproduction_rmse(roll, learned.samples)
        self.demo_positions_ = learned.samples.positions
        return self

    # ------------------------------------------------------------- execution
    def forcing(self, phi) -> np.ndarray:
        """The learned local forcing ``f(phi)`` (2-D, per unit radius), shape (n, 2)."""
        return forcing(phi, self._check_fitted(), self.centres_phase, self.width)

    def rollout(
        self,
        mesh: Mesh,
        start=None,
        centre=None,
        duration: float | None = None,
        dt: float = 0.001,
        period: float | None = None,
        scale: float | None = None,
        fast: bool = True,
        settle: bool = True,
    ) -> Trajectory:
        """Integrate the MeshDMP on ``mesh``.

        Parameters
        ----------
        start : point or SurfacePoint, optional
            Initial position ``y0``; default the demonstration's first sample.
        centre : point, SurfacePoint or callable ``t -> point``, optional
            The centre ``g`` (default the learned one), or a moving centre; a
            callable that maps an array of times (n,) to (n, 3) is called once.
        duration : float, optional
            Seconds to integrate (default one period).
        dt : float
            Integration step (s).
        period : float, optional
            Cycle period (default the demonstration's).
        scale : float, optional
            Override the amplitude scale (default ``||Log_{y0}(g)|| / reference radius``).
        fast : bool
            Use the compiled integrator (default); ``False`` runs the readable
            reference loop, which computes the same steps.
        settle : bool
            With a ``start`` and a fixed centre on a curved neighbourhood, begin
            on the settled orbit (:func:`settled_state`: the initial velocity
            and phase are read from a warm-up run, which costs about one period
            of integration, and the amplitude is adjusted by ~1e-3 so that the
            orbit passes through the start unless ``scale`` is given) instead of
            with the demonstration's velocity, which is the orbit's only where
            the surface is flat.  ``False`` keeps the demonstration's velocity
            (and its transient of up to ~1.5e-2 of the pattern in the first
            cycle, measured on the bunny).
        """
        dyn = self.dynamics
        period = self.period_ if period is None else float(period)
        if not (np.isfinite(period) and period > 0):
            raise SkillError(f"period must be a positive number of seconds, got {period}")
        duration = period if duration is None else float(duration)
        if not (np.isfinite(dt) and dt > 0):
            raise SkillError(f"dt must be a positive number of seconds, got {dt}")
        if not (np.isfinite(duration) and duration > 0):
            raise SkillError(f"duration must be a positive number of seconds, got {duration}")
        if scale is not None and not (np.isfinite(scale) and scale > 0):
            raise SkillError(f"scale must be a positive number, got {scale}")
        n_steps = int(np.floor(duration / dt + 1e-9)) + 1
        if n_steps > 20_000_000:
            raise SkillError(f"{n_steps} steps requested: more than the 20 million a rollout may take")
        track = CentreTrack.create(mesh, self, centre, n_steps, dt, start=start, scale=scale)
        init = initial_state(
            mesh, track, start, scale, demo_start=self.start_, start_velocity=self.start_velocity_,
            reference_phase=self.reference_phase_, initial_velocity=self.initial_velocity_, axis=self.axis_,
            reference_radius=self.reference_radius_,
        )
        integrate = integrate_compiled if fast else integrate_reference
        if settle and start is not None and track.anchor_of_step is None and not flat_around(mesh, track):
            budget = max(2 * n_steps, SETTLE_MIN_BUDGET)
            init = settled_state(integrate, mesh, track, init, dt, period, dyn, budget, rescale=scale is None)
        return integrate(mesh, track, init, n_steps, dt, period, dyn)

    # ------------------------------------------------------------- storage
    def to_dict(self) -> dict:
        """A JSON-able, versioned description holding every convention needed to run it."""
        W = self._check_fitted()
        return {
            "format": SKILL_FORMAT,
            "version": SKILL_VERSION,
            "n_basis": self.n_basis,
            "alpha": self.alpha,
            "beta": self.beta,
            "frame": self.frame,
            "basis_width": self.width,
            "basis_centres": self.centres_phase.tolist(),
            "canonical_system": "phi_dot = Omega = 2 pi / period",
            "period": self.period_,
            "dt": self.dt_,
            "weights": W.tolist(),
            "reference_radius": self.reference_radius_,
            "reference_phase": self.reference_phase_,
            "extent": self.extent_,
            "initial_velocity": self.initial_velocity_.tolist(),
            "start_velocity": self.start_velocity_.tolist(),
            "centre": self.centre_.tolist(),
            "start": self.start_.tolist(),
            "axis": self.axis_.tolist(),
            "fit_mesh": self.fit_mesh_,
            "rmse": self.rmse_,
            "fit": None if self.fit_report_ is None else self.fit_report_.to_dict(),
        }

    @classmethod
    def from_dict(cls, d: dict) -> "MeshDMP":
        """Rebuild a skill from :meth:`to_dict` output; refuses unknown formats/versions."""
        if not isinstance(d, dict) or d.get("format") != SKILL_FORMAT:
            raise SkillError(f"not a MeshDMP skill (expected format {SKILL_FORMAT!r})")
        if d.get("version") not in SKILL_VERSIONS_READ:
            raise SkillError(
                f"skill version {d.get('version')!r} is not supported by this meshdmp (it reads versions "
                f"{', '.join(map(str, SKILL_VERSIONS_READ))}); upgrade meshdmp or re-fit the skill"
            )
        try:
            s = cls(int(d["n_basis"]), float(d["alpha"]), float(d["beta"]), str(d["frame"]), float(d["basis_width"]))
            s.centres_phase = np.asarray(d["basis_centres"], dtype=float)
            s.weights_ = np.asarray(d["weights"], dtype=float).reshape(s.n_basis, 2)
            s.period_ = float(d["period"])
            s.dt_ = float(d["dt"])
            s.reference_radius_ = float(d["reference_radius"])
            s.reference_phase_ = float(d["reference_phase"])
            s.extent_ = float(d["extent"])
            s.initial_velocity_ = np.asarray(d["initial_velocity"], dtype=float).reshape(2)
            s.start_velocity_ = np.asarray(d["start_velocity"], dtype=float).reshape(2)
            s.centre_ = np.asarray(d["centre"], dtype=float).reshape(3)
            s.start_ = np.asarray(d["start"], dtype=float).reshape(3)
            s.axis_ = np.asarray(d["axis"], dtype=float).reshape(3)
            s.fit_mesh_ = str(d.get("fit_mesh", ""))
            s.rmse_ = float(d.get("rmse", np.nan))
            s.fit_report_ = None if d.get("fit") is None else FitReport.from_dict(d["fit"])
        except (KeyError, TypeError, ValueError) as exc:
            raise SkillError(f"malformed skill: {exc!r}") from None
        if len(s.centres_phase) != s.n_basis or not np.isfinite(s.weights_).all():
            raise SkillError("malformed skill: basis centres/weights do not match n_basis or are not finite")
        return s

    def save(self, path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=1))

    @classmethod
    def load(cls, path) -> "MeshDMP":
        try:
            d = json.loads(Path(path).read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise SkillError(f"cannot read skill file {path}: {exc}") from None
        return cls.from_dict(d)
