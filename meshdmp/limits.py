"""Motion limits of a set-point stream, and the peaks a plan reaches against them.

One pure function, :func:`motion_peaks`, measures a timed pose sequence the way the
robot-side bridge judges it (finite differences between consecutive set-points, plus
the velocity field when given); :class:`MotionLimits` holds the limits, with the
bridge's defaults (``meshdmp.client.bridge.BridgeConfig`` takes its defaults from
here), and says which peak exceeds which limit and by how much a uniform slow-down
of the motion would make it fit.

Definitions, for samples ``k = 0 .. n-1`` at times ``t_k``, ``dt_k = t_{k+1} - t_k``:

* **step** ``|p_{k+1} - p_k|`` (m), **angle step** the rotation angle of
  ``q_{k+1} q_k^-1`` (rad); both reported at sample ``k + 1`` (the set-point a
  bridge would refuse);
* **linear speed** ``step / dt_k`` and, when ``velocities`` is given, ``|v_k|``;
  **angular speed** ``angle step / dt_k`` (rad/s; :func:`meshdmp.rotations.angular_speed`,
  the bridge's own definition);
* **linear acceleration** ``(u_k - u_{k-1}) / ((dt_{k-1} + dt_k) / 2)`` with
  ``u_k = (p_{k+1} - p_k) / dt_k``; **angular acceleration** the same on the
  angular velocities ``w_k = rotvec(q_{k+1} q_k^-1) / dt_k`` (world frame);
  both reported at sample ``k``.

Slowing the motion's phase by a factor ``s >= 1`` (period ``s T``) divides speeds and,
at a fixed sample period, steps by ``s`` and accelerations by ``s^2``:
:meth:`MotionLimits.time_scale` is the smallest such ``s`` for the measured peaks.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

import numpy as np
from numba import njit

from .errors import LimitExceededError
from .rotations import angular_speed, quat_angle, quat_relative_rotvec

__all__ = [
    "LimitViolation",
    "MotionLimits",
    "MotionPeaks",
    "Peak",
    "motion_peaks",
]


@dataclass(frozen=True)
class MotionLimits:
    """Limits on a set-point stream (SI units: m, rad, s).

    The defaults are the robot-side bridge's defaults (``BridgeConfig``). ``None``
    means "not limited" (the bridge checks no acceleration).

    Attributes
    ----------
    max_speed : float
        Linear speed (m/s): velocity field and finite differences.
    max_angular_speed : float
        Angular speed of the tool (rad/s), finite differences.
    max_jump : float
        Largest step between consecutive set-points (m).
    max_angle_jump : float
        Largest rotation between consecutive set-points (rad).
    max_acceleration : float or None
        Linear acceleration (m/s^2).
    max_angular_acceleration : float or None
        Angular acceleration (rad/s^2).
    """

    max_speed: float = 1.0
    max_angular_speed: float = 6.0
    max_jump: float = 0.005
    max_angle_jump: float = 0.1
    max_acceleration: float | None = None
    max_angular_acceleration: float | None = None

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if v is None and f.name in _OPTIONAL:
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (
                    math.isfinite(v) and v > 0):
                raise ValueError(f"limits: {f.name} must be a positive number"
                                 f"{' or None' if f.name in _OPTIONAL else ''}, got {v!r}")

    def to_dict(self) -> dict[str, float | None]:
        """JSON-able dict (every field)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, obj: dict, *, ignore_unknown: bool = False) -> MotionLimits:
        """Limits from a mapping of field names (absent fields keep their defaults).

        ``ignore_unknown=True`` picks the limit fields out of a larger mapping (e.g. a
        bridge's whole ``BridgeConfig.to_dict()``); otherwise unknown keys are a
        ``ValueError``.
        """
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(obj) - names)
        if unknown and not ignore_unknown:
            raise ValueError(f"limits: unknown field(s) {', '.join(unknown)}; "
                             f"known: {', '.join(sorted(names))}")
        return cls(**{k: v for k, v in obj.items() if k in names})

    def violations(self, peaks: MotionPeaks) -> list[LimitViolation]:
        """Every limit the peaks exceed, in the order of :data:`_CHECKS`."""
        out = []
        for limit, peak_name, _ in _CHECKS:
            bound = getattr(self, limit)
            peak = getattr(peaks, peak_name)
            if bound is not None and peak.value > bound * (1 + 1e-9):
                out.append(LimitViolation(limit=limit, bound=float(bound), peak=peak,
                                          quantity=peak_name))
        return out

    def time_scale(self, peaks: MotionPeaks) -> float:
        """Smallest slow-down ``s >= 1`` of the phase after which the peaks fit.

        Speeds and steps scale as ``1/s``, accelerations as ``1/s^2``.
        """
        s = 1.0
        for limit, peak_name, power in _CHECKS:
            bound = getattr(self, limit)
            if bound is not None:
                s = max(s, (getattr(peaks, peak_name).value / bound) ** (1.0 / power))
        return s

    def check(self, peaks: MotionPeaks, what: str = "the plan") -> None:
        """Raise :class:`~meshdmp.errors.LimitExceededError` naming the first exceeded
        limit and the sample where it peaks (and any others), else return None."""
        bad = self.violations(peaks)
        if not bad:
            return
        first = bad[0]
        others = "; ".join(v.describe() for v in bad[1:])
        raise LimitExceededError(
            f"{what} exceeds the limit {first.describe()}"
            + (f"; also {others}" if others else "")
            + f". Slow it down by {self.time_scale(peaks):.3g}x (e.g. ask for "
            "'time_scaling': true), or plan within the limits",
            violations=bad, peaks=peaks, limits=self)


