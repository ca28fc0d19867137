"""Checks of a simulated arm's run recomputed from its history (``Iiwa14Robot.history()``), shared
by the iiwa tests (``tests/`` is on the path of every test through its conftest)."""

from __future__ import annotations

import numpy as np

from meshdmp.client.robot.iiwa_tracking import moving_mean


def contact_force_within(history, target: float = 10.0, ramp: float = 0.2, share: float = 0.3) -> float:
    """The fraction of the contact time (from the first contact plus the press-in ``ramp`` s to
    the end) in which the 20 ms mean normal force is within ``target +- share``."""
    t, force = history["t"], history["force"]
    touching = np.flatnonzero(force > 0)
    assert len(touching), "the tool never touched the part"
    f = moving_mean(force, 20)
    keep = t >= t[touching[0]] + ramp
    assert keep.sum() > 100, "too short a contact to judge the force"
    return float(np.mean(np.abs(f[keep] - target) <= share * target))


def margins_from_history(history, limits) -> tuple[float, float]:
    """Speed and torque margins (1 - the largest |qd| / limit, |tau| / limit) of the samples a run
    kept: what the tracking report should say."""
    return (float(1.0 - np.max(np.abs(history["qd"]) / limits.speed)),
            float(1.0 - np.max(np.abs(history["tau"]) / limits.torque)))


def position_errors_from_history(history) -> tuple[float, float]:
    """RMS of the whole position error and of its tangential part (in the commanded tool's x-y
    plane; the tool z axis from scipy's rotation of each commanded quaternion) over the samples
    a run kept: what the tracking report's ``position_rms`` and ``tangential_rms`` should say."""
    from scipy.spatial.transform import Rotation

    d = history["followed_position"] - history["commanded_position"]
    z = Rotation.from_quat(history["commanded_orientation"]).apply([0.0, 0.0, 1.0])
    tangential = d - np.sum(d * z, axis=1)[:, None] * z
    return (float(np.sqrt(np.mean(np.sum(d ** 2, axis=1)))),
            float(np.sqrt(np.mean(np.sum(tangential ** 2, axis=1)))))
