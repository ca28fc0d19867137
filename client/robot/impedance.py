"""The Cartesian impedance law of the simulated iiwa, one control step (compiled, numba).

What a torque-controlled arm runs on its real-time side (paper §IV-B)::

    e   = [x_d - x ; log(R_d R^T)]                    pose error (world frame, TCP)
    F   = Lambda (a_d - Jdot qdot) + K e + D (v_d - J qdot)
    tau = J^T F + n(q, qdot) + N^T (k_0 (q_0 - q) - d_0 qdot)          clipped at tau_max

with ``K = R_d blkdiag(2500, 2500, 1200 N/m; 180, 180, 180 Nm/rad) R_d^T`` (the paper's
stiffness in the commanded tool frame), ``Lambda = (J M^-1 J^T)^-1`` the task-space inertia and
``D = Lambda^1/2 K^1/2 + K^1/2 Lambda^1/2`` (critical damping per direction), ``n`` gravity and
Coriolis from the simulator's inverse dynamics, ``N^T = I - J^T (M^-1 J^T Lambda)^T`` the
dynamically consistent nullspace projector with a posture term towards ``q_0``.  The caller
(:class:`~meshdmp.client.robot.iiwa.Iiwa14Robot`) clips the torques at the limits.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from meshdmp.rotations import matrix_to_rotvec

__all__ = ["impedance_torque"]

_jit = njit(cache=True, nogil=True)


@_jit
def sym_sqrt(A: np.ndarray) -> np.ndarray:
    """Square root of a symmetric positive semi-definite matrix."""
    w, U = np.linalg.eigh(A)
    return (U * np.sqrt(np.maximum(w, 0.0))) @ U.T


@_jit
def frame_gain(Rd: np.ndarray, k: np.ndarray) -> np.ndarray:
    """``blkdiag(Rd diag(k[:3]) Rd^T, Rd diag(k[3:]) Rd^T)``, shape (6, 6)."""
    G = np.zeros((6, 6))
    G[:3, :3] = (Rd * k[:3]) @ Rd.T
    G[3:, 3:] = (Rd * k[3:]) @ Rd.T
    return G


@_jit
def impedance_torque(J, J_prev, M, n, q, qd, x, R, xd, Rd, vd, ad, K, k0, q0, dt, feedforward):
    """Joint torques of the Cartesian impedance law (module docstring), one control step.

    Parameters
    ----------
    J, J_prev : array, shape (6, 7)
        TCP Jacobian (linear; angular) now and one step earlier (for ``Jdot qdot``).
    M : array, shape (7, 7)
        Joint-space inertia.
    n : array, shape (7,)
        Gravity and Coriolis torques (inverse dynamics at zero acceleration).
    q, qd : array, shape (7,)
    x : array, shape (3,), R : array, shape (3, 3)
        TCP pose (base frame).
    xd, Rd : array, shape (3,), (3, 3)
        Reference TCP pose.
    vd, ad : array, shape (6,)
        Reference twist and its derivative (world frame).
    K : array, shape (6,)
        Stiffness in the reference's tool frame.
    k0 : float
        Nullspace posture stiffness (damping ``2 sqrt(k0)``).
    q0 : array, shape (7,)
        Posture.
    dt : float
    feedforward : bool

    Returns
    -------
    tau : array, shape (7,)
        Unclipped joint torques.
    F : array, shape (6,)
        Task-space wrench (N, Nm; world frame).
    """
    e = np.empty(6)
    e[:3] = xd - x
    e[3:] = matrix_to_rotvec(Rd @ R.T)
    v = J @ qd
    Minv_Jt = np.linalg.solve(M, np.ascontiguousarray(J.T))
    Lam = np.linalg.inv(J @ Minv_Jt)
    Lam = 0.5 * (Lam + Lam.T)
    Ks = frame_gain(Rd, np.sqrt(K))
    Ls = sym_sqrt(Lam)
    D = Ls @ Ks + Ks @ Ls
    F = frame_gain(Rd, K) @ e + D @ (vd - v)
    if feedforward:
        F += Lam @ (ad - (J - J_prev) @ qd / dt)
    Jbar = Minv_Jt @ Lam
    N_T = np.eye(7) - J.T @ Jbar.T
    tau0 = k0 * (q0 - q) - 2.0 * math.sqrt(k0) * qd
    return J.T @ F + n + N_T @ tau0, F