_OPTIONAL = ("max_acceleration", "max_angular_acceleration")
#: (limit field, peak field, power of 1/s by which the peak scales under slow-down s)
_CHECKS = (
    ("max_speed", "speed", 1),
    ("max_angular_speed", "angular_speed", 1),
    ("max_jump", "step", 1),
    ("max_angle_jump", "angle_step", 1),
    ("max_acceleration", "acceleration", 2),
    ("max_angular_acceleration", "angular_acceleration", 2),
)
_UNITS = {"speed": "m/s", "angular_speed": "rad/s", "step": "m", "angle_step": "rad",
          "acceleration": "m/s^2", "angular_acceleration": "rad/s^2"}


@dataclass(frozen=True)
class Peak:
    """The largest value of one quantity and where it occurs.

    Attributes
    ----------
    value : float
    index : int
        Sample index (-1 when there are too few samples to measure it; value 0).
    t : float
        Time of that sample (s; nan when index is -1).
    """

    value: float
    index: int
    t: float

    def to_dict(self) -> dict[str, float | int | None]:
        return {"value": self.value, "index": self.index,
                "t": None if not math.isfinite(self.t) else self.t}


@dataclass(frozen=True)
class LimitViolation:
    """One exceeded limit: its name and bound, the peak that exceeds it."""

    limit: str
    bound: float
    peak: Peak
    quantity: str

    def describe(self) -> str:
        u = _UNITS[self.quantity]
        return (f"{self.limit} = {self.bound:g} {u}: {self.quantity.replace('_', ' ')} "
                f"{self.peak.value:.4g} {u} at sample {self.peak.index} "
                f"(t = {self.peak.t:.4f} s)")

    def to_dict(self) -> dict:
        return {"limit": self.limit, "bound": self.bound, "quantity": self.quantity,
                **self.peak.to_dict()}


@dataclass(frozen=True)
class MotionPeaks:
    """Peaks of a timed pose sequence (see the module docstring for the definitions)."""

    speed: Peak
    angular_speed: Peak
    acceleration: Peak
    angular_acceleration: Peak
    step: Peak
    angle_step: Peak

    def to_dict(self) -> dict[str, dict]:
        """``{"speed": {"value", "index", "t"}, ...}`` (JSON-able)."""
        return {f.name: getattr(self, f.name).to_dict() for f in fields(self)}


