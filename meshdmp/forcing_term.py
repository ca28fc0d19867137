"""The canonical system (eq. 12) and the forcing term (eq. 14) of a MeshDMP (paper §III-C).

::

    phi_dot = Omega = 2 pi / period                                   (canonical system)
    f(phi)  = sum_i Psi_i(phi) w_i / sum_i Psi_i(phi),  Psi_i = exp(h (cos(phi - c_i) - 1))

``f`` is 2-D, per unit radius, in a local frame ``T`` of the tangent plane
(:func:`tangent_frame`); :mod:`meshdmp.learning` fits its weights ``w_i``,
:mod:`meshdmp.rollout` applies it.  Everything here is a pure function of arrays.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "angular_frequency",
    "basis",
    "basis_centres",
    "canonical_phase",
    "forcing",
    "tangent_frame",
]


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
