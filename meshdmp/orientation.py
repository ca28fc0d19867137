"""Orientation set-points for an impedance-controlled tool on a surface (paper §IV-B).

The paper's controller set-point is a frame centred at the MeshDMP position with
its z axis pointing *into* the object; the rotation about that axis is the one
that minimises end-effector motion, and the orientation is smoothed by a
first-order low-pass filter because the face normals jump at triangle edges.
Positions are used unfiltered (they come from a second-order system and are
smooth already).

The construction here, per sample ``k`` with outward unit normal ``n_k``:

1. **Raw frame** ``R_k = [x_k, z_k x x_k, z_k]`` with ``z_k = -n_k``.  The x axis
   is the previous x axis carried by the *minimal rotation* that takes
   ``z_{k-1}`` onto ``z_k`` (Rodrigues about ``z_{k-1} x z_k``): the rotation
   between consecutive raw frames has no component about the tool axis, which is
   the smallest end-effector rotation that reaches the new normal.  For an
   antipodal flip (``z_k = -z_{k-1}``) the half turn about ``x_{k-1}`` is used.
   The first x axis comes from ``initial`` (its x axis, transported the same way)
   or else from the world axis least aligned with ``z_0``.
2. **Low-pass filter on SO(3)**: ``q_k = slerp(q_{k-1}, q_raw_k, alpha)`` with
   ``alpha = dt / (dt + tau)``, ``tau = 1 / (2 pi f_c)``.  For a constant target
   the angle to it shrinks by ``(1 - alpha)`` per step, i.e. the discrete
   first-order lag of time constant ``tau``.  The filter starts at ``initial``
   when given, else at the first raw frame.
3. **Sign continuity**: each quaternion is chosen in the hemisphere of the
   previous one (``q_k . q_{k-1} >= 0``), so consumers that interpolate
   component-wise never take the long way round.

Quaternions are ``(x, y, z, w)`` (Foxglove / ROS / scipy order), unit norm.

:func:`orientation_setpoints` is the one-off function; :class:`OrientationFilter`
keeps the state between chunks for a streaming producer (same results as one
call on the concatenated input).  The loop is compiled with numba
(:func:`_setpoints_kernel`, cached on disk); :func:`_setpoints_reference` is the
readable numpy version it is tested against.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "OrientationFilter",
    "filter_alpha",
    "matrix_to_quaternion",
    "orientation_setpoints",
    "quaternion_angle",
    "quaternion_to_matrix",
]


# --------------------------------------------------------------------------------------
# small quaternion helpers (x, y, z, w)


def quaternion_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices from unit quaternions.

    Parameters
    ----------
    q : array, shape (4,) or (n, 4)
        Quaternions ``(x, y, z, w)``; normalised here.

    Returns
    -------
    R : array, shape (3, 3) or (n, 3, 3)
    """
    q = np.asarray(q, dtype=np.float64)
    single = q.ndim == 1
    q = np.atleast_2d(q)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    x, y, z, w = q.T
    R = np.empty((len(q), 3, 3))
    R[:, 0, 0] = 1 - 2 * (y * y + z * z)
    R[:, 0, 1] = 2 * (x * y - z * w)
    R[:, 0, 2] = 2 * (x * z + y * w)
    R[:, 1, 0] = 2 * (x * y + z * w)
    R[:, 1, 1] = 1 - 2 * (x * x + z * z)
    R[:, 1, 2] = 2 * (y * z - x * w)
    R[:, 2, 0] = 2 * (x * z - y * w)
    R[:, 2, 1] = 2 * (y * z + x * w)
    R[:, 2, 2] = 1 - 2 * (x * x + y * y)
    return R[0] if single else R


def matrix_to_quaternion(R: np.ndarray) -> np.ndarray:
    """Unit quaternions ``(x, y, z, w)`` from rotation matrices (Shepperd's method).

    Parameters
    ----------
    R : array, shape (3, 3) or (n, 3, 3)

    Returns
    -------
    q : array, shape (4,) or (n, 4), with ``w >= 0``
    """
    R = np.asarray(R, dtype=np.float64)
    single = R.ndim == 2
    R = R.reshape(-1, 3, 3)
    out = np.empty((len(R), 4))
    for i, m in enumerate(R):
        out[i] = _mat_to_quat(m)
    return out[0] if single else out


