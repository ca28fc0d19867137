"""Rotations as unit quaternions: the one module of quaternion mathematics in meshdmp.

Convention
----------
* Quaternions are ``(x, y, z, w)``, **scalar last**: the order of the wire format
  (:mod:`meshdmp.protocol.setpoints`), Foxglove, ROS and scipy's
  ``Rotation.from_quat`` / ``as_quat``.
* Hamilton product; rotations are active: ``quat_rotate(q, v) = R(q) v`` and
  ``R(quat_multiply(a, b)) = R(a) R(b)`` (first ``b``, then ``a``).
* A rotation vector is ``axis * angle`` (rad); :func:`quat_to_rotvec` returns the
  angle in ``[0, pi]`` (it takes ``q`` or ``-q``, whichever has ``w >= 0``).
* ``q`` and ``-q`` are the same rotation (the double cover).  Functions comparing two
  rotations (:func:`quat_angle`, :func:`quat_slerp`, :func:`angular_velocity`) take the
  short way whatever the signs; functions building a quaternion say which sign they
  return.

The forms of the same maths, one name each
------------------------------------------
* **Kernels** ``quat_<verb>`` (``quat_multiply``, ``quat_from_rotvec``, ``quat_to_matrix``,
  ...; and :func:`angular_velocity`, :func:`angular_speed`, :func:`matrix_to_rotvec`): one
  rotation each, 1-D float64 arrays in and out, compiled with numba (``cache=True,
  nogil=True``).  Compiled loops call them directly (the orientation set-points, the
  simulated robots' impedance laws); from Python one call costs about a microsecond,
  which is what the bridge's 1 kHz tick needs.
* **In place** ``<kernel>_into`` (``quat_slerp_into``, ``quat_to_matrix_into``, ...): the
  kernel writing into an array it is given, for compiled loops that allocate nothing per
  sample.
* **Array functions** ``<kernel>_many`` (``quat_multiply_many``, ...,
  :func:`angular_speed_many`): the kernel of the same name in a compiled loop over rows,
  for arrays of shape ``(..., 4)`` (leading axes broadcast; one quaternion is an array of
  no leading axes).  Plans, reports and tests use these.

Conversions are named from the quaternion's side: ``quat_from_rotvec`` / ``quat_to_rotvec``
(exponential and logarithm maps), ``quat_from_matrix`` / ``quat_to_matrix``.

The tests (``tests/unit/test_rotations.py``) check every function against
``scipy.spatial.transform.Rotation``.

One file (~600 lines) on purpose: it is *the* module of quaternion mathematics
(``tests/unit/test_layers.py``'s one-module rule), and its three forms are the same few
operations side by side, each array and in-place form a thin loop over its kernel.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = [
    "angular_speed",
    "angular_speed_many",
    "angular_velocity",
    "matrix_to_rotvec",
    "quat_angle",
    "quat_angle_many",
    "quat_conjugate",
    "quat_conjugate_many",
    "quat_from_matrix",
    "quat_from_matrix_into",
    "quat_from_matrix_many",
    "quat_from_rotvec",
    "quat_from_rotvec_many",
    "quat_multiply",
    "quat_multiply_many",
    "quat_normalize",
    "quat_normalize_into",
    "quat_relative_rotvec",
    "quat_relative_rotvec_many",
    "quat_rotate",
    "quat_rotate_many",
    "quat_slerp",
    "quat_slerp_into",
    "quat_slerp_many",
    "quat_to_matrix",
    "quat_to_matrix_into",
    "quat_to_matrix_many",
    "quat_to_rotvec",
    "quat_to_rotvec_many",
    "rpy_to_matrix",
]

_jit = njit(cache=True, nogil=True)


# --------------------------------------------------------------------------------------
# kernels: one rotation, compiled


@_jit
def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a b`` (rotation ``b`` first, then ``a``).

    Parameters
    ----------
    a, b : array, shape (4,)
        Quaternions ``(x, y, z, w)``.

    Returns
    -------
    array, shape (4,)
    """
    ax, ay, az, aw = a[0], a[1], a[2], a[3]
    bx, by, bz, bw = b[0], b[1], b[2], b[3]
    out = np.empty(4)
    out[0] = aw * bx + ax * bw + ay * bz - az * by
    out[1] = aw * by - ax * bz + ay * bw + az * bx
    out[2] = aw * bz + ax * by - ay * bx + az * bw
    out[3] = aw * bw - ax * bx - ay * by - az * bz
    return out


