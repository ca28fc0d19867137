"""Learning a MeshDMP's forcing term from a demonstration (paper §III-D, eqs. 15-18).

A demonstration (:func:`meshdmp.demonstration.prepare_demonstration`: uniform samples, their
phase and ``Omega``) is inverted into the forcing term's weights::

    samples_on_mesh     closest points y_k, tangent velocities, covariant accelerations (eq. 18)
    logs_to_centre      Log_{y_k}(g) and the transports T_{y_k} -> T_g (one geodesic structure)
    reference_sample    the sample that sets the pattern's radius and the centre frame's e1
    target_forcing      f_k in world coordinates (eq. 17)
    local_forcing       in the local frame, per unit reference radius (eq. 17's T_k^-1)
    fit_weights         least squares on the basis (eq. 14)
    = learn_forcing     -> LearnedForcing

and :func:`reproduction_rmse` measures a rollout of the fitted skill against the samples.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _exp_map
from .demonstration import Demonstration
from .errors import SkillError
from .forcing_term import basis, tangent_frame
from .mesh import Mesh
from .rollout import Trajectory
from .surface_point import SurfacePoint

__all__ = [
    "NEAR_CENTRE",
    "LearnedForcing",
    "MeshSamples",
    "fit_weights",
    "learn_forcing",
    "local_forcing",
    "logs_to_centre",
    "reference_sample",
    "reproduction_rmse",
    "samples_on_mesh",
    "target_forcing",
]

#: the reference sample is the first one unless it is this close to the centre (fraction of max)
NEAR_CENTRE = 0.25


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
    Yd = np.array([_exp_map.project_to_face_plane(FN, p.face, v) for p, v in zip(pts, demo.velocities)])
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
    return _exp_map.project_to_face_plane(mesh.face_normals, q.face, R @ v)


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


def reproduction_rmse(roll: Trajectory, samples: MeshSamples) -> float:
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