def quaternion_angle(q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """Rotation angle (rad) between unit quaternions, in ``[0, pi]``.

    Parameters
    ----------
    q1, q2 : array, shape (..., 4)

    Returns
    -------
    angle : array, shape (...)
    """
    q1 = np.asarray(q1, dtype=np.float64)
    q2 = np.asarray(q2, dtype=np.float64)
    sign = np.where(np.sum(q1 * q2, axis=-1) < 0, -1.0, 1.0)[..., None]
    q2 = q2 * sign
    # 4 atan2(|q1 - q2|, |q1 + q2|): accurate for small angles, unlike 2 arccos(q1.q2)
    return 4.0 * np.arctan2(np.linalg.norm(q1 - q2, axis=-1), np.linalg.norm(q1 + q2, axis=-1))


def filter_alpha(dt: float, cutoff_hz: float | None) -> float:
    """Smoothing factor of the discrete first-order low-pass filter.

    ``alpha = dt / (dt + 1 / (2 pi f_c))``; ``cutoff_hz=None`` (or ``inf``)
    means no filtering (``alpha = 1``).

    Parameters
    ----------
    dt : float
        Sample period (s), > 0.
    cutoff_hz : float or None
        Cut-off frequency (Hz), > 0.
    """
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
    if cutoff_hz is None or cutoff_hz == math.inf:
        return 1.0
    if not (cutoff_hz > 0):
        raise ValueError(
            f"cutoff_hz must be > 0 Hz (or None for no filter), got {cutoff_hz!r}"
        )
    tau = 1.0 / (2.0 * math.pi * cutoff_hz)
    return dt / (dt + tau)


# --------------------------------------------------------------------------------------
# numba kernel (and the scalar helpers it uses; plain Python when numba is absent)

try:  # pragma: no cover - exercised implicitly
    from numba import njit as _njit

    def _jit(f):
        return _njit(cache=True, nogil=True)(f)

except ImportError:  # pragma: no cover
    def _jit(f):
        return f


@_jit
def _mat_to_quat(m):
    q = np.empty(4)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0.0:
        s = math.sqrt(tr + 1.0) * 2.0
        q[3] = 0.25 * s
        q[0] = (m[2, 1] - m[1, 2]) / s
        q[1] = (m[0, 2] - m[2, 0]) / s
        q[2] = (m[1, 0] - m[0, 1]) / s
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2.0
        q[3] = (m[2, 1] - m[1, 2]) / s
        q[0] = 0.25 * s
        q[1] = (m[0, 1] + m[1, 0]) / s
        q[2] = (m[0, 2] + m[2, 0]) / s
    elif m[1, 1] > m[2, 2]:
        s = math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2.0
        q[3] = (m[0, 2] - m[2, 0]) / s
        q[0] = (m[0, 1] + m[1, 0]) / s
        q[1] = 0.25 * s
        q[2] = (m[1, 2] + m[2, 1]) / s
    else:
        s = math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2.0
        q[3] = (m[1, 0] - m[0, 1]) / s
        q[0] = (m[0, 2] + m[2, 0]) / s
        q[1] = (m[1, 2] + m[2, 1]) / s
        q[2] = 0.25 * s
    if q[3] < 0.0:
        q = -q
    nq = math.sqrt(q[0] ** 2 + q[1] ** 2 + q[2] ** 2 + q[3] ** 2)
    return q / nq


@_jit
def _transport_x(x, z_prev, z):
    """Carry x (unit, orthogonal to z_prev) by the minimal rotation z_prev -> z."""
    c = z_prev[0] * z[0] + z_prev[1] * z[1] + z_prev[2] * z[2]
    if c > -1.0 + 1e-9:
        # R = I + [v]x + [v]x^2 / (1 + c), v = z_prev x z
        v = np.cross(z_prev, z)
        vx = np.cross(v, x)
        x_new = x + vx + np.cross(v, vx) / (1.0 + c)
    else:
        # antipodal: half turn about x keeps x
        x_new = x.copy()
    # re-orthogonalise against z (rounding) and normalise
    x_new = x_new - (x_new[0] * z[0] + x_new[1] * z[1] + x_new[2] * z[2]) * z
    nx = math.sqrt(x_new[0] ** 2 + x_new[1] ** 2 + x_new[2] ** 2)
    return x_new / nx


@_jit
def _slerp(q0, q1, a):
    d = q0[0] * q1[0] + q0[1] * q1[1] + q0[2] * q1[2] + q0[3] * q1[3]
    if d < 0.0:
        q1 = -q1
        d = -d
    if d > 1.0 - 1e-12:
        q = q0 + a * (q1 - q0)
    else:
        th = math.acos(min(d, 1.0))
        s = math.sin(th)
        q = (math.sin((1.0 - a) * th) / s) * q0 + (math.sin(a * th) / s) * q1
    nq = math.sqrt(q[0] ** 2 + q[1] ** 2 + q[2] ** 2 + q[3] ** 2)
    return q / nq


@_jit
def _setpoints_kernel(z_axes, x0, z_prev0, q_state, alpha):
    n = z_axes.shape[0]
    out = np.empty((n, 4))
    x = x0.copy()
    z_prev = z_prev0.copy()
    q = q_state.copy()
    m = np.empty((3, 3))
    for k in range(n):
        z = z_axes[k]
        x = _transport_x(x, z_prev, z)
        y = np.cross(z, x)
        for r in range(3):
            m[r, 0] = x[r]
            m[r, 1] = y[r]
            m[r, 2] = z[r]
        q_raw = _mat_to_quat(m)
        q = _slerp(q, q_raw, alpha)
        out[k] = q
        z_prev = z
    return out, x, z_prev, q


def _setpoints_reference(z_axes, x0, z_prev0, q_state, alpha):
    """Readable numpy/scipy version of :func:`_setpoints_kernel` (for tests)."""
    from scipy.spatial.transform import Rotation, Slerp

    out = np.empty((len(z_axes), 4))
    x, z_prev, q = np.array(x0, float), np.array(z_prev0, float), np.array(q_state, float)
    for k, z in enumerate(z_axes):
        c = float(np.dot(z_prev, z))
        if c > -1.0 + 1e-9:
            axis = np.cross(z_prev, z)
            s = np.linalg.norm(axis)
            if s > 0:
                x = Rotation.from_rotvec(axis / s * math.atan2(s, c)).apply(x)
        x = x - np.dot(x, z) * z
        x /= np.linalg.norm(x)
        raw = Rotation.from_matrix(np.column_stack([x, np.cross(z, x), z]))
        if alpha >= 1.0:
            filt = raw
        else:
            filt = Slerp([0.0, 1.0], Rotation.concatenate([Rotation.from_quat(q), raw]))(alpha)
        qn = filt.as_quat()
        if np.dot(qn, q) < 0:
            qn = -qn
        q = qn
        out[k] = q
        z_prev = z
    return out, x, z_prev, q


# --------------------------------------------------------------------------------------
# public API


def _check_vectors(name: str, a, n: int | None = None) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"{name} must have shape (n, 3), got {a.shape}")
    if n is not None and len(a) != n:
        raise ValueError(f"{name} has {len(a)} rows but positions has {n}")
    bad = ~np.isfinite(a).all(axis=1)
    if bad.any():
        idx = np.flatnonzero(bad)[:5].tolist()
        raise ValueError(f"{name} has {int(bad.sum())} non-finite rows (first at {idx})")
    return a