@_jit
def quat_conjugate(q: np.ndarray) -> np.ndarray:
    """Conjugate ``(-x, -y, -z, w)``: the inverse of a unit quaternion; shape (4,)."""
    out = np.empty(4)
    out[0], out[1], out[2], out[3] = -q[0], -q[1], -q[2], q[3]
    return out


@_jit
def quat_normalize(q: np.ndarray) -> np.ndarray:
    """``q / |q|``, shape (4,) (``q`` non-zero)."""
    return q / math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])


@_jit
def quat_normalize_into(q: np.ndarray) -> None:
    """:func:`quat_normalize` in place."""
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    for i in range(4):
        q[i] = q[i] / n


@_jit
def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``R(q) v`` for a unit quaternion ``q`` (4,) and a vector ``v`` (3,); shape (3,)."""
    x, y, z, w = q[0], q[1], q[2], q[3]
    # v + 2 w (u x v) + 2 u x (u x v), u = (x, y, z)
    cx = y * v[2] - z * v[1]
    cy = z * v[0] - x * v[2]
    cz = x * v[1] - y * v[0]
    out = np.empty(3)
    out[0] = v[0] + 2.0 * (w * cx + y * cz - z * cy)
    out[1] = v[1] + 2.0 * (w * cy + z * cx - x * cz)
    out[2] = v[2] + 2.0 * (w * cz + x * cy - y * cx)
    return out


@_jit
def quat_from_rotvec(r: np.ndarray) -> np.ndarray:
    """Exponential map: the unit quaternion of rotation vector ``r`` (3,), with ``w >= 0``
    for angles up to pi; shape (4,)."""
    th = math.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2])
    # sin(th / 2) / th, by its series where the quotient loses digits
    k = math.sin(0.5 * th) / th if th > 1e-6 else 0.5 - th * th / 48.0
    out = np.empty(4)
    out[0], out[1], out[2], out[3] = k * r[0], k * r[1], k * r[2], math.cos(0.5 * th)
    return out


@_jit
def quat_to_rotvec(q: np.ndarray) -> np.ndarray:
    """Logarithm map: rotation vector (3,) of a unit quaternion (4,), angle in ``[0, pi]``."""
    s = 1.0 if q[3] >= 0.0 else -1.0
    x, y, z, w = s * q[0], s * q[1], s * q[2], s * q[3]
    n = math.sqrt(x * x + y * y + z * z)
    # angle / n = 2 atan2(n, w) / n, which tends to 2 / w
    k = 2.0 * math.atan2(n, w) / n if n > 1e-12 else 2.0 / w
    out = np.empty(3)
    out[0], out[1], out[2] = k * x, k * y, k * z
    return out


@_jit
def quat_angle(q1: np.ndarray, q2: np.ndarray) -> float:
    """Rotation angle (rad) between unit quaternions (4,), in ``[0, pi]``, either sign.

    ``4 atan2(|q1 - q2|, |q1 + q2|)`` (``q2`` in ``q1``'s hemisphere): accurate for small
    angles, where ``2 acos(q1 . q2)`` loses half the digits.
    """
    d = q1[0] * q2[0] + q1[1] * q2[1] + q1[2] * q2[2] + q1[3] * q2[3]
    s = 1.0 if d >= 0.0 else -1.0
    a = b = 0.0
    for i in range(4):
        a += (q1[i] - s * q2[i]) ** 2
        b += (q1[i] + s * q2[i]) ** 2
    return 4.0 * math.atan2(math.sqrt(a), math.sqrt(b))


@_jit
def quat_slerp_into(q0: np.ndarray, q1: np.ndarray, a: float, out: np.ndarray) -> None:
    """:func:`quat_slerp` written into ``out`` (4,), which may be ``q0`` or ``q1``: the
    allocation-free form compiled loops call."""
    b0, b1, b2, b3 = q1[0], q1[1], q1[2], q1[3]
    a0, a1, a2, a3 = q0[0], q0[1], q0[2], q0[3]
    d = a0 * b0 + a1 * b1 + a2 * b2 + a3 * b3
    if d < 0.0:
        b0, b1, b2, b3 = -b0, -b1, -b2, -b3
        d = -d
    if d > 1.0 - 1e-12:
        out[0] = a0 + a * (b0 - a0)
        out[1] = a1 + a * (b1 - a1)
        out[2] = a2 + a * (b2 - a2)
        out[3] = a3 + a * (b3 - a3)
    else:
        th = math.acos(min(d, 1.0))
        s = math.sin(th)
        c0 = math.sin((1.0 - a) * th) / s
        c1 = math.sin(a * th) / s
        out[0] = c0 * a0 + c1 * b0
        out[1] = c0 * a1 + c1 * b1
        out[2] = c0 * a2 + c1 * b2
        out[3] = c0 * a3 + c1 * b3
    quat_normalize_into(out)


@_jit
def quat_slerp(q0: np.ndarray, q1: np.ndarray, a: float) -> np.ndarray:
    """Spherical linear interpolation on the shorter arc, normalised; shape (4,).

    ``a = 0`` gives ``q0``, ``a = 1`` gives ``q1`` or ``-q1`` (whichever is in ``q0``'s
    hemisphere); nearly equal rotations are interpolated linearly.
    """
    out = np.empty(4)
    quat_slerp_into(q0, q1, a, out)
    return out


@_jit
def quat_to_matrix_into(q: np.ndarray, R: np.ndarray) -> None:
    """:func:`quat_to_matrix` written into ``R`` (3, 3): the allocation-free form."""
    s = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    x, y, z, w = q[0] / s, q[1] / s, q[2] / s, q[3] / s
    R[0, 0] = 1 - 2 * (y * y + z * z)
    R[0, 1] = 2 * (x * y - z * w)
    R[0, 2] = 2 * (x * z + y * w)
    R[1, 0] = 2 * (x * y + z * w)
    R[1, 1] = 1 - 2 * (x * x + z * z)
    R[1, 2] = 2 * (y * z - x * w)
    R[2, 0] = 2 * (x * z - y * w)
    R[2, 1] = 2 * (y * z + x * w)
    R[2, 2] = 1 - 2 * (x * x + y * y)


@_jit
def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) of a quaternion (4,), normalised here."""
    R = np.empty((3, 3))
    quat_to_matrix_into(q, R)
    return R


@_jit
def quat_from_matrix_into(m: np.ndarray, q: np.ndarray) -> None:
    """:func:`quat_from_matrix` written into ``q`` (4,): the allocation-free form."""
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
        for i in range(4):
            q[i] = -q[i]
    quat_normalize_into(q)


@_jit
def quat_from_matrix(m: np.ndarray) -> np.ndarray:
    """Unit quaternion (4,) with ``w >= 0`` of a rotation matrix (3, 3) (Shepperd's method)."""
    q = np.empty(4)
    quat_from_matrix_into(m, q)
    return q


@_jit
def matrix_to_rotvec(R: np.ndarray) -> np.ndarray:
    """Rotation vector (3,) of a rotation matrix (3, 3), angle in ``[0, pi]``."""
    return quat_to_rotvec(quat_from_matrix(R))


@_jit
def quat_relative_rotvec(q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """Rotation vector (rad, world frame, shape (3,)) of ``q2 q1^-1``: the turn from ``q1`` to
    ``q2``, angle in ``[0, pi]`` (either quaternion sign)."""
    return quat_to_rotvec(quat_multiply(q2, quat_conjugate(q1)))


@_jit
def angular_velocity(q0: np.ndarray, q1: np.ndarray, dt: float) -> np.ndarray:
    """World-frame angular velocity (rad/s, shape (3,)) turning ``q0`` into ``q1`` in ``dt``
    seconds at a constant rate, on the shorter arc: ``log(q1 q0^-1) / dt``."""
    return quat_relative_rotvec(q0, q1) / dt


@_jit
def angular_speed(q0: np.ndarray, q1: np.ndarray, dt: float) -> float:
    """Angular speed (rad/s) by finite differences: the rotation angle from ``q0`` to ``q1``
    (:func:`quat_angle`, either sign) over ``dt`` seconds.  The one definition: the bridge
    checks each set-point with it, :func:`meshdmp.limits.motion_peaks` and the operator page
    measure a plan with :func:`angular_speed_many`."""
    return quat_angle(q0, q1) / dt


# --------------------------------------------------------------------------------------
# array functions: the kernels over rows


@_jit
def _multiply_rows(A, B):
    out = np.empty((A.shape[0], 4))
    for i in range(A.shape[0]):
        out[i] = quat_multiply(A[i], B[i])
    return out


@_jit
def _conjugate_rows(Q):
    out = np.empty((Q.shape[0], 4))
    for i in range(Q.shape[0]):
        out[i] = quat_conjugate(Q[i])
    return out


@_jit
def _rotate_rows(Q, V):
    out = np.empty((Q.shape[0], 3))
    for i in range(Q.shape[0]):
        out[i] = quat_rotate(Q[i], V[i])
    return out


@_jit
def _slerp_rows(Q0, Q1, A):
    out = np.empty((Q0.shape[0], 4))
    for i in range(Q0.shape[0]):
        out[i] = quat_slerp(Q0[i], Q1[i], A[i, 0])
    return out


@_jit
def _from_rotvec_rows(R):
    out = np.empty((R.shape[0], 4))
    for i in range(R.shape[0]):
        out[i] = quat_from_rotvec(R[i])
    return out


@_jit
def _to_rotvec_rows(Q):
    out = np.empty((Q.shape[0], 3))
    for i in range(Q.shape[0]):
        out[i] = quat_to_rotvec(Q[i])
    return out


@_jit
def _angle_rows(Q1, Q2):
    out = np.empty(Q1.shape[0])
    for i in range(Q1.shape[0]):
        out[i] = quat_angle(Q1[i], Q2[i])
    return out


@_jit
def _relative_rows(Q1, Q2):
    out = np.empty((Q1.shape[0], 3))
    for i in range(Q1.shape[0]):
        out[i] = quat_relative_rotvec(Q1[i], Q2[i])
    return out


@_jit
def _angular_speed_rows(Q0, Q1, DT):
    out = np.empty(Q0.shape[0])
    for i in range(Q0.shape[0]):
        out[i] = angular_speed(Q0[i], Q1[i], DT[i, 0])
    return out


@_jit
def _to_matrix_rows(Q):
    out = np.empty((Q.shape[0], 3, 3))
    for i in range(Q.shape[0]):
        out[i] = quat_to_matrix(Q[i])
    return out


@_jit
def _from_matrix_rows(M):
    out = np.empty((M.shape[0], 4))
    for i in range(M.shape[0]):
        out[i] = quat_from_matrix(M[i])
    return out


def _rows(*args: tuple[object, tuple[int, ...]]) -> tuple[tuple[int, ...], list[np.ndarray]]:
    """Broadcast ``(array, trailing shape)`` pairs over their leading axes.

    Returns the common leading shape and each array as contiguous, writable float64 rows
    ``(n, *trailing)``: writable always (a read-only input, e.g. decoded from the wire, or a
    broadcast view is copied), so each row kernel has one type and is compiled once, not
    once more, mid-loop, the first time an input happens to be read-only.
    """
    arrays = []
    for a, trailing in args:
        x = np.asarray(a, dtype=np.float64)
        k = len(trailing)
        if x.ndim < k or x.shape[x.ndim - k:] != trailing:
            raise ValueError(f"expected an array of shape (..., {', '.join(map(str, trailing))})"
                             f", got shape {x.shape}")
        arrays.append(x)
    lead = np.broadcast_shapes(*(x.shape[:x.ndim - len(t)] for x, (_, t) in zip(arrays, args)))
    rows = []
    for x, (_, t) in zip(arrays, args):
        r = np.ascontiguousarray(x if x.shape == lead + t else np.broadcast_to(x, lead + t))
        rows.append((r if r.flags.writeable else r.copy()).reshape((-1,) + t))
    return lead, rows


def quat_multiply_many(a, b) -> np.ndarray:
    """Hamilton products ``a b`` (see :func:`quat_multiply`).

    Parameters
    ----------
    a, b : array, shape (..., 4)
        Quaternions ``(x, y, z, w)``; leading axes broadcast.

    Returns
    -------
    array, shape (..., 4)
    """
    lead, (A, B) = _rows((a, (4,)), (b, (4,)))
    return _multiply_rows(A, B).reshape(lead + (4,))


def quat_conjugate_many(q) -> np.ndarray:
    """Conjugates ``(-x, -y, -z, w)`` of quaternions, shape (..., 4)."""
    lead, (Q,) = _rows((q, (4,)))
    return _conjugate_rows(Q).reshape(lead + (4,))


def quat_rotate_many(q, v) -> np.ndarray:
    """Vectors rotated by unit quaternions, ``R(q) v``.

    Parameters
    ----------
    q : array, shape (..., 4)
    v : array, shape (..., 3)

    Returns
    -------
    array, shape (..., 3)
    """
    lead, (Q, V) = _rows((q, (4,)), (v, (3,)))
    return _rotate_rows(Q, V).reshape(lead + (3,))


def quat_slerp_many(q0, q1, a) -> np.ndarray:
    """Spherical linear interpolation on the shorter arc (see :func:`quat_slerp`).

    Parameters
    ----------
    q0, q1 : array, shape (..., 4)
        Unit quaternions.
    a : float or array, shape (...)
        Fraction from ``q0`` (0) to ``q1`` (1).

    Returns
    -------
    array, shape (..., 4)
        Unit quaternions in ``q0``'s hemisphere.
    """
    lead, (Q0, Q1, A) = _rows((q0, (4,)), (q1, (4,)), (np.asarray(a, dtype=np.float64)[..., None],
                                                       (1,)))
    return _slerp_rows(Q0, Q1, A).reshape(lead + (4,))


def quat_from_rotvec_many(r) -> np.ndarray:
    """Exponential map: unit quaternions of rotation vectors (see :func:`quat_from_rotvec`).

    Parameters
    ----------
    r : array, shape (..., 3)
        ``axis * angle`` (rad).

    Returns
    -------
    array, shape (..., 4)
    """
    lead, (R,) = _rows((r, (3,)))
    return _from_rotvec_rows(R).reshape(lead + (4,))


def quat_to_rotvec_many(q) -> np.ndarray:
    """Logarithm map: rotation vectors (angle in ``[0, pi]``) of unit quaternions.

    Parameters
    ----------
    q : array, shape (..., 4)

    Returns
    -------
    array, shape (..., 3)
    """
    lead, (Q,) = _rows((q, (4,)))
    return _to_rotvec_rows(Q).reshape(lead + (3,))


def quat_angle_many(q1, q2) -> np.ndarray:
    """Rotation angle (rad) between unit quaternions, in ``[0, pi]`` (either sign).

    Parameters
    ----------
    q1, q2 : array, shape (..., 4)

    Returns
    -------
    angle : array, shape (...)
    """
    lead, (A, B) = _rows((q1, (4,)), (q2, (4,)))
    return _angle_rows(A, B).reshape(lead)


def quat_relative_rotvec_many(q1, q2) -> np.ndarray:
    """Rotation vector (rad, world frame) of ``q2 q1^-1``: the turn from q1 to q2.

    Its norm is :func:`quat_angle_many` (``[0, pi]``, either quaternion sign).

    Parameters
    ----------
    q1, q2 : array, shape (..., 4)
        Unit quaternions ``(x, y, z, w)``.

    Returns
    -------
    rotvec : array, shape (..., 3)
    """
    lead, (A, B) = _rows((q1, (4,)), (q2, (4,)))
    return _relative_rows(A, B).reshape(lead + (3,))


def angular_speed_many(q0, q1, dt) -> np.ndarray:
    """Angular speeds (rad/s) by finite differences (see :func:`angular_speed`): the rotation
    angles from ``q0`` to ``q1`` over ``dt``.  Of a timed sequence ``Q`` (n, 4) at times ``t``:
    ``angular_speed_many(Q[:-1], Q[1:], np.diff(t))``, shape (n - 1,).

    Parameters
    ----------
    q0, q1 : array, shape (..., 4)
        Unit quaternions (either sign).
    dt : float or array, shape (...)
        Seconds from ``q0`` to ``q1``.

    Returns
    -------
    array, shape (...)
    """
    lead, (Q0, Q1, DT) = _rows((q0, (4,)), (q1, (4,)), (np.asarray(dt, dtype=np.float64)[..., None],
                                                        (1,)))
    return _angular_speed_rows(Q0, Q1, DT).reshape(lead)


def quat_to_matrix_many(q) -> np.ndarray:
    """Rotation matrices of quaternions (normalised here).

    Parameters
    ----------
    q : array, shape (..., 4)
        Quaternions ``(x, y, z, w)``.

    Returns
    -------
    R : array, shape (..., 3, 3)
    """
    lead, (Q,) = _rows((q, (4,)))
    return _to_matrix_rows(Q).reshape(lead + (3, 3))


def quat_from_matrix_many(R) -> np.ndarray:
    """Unit quaternions ``(x, y, z, w)`` with ``w >= 0`` of rotation matrices (Shepperd).

    Parameters
    ----------
    R : array, shape (..., 3, 3)

    Returns
    -------
    q : array, shape (..., 4)
    """
    lead, (M,) = _rows((R, (3, 3)))
    return _from_matrix_rows(M).reshape(lead + (4,))


def rpy_to_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Rotation matrix (3, 3) of roll, pitch, yaw (rad) about the fixed x, y, z axes:
    ``Rz(yaw) Ry(pitch) Rx(roll)`` (URDF's ``rpy`` and the robot cell's part poses)."""
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch),
                              math.cos(yaw), math.sin(yaw))
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])
