"""Joint limits of the simulated arm and how a control step is checked against them.

:data:`IIWA14_LIMITS` holds the real LBR iiwa 14 R820's torque (320, 320, 176, 176, 110, 40,
40 Nm) and speed (85, 85, 100, 75, 130, 135, 135 deg/s) limits, and the URDF's position limits
(the URDF's own torque and speed values, 300 Nm and 10 rad/s, are wrong).  Every control step
folds the commanded torque (before clipping), the joint speeds and positions into the run's
peaks (:func:`update_peaks`, compiled); a step beyond a limit is spelled out as
:class:`JointLimitViolation` rows (:func:`limit_violations`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

__all__ = [
    "IIWA14_LIMITS",
    "N_JOINTS",
    "JointLimitViolation",
    "JointLimits",
    "limit_violations",
    "update_peaks",
]

N_JOINTS = 7


@dataclass(frozen=True)
class JointLimits:
    """Joint limits of an arm (SI: rad, rad/s, Nm), shape (7,) each."""

    lower: np.ndarray
    upper: np.ndarray
    speed: np.ndarray
    torque: np.ndarray


#: KUKA's specification of the LBR iiwa 14 R820 (speed, torque) and the URDF's position limits
#: (+-170, +-120, +-170, +-120, +-170, +-120, +-175 deg)
IIWA14_LIMITS = JointLimits(
    lower=-np.radians([170.0, 120.0, 170.0, 120.0, 170.0, 120.0, 175.0]),
    upper=np.radians([170.0, 120.0, 170.0, 120.0, 170.0, 120.0, 175.0]),
    speed=np.radians([85.0, 85.0, 100.0, 75.0, 130.0, 135.0, 135.0]),
    torque=np.array([320.0, 320.0, 176.0, 176.0, 110.0, 40.0, 40.0]),
)


@dataclass(frozen=True)
class JointLimitViolation:
    """One joint limit exceeded at one step.

    Attributes
    ----------
    t : float
        Backend time (s).
    joint : int
        1-based joint number (A1 ... A7).
    kind : str
        ``"torque"`` (commanded, before clipping), ``"speed"`` or ``"position"``.
    value, limit : float
        SI units; for positions the limit is the bound that was crossed.
    """

    t: float
    joint: int
    kind: str
    value: float
    limit: float

    def __str__(self) -> str:
        unit = {"torque": "Nm", "speed": "rad/s", "position": "rad"}[self.kind]
        return (f"A{self.joint} {self.kind} {self.value:+.3f} {unit} beyond the limit "
                f"{self.limit:+.3f} {unit} at t = {self.t:.3f} s")


@njit(cache=True, nogil=True)
def update_peaks(q, qd, tau, lower, upper, speed, torque, peak) -> bool:
    """Fold one step into ``peak`` = (max |qd|/speed, max |tau|/torque, min distance to the
    position limits); True when every joint is within its limits."""
    ok = True
    for j in range(q.shape[0]):
        rs = abs(qd[j]) / speed[j]
        rt = abs(tau[j]) / torque[j]
        m = min(q[j] - lower[j], upper[j] - q[j])
        peak[0] = max(peak[0], rs)
        peak[1] = max(peak[1], rt)
        peak[2] = min(peak[2], m)
        if rs > 1.0 or rt > 1.0 or m < 0.0:
            ok = False
    return ok


def limit_violations(t: float, q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
                     lim: JointLimits) -> list[JointLimitViolation]:
    """Every limit joint positions ``q``, speeds ``qd`` and commanded torques ``tau`` (7,) exceed
    at time ``t``: speeds first, then torques, then positions, each by joint."""
    rs = np.abs(qd) / lim.speed
    rt = np.abs(tau) / lim.torque
    margin = np.minimum(q - lim.lower, lim.upper - q)
    found = []
    for j in np.flatnonzero(rs > 1.0):
        found.append(JointLimitViolation(t, int(j) + 1, "speed", float(qd[j]),
                                         float(math.copysign(lim.speed[j], qd[j]))))
    for j in np.flatnonzero(rt > 1.0):
        found.append(JointLimitViolation(t, int(j) + 1, "torque", float(tau[j]),
                                         float(math.copysign(lim.torque[j], tau[j]))))
    for j in np.flatnonzero(margin < 0.0):
        b = lim.lower[j] if q[j] < lim.lower[j] else lim.upper[j]
        found.append(JointLimitViolation(t, int(j) + 1, "position", float(q[j]), float(b)))
    return found
