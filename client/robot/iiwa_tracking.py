"""What a run of the simulated iiwa measured: :class:`IiwaTracking` (the tracking report, the
contact phase, the joint-limit margins, the simulation's speed) and the figures it is made of.

:meth:`~meshdmp.client.robot.iiwa.Iiwa14Robot.tracking_error` builds it from the arm's history
(:meth:`~meshdmp.client.robot.iiwa.Iiwa14Robot.history`) with :func:`tangential_errors` and
:func:`contact_figures`; the bridge's report carries it as :meth:`IiwaTracking.to_dict`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from meshdmp.rotations import quat_to_matrix_many

from .base import TrackingError

__all__ = ["IiwaTracking", "contact_figures", "moving_mean", "tangential_errors"]

#: the contact force is judged on its moving mean over this window (s)
FORCE_WINDOW = 0.02


@dataclass(frozen=True)
class IiwaTracking(TrackingError):
    """:class:`~meshdmp.client.robot.base.TrackingError` of the simulated iiwa, plus contact and limits.

    ``position_*`` is the whole position error, as on every backend (the followed TCP's distance
    from the commanded surface point).  ``tangential_*`` is its **tangential** part: the offset in
    the commanded tool's x-y plane (along the tool z axis the TCP stays ``press_depth`` short of
    the set-point by design: ``normal_mean``, the mean signed offset along the tool z axis).
    Force figures use the 20 ms moving mean of the tool's normal contact force, over the
    **contact phase** only: from the first to the last sample pressing at least half the
    target (``contact_seconds``); the time before it (waiting, the approach, pressing in:
    ``approach_seconds``, its largest force ``approach_force_max``) and after it (the
    retreat: ``retreat_seconds``, ``retreat_force_max``) are reported apart.  ``patch_*``:
    the part's collision patch (:mod:`.workpiece`): faces now, bodies built, build seconds.
    ``sim_seconds`` simulated in ``wall_seconds`` (inside :meth:`Iiwa14Robot.command`) and
    ``cpu_seconds`` of that thread's CPU time: on a shared machine the wall time includes the
    waits for a core, the CPU time is what the simulation itself costs.
    """

    tangential_rms: float = 0.0
    tangential_max: float = 0.0
    normal_mean: float = 0.0
    force_mean: float = 0.0
    force_std: float = 0.0
    force_target: float = 0.0
    force_within: float = 0.0
    no_contact: float = 0.0
    contact_seconds: float = 0.0
    approach_seconds: float = 0.0
    retreat_seconds: float = 0.0
    approach_force_max: float = 0.0
    retreat_force_max: float = 0.0
    violations: int = 0
    speed_margin: float = 0.0
    torque_margin: float = 0.0
    position_margin: float = 0.0
    sim_seconds: float = 0.0
    wall_seconds: float = 0.0
    cpu_seconds: float = 0.0
    patch_faces: int = 0
    patch_crops: int = 0
    patch_seconds: float = 0.0


def tangential_errors(history: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """The followed minus commanded position of each sample split about the commanded tool z
    axis: the tangential error's norm (n,) and the signed offset along the axis (n,) (m)."""
    cp, fp = history["commanded_position"], history["followed_position"]
    Rz = np.array([quat_to_matrix_many(qq)[:, 2] for qq in history["commanded_orientation"]])
    d = fp - cp
    along = np.einsum("ij,ij->i", d, Rz)
    return np.linalg.norm(d - along[:, None] * Rz, axis=1), along


def contact_figures(t: np.ndarray, force: np.ndarray, dt: float, target: float) -> dict[str, float]:
    """:class:`IiwaTracking`'s force and phase figures of a run's samples: times ``t`` (n,) and
    normal contact forces ``force`` (n,), n >= 2, simulated in steps of ``dt``, pressing
    ``target`` newtons.

    The contact phase runs from the first to the last sample whose 20 ms mean force is at least
    half the target; before it the approach (waiting, moving to the start, pressing in), after
    it the retreat; force figures are over the contact phase only.
    """
    f = moving_mean(force, max(1, int(round(FORCE_WINDOW / dt))))
    pressing = np.flatnonzero(f >= 0.5 * target) if target > 0 else np.arange(len(f))
    a, b = (int(pressing[0]), int(pressing[-1]) + 1) if len(pressing) else (len(f), len(f))
    fc = f[a:b]
    within = np.abs(fc - target) <= 0.3 * target if target > 0 else np.ones(len(fc), bool)
    dt_h = float(np.median(np.diff(t))) if len(t) > 1 else dt
    return dict(
        force_mean=float(fc.mean()) if len(fc) else 0.0,
        force_std=float(fc.std()) if len(fc) else 0.0, force_target=target,
        force_within=float(within.mean()) if len(fc) else 0.0,
        no_contact=float((force[a:b] <= 0).mean()) if b > a else 1.0,
        contact_seconds=(b - a) * dt_h, approach_seconds=a * dt_h,
        retreat_seconds=(len(f) - b) * dt_h,
        approach_force_max=float(f[:a].max()) if a else 0.0,
        retreat_force_max=float(f[b:].max()) if b < len(f) else 0.0)


def moving_mean(x: np.ndarray, n: int) -> np.ndarray:
    """Trailing moving mean over ``n`` samples (shorter at the start), shape of ``x``."""
    x = np.asarray(x, float)
    c = np.cumsum(np.concatenate([[0.0], x]))
    k = np.arange(1, len(x) + 1)
    lo = np.maximum(0, k - n)
    return (c[k] - c[lo]) / (k - lo)