def _seed_x(z: np.ndarray) -> np.ndarray:
    """A deterministic x axis orthogonal to z: the world axis least aligned with z."""
    e = np.eye(3)[int(np.argmin(np.abs(z)))]
    x = e - np.dot(e, z) * z
    return x / np.linalg.norm(x)


class OrientationFilter:
    """Stateful orientation set-point generator (minimal twist + SO(3) low-pass).

    Feed it chunks of normals in order with :meth:`update`; the result equals
    one :func:`orientation_setpoints` call on the whole sequence.

    Parameters
    ----------
    dt : float
        Sample period (s).
    cutoff_hz : float or None, default 5.0
        Cut-off of the first-order low-pass filter (Hz); None disables it.
    initial : array, shape (4,), optional
        Current tool orientation ``(x, y, z, w)``: the filter starts there and
        the first raw frame's x axis is the initial x axis carried onto the
        first tangent plane.  Default: start at the first raw frame.

    Attributes
    ----------
    alpha : float
        Filter factor ``dt / (dt + 1/(2 pi f_c))``.
    state_ : array, shape (4,) or None
        Last output quaternion (None before the first update).
    """

    def __init__(self, dt: float, cutoff_hz: float | None = 5.0, initial=None):
        self.dt = float(dt)
        self.cutoff_hz = cutoff_hz
        self.alpha = filter_alpha(self.dt, cutoff_hz)
        self.state_: np.ndarray | None = None
        self._x: np.ndarray | None = None
        self._z: np.ndarray | None = None
        if initial is not None:
            q = np.asarray(initial, dtype=np.float64).reshape(-1)
            if q.shape != (4,) or not np.isfinite(q).all() or np.linalg.norm(q) < 1e-9:
                raise ValueError(
                    f"initial must be a finite non-zero quaternion (x, y, z, w), got {initial!r}"
                )
            q = q / np.linalg.norm(q)
            R = quaternion_to_matrix(q)
            self.state_ = q
            self._x = R[:, 0].copy()
            self._z = R[:, 2].copy()

    def update(self, normals, *, reference: bool = False) -> np.ndarray:
        """Orientation set-points for the next samples.

        Parameters
        ----------
        normals : array, shape (n, 3)
            Outward surface normals at the set-point positions (need not be unit).
        reference : bool
            Use the slow numpy/scipy reference implementation (for tests).

        Returns
        -------
        quaternions : array, shape (n, 4)
            Unit quaternions ``(x, y, z, w)``, sign-continuous with the previous chunk.
        """
        normals = _check_vectors("normals", normals)
        if len(normals) == 0:
            return np.empty((0, 4))
        norms = np.linalg.norm(normals, axis=1)
        if (norms < 1e-12).any():
            i = int(np.flatnonzero(norms < 1e-12)[0])
            raise ValueError(f"normals has a zero-length row at index {i}")
        z_axes = np.ascontiguousarray(-normals / norms[:, None])
        if self._x is None:
            self._z = z_axes[0].copy()
            self._x = _seed_x(z_axes[0])
            R0 = np.column_stack([self._x, np.cross(self._z, self._x), self._z])
            self.state_ = matrix_to_quaternion(R0)
        fn = _setpoints_reference if reference else _setpoints_kernel
        out, x, z, q = fn(z_axes, self._x, self._z, self.state_, self.alpha)
        self._x, self._z, self.state_ = np.asarray(x), np.asarray(z), np.asarray(q)
        return np.asarray(out)


