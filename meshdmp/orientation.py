"""Orientation set-points for an impedance-controlled tool on a surface (paper §IV-B).

The paper's controller set-point is a frame centred at the MeshDMP position with
its z axis pointing *into* the object; the rotation about that axis is the one
that minimises end-effector motion, and the orientation is smoothed by a
first-order low-pass filter because the face normals jump at triangle edges.
Positions are used unfiltered (they come from a second-order system and are
smooth already).

The construction here, per sample ``k`` with outward unit normal ``n_k`` (the
server passes the *smooth* normal field :meth:`meshdmp.Mesh.smooth_normals`:
angle-weighted vertex normals interpolated barycentrically on the face, continuous
across edges, instead of the face normals that jump at every edge):

1. **Target frame** ``R_k = [x_k, z_k x x_k, z_k]`` with ``z_k = -n_k``.  The x axis
   is the reference frame's x axis carried by the *minimal rotation* that takes the
   reference tool axis ``z_ref`` onto ``z_k`` (Rodrigues about ``z_ref x z_k``): the
   target is the smallest rotation of one reference tool pose that reaches the
   normal.  It is a function of ``z_k`` alone, so the tool pose is **periodic
   whenever the normals are** (no net twist per cycle; the paper's step-to-step
   minimal twist instead accumulates the holonomy of the loop, e.g. 3.3 deg per
   figure-8 cycle on the ``panel``).  Step to step it twists about the tool axis by
   ``(1 - cos theta) dphi`` (``theta`` the tilt from ``z_ref``, ``phi`` its azimuth),
   so its angular speed is at most ``1 / cos(theta / 2)`` times that of the tool axis
   itself (1.10 at 50 deg of tilt).  ``z_ref`` is the mean tool axis of the sequence
   (or of the first chunk, or ``reference`` / ``initial`` when given), the x axis the
   world axis least aligned with it, projected; it is singular only at
   ``z_k = -z_ref`` (a tool turned upside down), where the half turn about ``x_ref``
   is used.
2. **Turn limiter** (creases): the tool turns by at most ``max_curvature`` rad per
   metre travelled (``|p_k - p_{k-1}|``) towards the target: where the normal field
   turns faster than that along the path (a crease, a needle, a noisy scan) the turn
   is spread over the following travel and the samples are reported as limited,
   with the lag (angle behind the target).  It is a geometric limit, so a slower
   motion turns proportionally slower; smooth surfaces with curvature below it never
   engage it.  ``None``: no limiter.
3. **Low-pass filter on SO(3)**: ``q_k = slerp(q_{k-1}, q_lim_k, alpha)`` with
   ``alpha = dt / (dt + tau)``, ``tau = 1 / (2 pi f_c)``.  For a constant target
   the angle to it shrinks by ``(1 - alpha)`` per step, i.e. the discrete
   first-order lag of time constant ``tau``.  The filter starts at ``initial``
   when given, else at the first target frame.
4. **Sign continuity**: each quaternion is chosen in the hemisphere of the
   previous one (``q_k . q_{k-1} >= 0``), so consumers that interpolate
   component-wise never take the long way round.

Quaternions are ``(x, y, z, w)`` (Foxglove / ROS / scipy order), unit norm; their maths is
:mod:`meshdmp.rotations`.

:func:`orientation_setpoints` is the one-off function, :func:`tool_orientation` the
same with what it did (:class:`ToolOrientation`: limiter lag, axis error, tilt, a
JSON summary); :class:`OrientationFilter` keeps the state between chunks for a
streaming producer (same results as one call on the concatenated input, given the
same reference frame).  The loop is compiled with numba
(:func:`_setpoints_kernel`, cached on disk); :func:`_setpoints_reference` is the
readable numpy version it is tested against.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from .rotations import quat_angle, quat_from_matrix, quat_from_matrix_into, quat_slerp_into, \
    quat_to_matrix, quat_to_matrix_into

__all__ = [
    "OrientationFilter",
    "ToolOrientation",
    "filter_alpha",
    "orientation_setpoints",
    "tool_orientation",
]

_jit = njit(cache=True, nogil=True)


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
# numba kernel


@_jit
def _target_orientation_into(x_ref, z_ref, z, m, q):
    """Target frame for tool axis ``z`` (3,): the reference frame (``x_ref``, ``z_ref``)
    turned minimally onto ``z``, written into ``q`` (4,) (``m`` (3, 3) scratch).

    ``x_ref`` is carried by the minimal rotation ``z_ref -> z`` (Rodrigues,
    ``R = I + [v]x + [v]x^2 / (1 + c)``, ``v = z_ref x z``; at the antipode the half turn
    about ``x_ref`` keeps it), re-orthogonalised against ``z`` and normalised. Scalar
    arithmetic: a step allocates nothing."""
    z0, z1, z2 = z[0], z[1], z[2]
    r0, r1, r2 = z_ref[0], z_ref[1], z_ref[2]
    x0, x1, x2 = x_ref[0], x_ref[1], x_ref[2]
    c = r0 * z0 + r1 * z1 + r2 * z2
    if c > -1.0 + 1e-9:
        v0, v1, v2 = r1 * z2 - r2 * z1, r2 * z0 - r0 * z2, r0 * z1 - r1 * z0
        w0, w1, w2 = v1 * x2 - v2 * x1, v2 * x0 - v0 * x2, v0 * x1 - v1 * x0
        u0, u1, u2 = v1 * w2 - v2 * w1, v2 * w0 - v0 * w2, v0 * w1 - v1 * w0
        cc = 1.0 + c
        x0, x1, x2 = x0 + w0 + u0 / cc, x1 + w1 + u1 / cc, x2 + w2 + u2 / cc
    d = x0 * z0 + x1 * z1 + x2 * z2
    x0, x1, x2 = x0 - d * z0, x1 - d * z1, x2 - d * z2
    nx = math.sqrt(x0 ** 2 + x1 ** 2 + x2 ** 2)
    x0, x1, x2 = x0 / nx, x1 / nx, x2 / nx
    m[0, 0], m[1, 0], m[2, 0] = x0, x1, x2
    m[0, 1], m[1, 1], m[2, 1] = z1 * x2 - z2 * x1, z2 * x0 - z0 * x2, z0 * x1 - z1 * x0
    m[0, 2], m[1, 2], m[2, 2] = z0, z1, z2
    quat_from_matrix_into(m, q)


@_jit
def _target_orientation(x_ref, z_ref, z, m):
    """:func:`_target_orientation_into`, returning a new (4,) array."""
    q = np.empty(4)
    _target_orientation_into(x_ref, z_ref, z, m, q)
    return q


@_jit
def _setpoints_kernel(z_axes, steps, x_ref, z_ref, q_lim0, q_state, alpha, max_curvature):
    n = z_axes.shape[0]
    out = np.empty((n, 4))
    lag = np.zeros(n)
    limited = np.zeros(n, dtype=np.bool_)
    q_lim = q_lim0.copy()
    q = q_state.copy()
    q_raw = np.empty(4)
    m = np.empty((3, 3))
    for k in range(n):
        _target_orientation_into(x_ref, z_ref, z_axes[k], m, q_raw)
        if max_curvature > 0.0:
            ang = quat_angle(q_lim, q_raw)
            allow = max_curvature * steps[k]
            if ang > allow + 1e-12:
                quat_slerp_into(q_lim, q_raw, allow / ang, q_lim)
                limited[k] = True
                lag[k] = ang - allow
            else:
                quat_slerp_into(q_lim, q_raw, 1.0, q_lim)
        else:
            q_lim[:] = q_raw
        quat_slerp_into(q, q_lim, alpha, q)
        for c in range(4):
            out[k, c] = q[c]
    return out, lag, limited, q_lim, q


@_jit
def _unit_axes(normals):
    """Tool axes ``-normals / |normals|`` (n, 3) and the first row of zero length (-1: none;
    the axes are then not filled)."""
    n = normals.shape[0]
    out = np.empty((n, 3))
    for k in range(n):
        a, b, c = normals[k, 0], normals[k, 1], normals[k, 2]
        s = math.sqrt(a * a + b * b + c * c)
        if s < 1e-12:
            return out, k
        out[k, 0], out[k, 1], out[k, 2] = -a / s, -b / s, -c / s
    return out, -1


@_jit
def _travel(positions, prev):
    """``|p_k - p_{k-1}|`` (n,), ``p_{-1}`` = ``prev`` (3,)."""
    n = positions.shape[0]
    out = np.empty(n)
    p0, p1, p2 = prev[0], prev[1], prev[2]
    for k in range(n):
        d0, d1, d2 = positions[k, 0] - p0, positions[k, 1] - p1, positions[k, 2] - p2
        out[k] = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        p0, p1, p2 = positions[k, 0], positions[k, 1], positions[k, 2]
    return out


@_jit
def _axis_angle_terms(q, z_target, z_ref):
    """The sine and cosine terms (``|a x b|``, ``a . b``) of the angle between each
    set-point's tool axis (the z column of ``R(q_k)``) and ``z_target[k]`` (the axis error),
    and between ``z_target[k]`` and ``z_ref`` (the tilt): (4, n); ``arctan2`` gives the angles."""
    n = q.shape[0]
    out = np.empty((4, n))
    R = np.empty((3, 3))
    r0, r1, r2 = z_ref[0], z_ref[1], z_ref[2]
    for k in range(n):
        quat_to_matrix_into(q[k], R)
        a0, a1, a2 = R[0, 2], R[1, 2], R[2, 2]
        b0, b1, b2 = z_target[k, 0], z_target[k, 1], z_target[k, 2]
        c0, c1, c2 = a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0
        out[0, k] = math.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
        out[1, k] = a0 * b0 + a1 * b1 + a2 * b2
        c0, c1, c2 = b1 * r2 - b2 * r1, b2 * r0 - b0 * r2, b0 * r1 - b1 * r0
        out[2, k] = math.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
        out[3, k] = b0 * r0 + b1 * r1 + b2 * r2
    return out


def _setpoints_reference(z_axes, steps, x_ref, z_ref, q_lim0, q_state, alpha, max_curvature):
    """Readable numpy/scipy version of :func:`_setpoints_kernel` (for tests)."""
    from scipy.spatial.transform import Rotation, Slerp

    def interpolate(q0, q1, a):
        if a >= 1.0:
            r = Rotation.from_quat(q1)
        else:
            r = Slerp([0.0, 1.0], Rotation.concatenate([Rotation.from_quat(q0),
                                                        Rotation.from_quat(q1)]))(a)
        qn = r.as_quat()
        return -qn if np.dot(qn, q0) < 0 else qn

    n = len(z_axes)
    out, lag, limited = np.empty((n, 4)), np.zeros(n), np.zeros(n, dtype=bool)
    q_lim, q = np.array(q_lim0, float), np.array(q_state, float)
    for k, z in enumerate(z_axes):
        c = float(np.dot(z_ref, z))
        x = np.array(x_ref, float)
        if c > -1.0 + 1e-9:
            axis = np.cross(z_ref, z)
            s = np.linalg.norm(axis)
            if s > 0:
                x = Rotation.from_rotvec(axis / s * math.atan2(s, c)).apply(x)
        x = x - np.dot(x, z) * z
        x /= np.linalg.norm(x)
        raw = Rotation.from_matrix(np.column_stack([x, np.cross(z, x), z])).as_quat()
        if max_curvature > 0:
            ang = (Rotation.from_quat(q_lim).inv() * Rotation.from_quat(raw)).magnitude()
            allow = max_curvature * steps[k]
            if ang > allow + 1e-12:
                q_lim = interpolate(q_lim, raw, allow / ang)
                limited[k], lag[k] = True, ang - allow
            else:
                q_lim = raw
        else:
            q_lim = raw
        q = interpolate(q, q_lim, alpha)
        out[k] = q
    return out, lag, limited, q_lim, q


# --------------------------------------------------------------------------------------
# public API


def _check_vectors(name: str, a, n: int | None = None) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"{name} must have shape (n, 3), got {a.shape}")
    if n is not None and len(a) != n:
        raise ValueError(f"{name} has {len(a)} rows but positions has {n}")
    if np.isfinite(a).all():
        return a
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


def _check_orientation(q, name: str) -> np.ndarray:
    a = np.asarray(q, dtype=np.float64).reshape(-1)
    if a.shape != (4,) or not np.isfinite(a).all() or np.linalg.norm(a) < 1e-9:
        raise ValueError(f"{name} must be a finite non-zero quaternion (x, y, z, w), got {q!r}")
    return a / np.linalg.norm(a)


def _default_reference(z_axes: np.ndarray) -> np.ndarray:
    """Reference frame: the mean tool axis (the first one where the axes cancel out) with
    the world axis least aligned with it, projected, as x; quaternion (4,)."""
    m = z_axes.mean(axis=0)
    nm = np.linalg.norm(m)
    z_ref = m / nm if nm > 0.1 else z_axes[0].copy()
    x_ref = _seed_x(z_ref)
    (x0, x1, x2), (z0, z1, z2) = x_ref.tolist(), z_ref.tolist()
    y_ref = [z1 * x2 - z2 * x1, z2 * x0 - z0 * x2, z0 * x1 - z1 * x0]  # z_ref x x_ref
    return quat_from_matrix(np.array([x_ref, y_ref, z_ref]).T.copy())


def _unit_normals(normals: np.ndarray) -> np.ndarray:
    """The tool axes ``-normals / |normals|``; a zero-length normal is an error."""
    z_axes, bad = _unit_axes(normals)
    if bad >= 0:
        raise ValueError(f"normals has a zero-length row at index {bad}")
    return z_axes


class OrientationFilter:
    """Stateful orientation set-point generator (reference frame turned minimally onto
    the normal, crease turn limiter, SO(3) low-pass); see the module docstring.

    Feed it chunks of normals (and positions, for the limiter) in order with
    :meth:`update`; the result equals one :func:`orientation_setpoints` call on the
    whole sequence when the reference frame is the same (give ``reference``, or
    ``initial``; otherwise the first chunk's mean tool axis is taken).

    Parameters
    ----------
    dt : float
        Sample period (s).
    cutoff_hz : float or None, default 5.0
        Cut-off of the first-order low-pass filter (Hz); None disables it.
    initial : array, shape (4,), optional
        Current tool orientation ``(x, y, z, w)``: the filter (and the limiter) start
        there, and it is the reference frame unless ``reference`` is given.
        Default: start at the first target frame.
    reference : array, shape (4,), optional
        Reference tool frame ``(x, y, z, w)`` whose minimal rotation onto each normal is
        the target (its z axis is the reference tool axis).
    max_curvature : float or None, default None
        Turn limiter: at most this many radians of tool turn per metre travelled
        (needs ``positions`` in :meth:`update`); None: no limiter.

    Attributes
    ----------
    alpha : float
        Filter factor ``dt / (dt + 1/(2 pi f_c))``.
    state_ : array, shape (4,) or None
        Last output quaternion (None before the first update).
    reference_ : array, shape (4,) or None
        The reference frame in use.
    lag_ : array, shape (n,)
        Of the last update: the limiter's angle behind the target (rad; 0 where free).
    limited_ : array, shape (n,) of bool
        Of the last update: samples where the limiter held the turn back.
    """

    def __init__(self, dt: float, cutoff_hz: float | None = 5.0, initial=None,
                 reference=None, max_curvature: float | None = None):
        self.dt = float(dt)
        self.cutoff_hz = cutoff_hz
        self.alpha = filter_alpha(self.dt, cutoff_hz)
        if max_curvature is not None and not (np.isfinite(max_curvature) and max_curvature > 0):
            raise ValueError(f"max_curvature must be > 0 rad/m (or None for no limiter), "
                             f"got {max_curvature!r}")
        self.max_curvature = None if max_curvature is None else float(max_curvature)
        self.state_: np.ndarray | None = None
        self.reference_: np.ndarray | None = None
        self.lag_ = np.zeros(0)
        self.limited_ = np.zeros(0, dtype=bool)
        self._lim: np.ndarray | None = None
        self._p: np.ndarray | None = None
        self._axes_of: np.ndarray | None = None
        self._ref_axes = (np.zeros(3), np.zeros(3))
        if initial is not None:
            self.state_ = _check_orientation(initial, "initial")
            self._lim = self.state_.copy()
            self.reference_ = self.state_.copy()
        if reference is not None:
            self.reference_ = _check_orientation(reference, "reference")

    def update(self, normals, positions=None, *, reference: bool = False) -> np.ndarray:
        """Orientation set-points for the next samples.

        Parameters
        ----------
        normals : array, shape (n, 3)
            Outward surface normals at the set-point positions (need not be unit).
        positions : array, shape (n, 3), optional
            The set-point positions (m): the limiter turns per metre travelled.
            Required when ``max_curvature`` is set.
        reference : bool
            Use the slow numpy/scipy reference implementation (for tests).

        Returns
        -------
        quaternions : array, shape (n, 4)
            Unit quaternions ``(x, y, z, w)``, sign-continuous with the previous chunk.
        """
        normals = _check_vectors("normals", normals)
        if self.max_curvature is not None:
            if positions is None:
                raise ValueError("positions are needed for the turn limiter (max_curvature)")
        if positions is not None:
            positions = _check_vectors("positions", positions, len(normals))
        return self._update(_unit_normals(normals), positions, reference)

    def _axes(self) -> tuple[np.ndarray, np.ndarray]:
        """The reference frame's x and z axes (3,) each (once it is set)."""
        assert self.reference_ is not None
        if self._axes_of is not self.reference_:
            R = quat_to_matrix(self.reference_)
            self._ref_axes = (np.ascontiguousarray(R[:, 0]), np.ascontiguousarray(R[:, 2]))
            self._axes_of = self.reference_
        return self._ref_axes

    def _update(self, z_axes: np.ndarray, positions: np.ndarray | None,
                reference: bool = False) -> np.ndarray:
        """:meth:`update` given checked tool axes (unit, ``-normals``) and positions."""
        n = len(z_axes)
        if n == 0:
            self.lag_, self.limited_ = np.zeros(0), np.zeros(0, dtype=bool)
            return np.empty((0, 4))
        if self.reference_ is None:
            self.reference_ = _default_reference(z_axes)
        x_ref, z_ref = self._axes()
        if self.state_ is None:
            m = np.empty((3, 3))
            self.state_ = np.asarray(_target_orientation(x_ref, z_ref, z_axes[0], m))
            self._lim = self.state_.copy()
        steps = np.zeros(n)
        if positions is not None:
            prev = positions[0] if self._p is None else self._p
            steps = _travel(positions, prev)
            self._p = positions[-1].copy()
        fn = _setpoints_reference if reference else _setpoints_kernel
        out, lag, limited, q_lim, q = fn(z_axes, steps, x_ref, z_ref, self._lim, self.state_,
                                         self.alpha, self.max_curvature or 0.0)
        self._lim, self.state_ = np.asarray(q_lim), np.asarray(q)
        self.lag_, self.limited_ = np.asarray(lag), np.asarray(limited, dtype=bool)
        return np.asarray(out)


@dataclass(frozen=True)
class ToolOrientation:
    """Orientation set-points with what the construction did (see :func:`tool_orientation`).

    Attributes
    ----------
    quaternions : array, shape (n, 4)
        Unit quaternions ``(x, y, z, w)``, sign-continuous.
    reference : array, shape (4,)
        The reference tool frame.
    lag : array, shape (n,)
        Turn limiter's angle behind the target (rad).
    limited : array, shape (n,) of bool
        Samples where the limiter held the turn back.
    axis_error : array, shape (n,)
        Angle between the set-point's tool axis and ``-normal`` (rad): filter lag plus
        limiter lag.
    tilt : array, shape (n,)
        Angle between ``-normal`` and the reference tool axis (rad).
    max_curvature : float or None
        The limiter's rad per metre (None: no limiter).
    """

    quaternions: np.ndarray
    reference: np.ndarray
    lag: np.ndarray
    limited: np.ndarray
    axis_error: np.ndarray
    tilt: np.ndarray
    max_curvature: float | None

    def summary(self, t) -> dict:
        """JSON-able report: reference frame, largest tilt and axis error, and where the
        turn limiter acted (samples, seconds, first and worst sample with their times)."""
        t = np.asarray(t, dtype=float)
        dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
        lim = np.flatnonzero(self.limited)

        def at(values):
            if len(values) == 0:
                return {"deg": 0.0, "index": -1, "t": None}
            i = int(np.argmax(values))
            return {"deg": float(np.degrees(values[i])), "index": i, "t": float(t[i])}

        return {
            "normals": "smooth: angle-weighted vertex normals interpolated on the face",
            "reference": self.reference.tolist(),
            "max_tilt": at(self.tilt),
            "max_axis_error": at(self.axis_error),
            "turn_limiter": {
                "max_curvature": self.max_curvature,
                "limited_samples": int(len(lim)),
                "limited_seconds": float(len(lim) * dt),
                "first": None if len(lim) == 0 else {"index": int(lim[0]),
                                                     "t": float(t[lim[0]])},
                "max_lag": at(self.lag),
            },
        }


def tool_orientation(positions, normals, dt: float, cutoff_hz: float | None = 5.0,
                     initial=None, reference=None, max_curvature: float | None = None,
                     warm_up: int = 0) -> ToolOrientation:
    """Orientation set-points along a surface path with the report of how they were made.

    Parameters are those of :func:`orientation_setpoints`, plus:

    warm_up : int, default 0
        Run the filter and the limiter over the first ``warm_up`` samples once before
        the real pass, and start that pass from the state they end in. With
        ``warm_up`` = one period of a periodic motion, the set-points start in the
        filter's periodic steady state: no start-up transient, the first cycle equals
        the later ones. 0: start at ``initial`` or the first target (a causal start).

    Returns
    -------
    ToolOrientation
    """
    positions = _check_vectors("positions", positions)
    normals = _check_vectors("normals", normals, len(positions))
    f = OrientationFilter(dt, cutoff_hz, initial, reference, max_curvature)
    warm_up = int(warm_up)
    if not 0 <= warm_up <= len(positions):
        raise ValueError(f"warm_up must be in [0, {len(positions)}] samples, got {warm_up}")
    z_target = _unit_normals(normals)
    if warm_up:
        if f.reference_ is None and len(normals):  # the whole sequence's, as without warm-up
            f.reference_ = _default_reference(z_target)
        f._update(z_target[:warm_up], positions[:warm_up])
        f._p = None  # the real pass starts where the motion starts
    q = f._update(z_target, positions)
    if f.reference_ is not None and len(q):
        terms = _axis_angle_terms(q, z_target, f._axes()[1])
        axis_error, tilt = np.arctan2(terms[0], terms[1]), np.arctan2(terms[2], terms[3])
    else:
        axis_error, tilt = np.zeros(0), np.zeros(0)
    return ToolOrientation(
        quaternions=q,
        reference=np.asarray(f.reference_) if f.reference_ is not None else np.full(4, np.nan),
        lag=f.lag_, limited=f.limited_, axis_error=axis_error, tilt=tilt,
        max_curvature=f.max_curvature)


def orientation_setpoints(
    positions, normals, dt: float, cutoff_hz: float | None = 5.0, initial=None,
    reference=None, max_curvature: float | None = None,
) -> np.ndarray:
    """Orientation set-points along a surface path (paper §IV-B).

    Tool z axis = ``-normal`` (into the surface); rotation about it: the reference
    frame's minimal rotation onto the normal (periodic whenever the normals are);
    optional crease turn limiter; first-order low-pass filter on SO(3). See the
    module docstring for the exact construction.

    Parameters
    ----------
    positions : array, shape (n, 3)
        Set-point positions (m): the turn limiter measures the travel between them
        (otherwise they are checked for shape and finiteness only; not filtered).
    normals : array, shape (n, 3)
        Outward surface normals at those positions (e.g.
        ``mesh.smooth_normals(traj.faces, traj.bary)``).
    dt : float
        Sample period (s).
    cutoff_hz : float or None, default 5.0
        Low-pass cut-off (Hz); time constant ``1/(2 pi cutoff_hz)``.  None: no filter.
    initial : array, shape (4,), optional
        Current tool orientation ``(x, y, z, w)`` where the filter starts (and the
        reference frame, unless ``reference`` is given).
    reference : array, shape (4,), optional
        Reference tool frame; default: the mean tool axis with the world axis least
        aligned with it as x.
    max_curvature : float or None, default None
        Turn limiter, rad per metre travelled; None: off.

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
    return tool_orientation(positions, normals, dt, cutoff_hz, initial, reference,
                            max_curvature).quaternions