@njit(cache=True, nogil=True)
def _differences(t, P, Q, V):
    """The series :func:`motion_peaks` takes its peaks of, in one compiled pass (the module
    docstring's definitions, operation for operation): step, speed, angle step, angular
    speed (n - 1,), acceleration, angular acceleration (n - 2,) and ``|v_k|`` (``V``'s rows)."""
    n = t.shape[0]
    m = max(n - 1, 0)
    step, speed, angle, ang_speed = np.empty(m), np.empty(m), np.empty(m), np.empty(m)
    acc, ang_acc = np.empty(max(n - 2, 0)), np.empty(max(n - 2, 0))
    field = np.empty(V.shape[0])
    u_prev, w_prev = np.empty(3), np.empty(3)
    dt_prev = 0.0
    for k in range(m):
        dt = t[k + 1] - t[k]
        d0, d1, d2 = P[k + 1, 0] - P[k, 0], P[k + 1, 1] - P[k, 1], P[k + 1, 2] - P[k, 2]
        step[k] = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        speed[k] = step[k] / dt
        angle[k] = quat_angle(Q[k], Q[k + 1])  # as the bridge measures a step
        ang_speed[k] = angular_speed(Q[k], Q[k + 1], dt)
        r = quat_relative_rotvec(Q[k], Q[k + 1])
        u0, u1, u2 = d0 / dt, d1 / dt, d2 / dt
        w0, w1, w2 = r[0] / dt, r[1] / dt, r[2] / dt
        if k > 0:
            mid = 0.5 * (dt + dt_prev)
            a0, a1, a2 = u0 - u_prev[0], u1 - u_prev[1], u2 - u_prev[2]
            acc[k - 1] = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2) / mid
            a0, a1, a2 = w0 - w_prev[0], w1 - w_prev[1], w2 - w_prev[2]
            ang_acc[k - 1] = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2) / mid
        u_prev[0], u_prev[1], u_prev[2] = u0, u1, u2
        w_prev[0], w_prev[1], w_prev[2] = w0, w1, w2
        dt_prev = dt
    for k in range(V.shape[0]):
        field[k] = math.sqrt(V[k, 0] * V[k, 0] + V[k, 1] * V[k, 1] + V[k, 2] * V[k, 2])
    return step, speed, angle, ang_speed, acc, ang_acc, field


def _peak(values: np.ndarray, offset: int, t: np.ndarray) -> Peak:
    if len(values) == 0:
        return Peak(0.0, -1, math.nan)
    i = int(np.argmax(values))
    return Peak(float(values[i]), i + offset, float(t[i + offset]))


def motion_peaks(t, positions, quaternions, velocities=None) -> MotionPeaks:
    """Peak linear/angular speed, acceleration and per-sample step of a pose sequence.

    Parameters
    ----------
    t : array, shape (n,)
        Strictly increasing sample times (s).
    positions : array, shape (n, 3)
        Positions (m).
    quaternions : array, shape (n, 4)
        Unit quaternions ``(x, y, z, w)`` (either sign).
    velocities : array, shape (n, 3), optional
        Velocity field sent with the set-points (m/s); counted in the linear speed.

    Returns
    -------
    MotionPeaks
        Each quantity's peak with its sample index and time.
    """
    t = np.asarray(t, dtype=np.float64).reshape(-1)
    P = np.asarray(positions, dtype=np.float64)
    Q = np.asarray(quaternions, dtype=np.float64)
    n = len(t)
    if P.shape != (n, 3) or Q.shape != (n, 4):
        raise ValueError(f"motion_peaks: t (n,), positions (n, 3), quaternions (n, 4) with one "
                         f"n; got {t.shape}, {P.shape}, {Q.shape}")
    if not (np.isfinite(t).all() and np.isfinite(P).all() and np.isfinite(Q).all()):
        raise ValueError("motion_peaks: non-finite times, positions or quaternions")
    dt = np.diff(t)
    if (dt <= 0).any():
        k = int(np.flatnonzero(dt <= 0)[0])
        raise ValueError(f"motion_peaks: times must increase strictly (sample {k + 1})")
    V = np.zeros((0, 3))
    if velocities is not None:
        V = np.asarray(velocities, dtype=np.float64)
        if V.shape != (n, 3) or not np.isfinite(V).all():
            raise ValueError(f"motion_peaks: velocities must be finite, shape ({n}, 3); "
                             f"got {V.shape}")
    step, speed, angle, ang_speed, acc, ang_acc, field = _differences(
        np.ascontiguousarray(t), np.ascontiguousarray(P), np.ascontiguousarray(Q),
        np.ascontiguousarray(V))
    speed_peak = _peak(speed, 1, t)
    if velocities is not None:
        field_peak = _peak(field, 0, t)
        if field_peak.value > speed_peak.value:
            speed_peak = field_peak
    return MotionPeaks(speed=speed_peak, angular_speed=_peak(ang_speed, 1, t),
                       acceleration=_peak(acc, 1, t), angular_acceleration=_peak(ang_acc, 1, t),
                       step=_peak(step, 1, t), angle_step=_peak(angle, 1, t))