def orientation_setpoints(
    positions, normals, dt: float, cutoff_hz: float | None = 5.0, initial=None
) -> np.ndarray:
    """Orientation set-points along a surface path (paper §IV-B).

    Tool z axis = ``-normal`` (into the surface); rotation about it by minimal
    twist from the previous set-point; first-order low-pass filter on SO(3).
    See the module docstring for the exact construction.

    Parameters
    ----------
    positions : array, shape (n, 3)
        Set-point positions (m).  Not filtered and not used for the orientation
        (they are checked for shape and finiteness only); pass them through.
    normals : array, shape (n, 3)
        Outward surface normals at those positions (e.g. ``traj.normals``).
    dt : float
        Sample period (s).
    cutoff_hz : float or None, default 5.0
        Low-pass cut-off (Hz); time constant ``1/(2 pi cutoff_hz)``.  None: no filter.
    initial : array, shape (4,), optional
        Current tool orientation ``(x, y, z, w)`` where the filter starts.

    Returns
    -------
    quaternions : array, shape (n, 4)
        Unit quaternions ``(x, y, z, w)``, sign-continuous.

    Examples
    --------
    >>> q = orientation_setpoints(np.zeros((3, 3)), np.tile([0, 0, 1.0], (3, 1)), 0.001)
    >>> np.allclose(q, q[0])
    True
    """
    positions = _check_vectors("positions", positions)
    normals = _check_vectors("normals", normals, len(positions))
    return OrientationFilter(dt, cutoff_hz, initial).update(normals)
