"""A plan run on the simulated iiwa without a bridge or a clock (:func:`follow_plan`), for the
paper's experiments, the benchmarks and the tests: the arm follows the samples as fast as the
computer allows and :class:`PlanRun` says what it measured.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from meshdmp.rotations import quat_to_matrix_many

from .base import Pose
from .iiwa import Iiwa14Robot
from .iiwa_tracking import IiwaTracking

__all__ = ["PlanRun", "follow_plan"]


@dataclass
class PlanRun:
    """What :func:`follow_plan` measured.

    Attributes
    ----------
    tracking : IiwaTracking or None
        None for an empty plan.
    history : dict
        :meth:`Iiwa14Robot.history`.
    arm_t : array, shape (m,)
        Times of the arm snapshots (s).
    arm : array, shape (m, 10, 3)
        :meth:`Iiwa14Robot.arm_points` in the mesh frame (base, joints, flange, TCP).
    completed : bool
        Every sample was followed (no limit violation stopped the arm).
    fault : str or None
    wall_seconds : float
        Wall time of the whole run (physics, control, recording).
    """

    tracking: IiwaTracking | None
    history: dict
    arm_t: np.ndarray
    arm: np.ndarray
    completed: bool
    fault: str | None
    wall_seconds: float


def follow_plan(robot: Iiwa14Robot, t, positions, orientations, *, recorder=None,
                record_every: int = 10, arm_every: float = 0.02,
                check_reach: bool = True) -> PlanRun:
    """Drive ``robot`` through a plan as fast as the computer allows (no bridge, no clock).

    The arm is first put at rest at the plan's first pose (:meth:`Iiwa14Robot.start_at`)
    after the reach check over the plan (:meth:`Iiwa14Robot.check_reach`, every 10th sample),
    then commanded sample by sample.

    Parameters
    ----------
    t : array, shape (n,)
        Sample times (s), uniform at the robot's ``dt``.
    positions : array, shape (n, 3)
    orientations : array, shape (n, 4)
    recorder : Recorder, optional
        Gets ``/setpoints`` and ``/robot/pose`` every ``record_every`` samples and the arm's
        channels (:meth:`Iiwa14Robot.record`) every ``arm_every`` s, on the plan's time line.
    """
    t = np.asarray(t, float)
    P = np.asarray(positions, float)
    Q = np.asarray(orientations, float)
    w0 = time.perf_counter()
    if check_reach:
        robot.check_reach(P, Q, every=10)
    robot.start_at(Pose(P[0], Q[0]))
    b = robot.base_pose()
    Rb = quat_to_matrix_many(b.orientation)
    arm_t, arm = [], []
    next_arm = t[0]
    for i in range(len(t)):
        robot.command(float(t[i]), Pose(P[i], Q[i]))
        if t[i] >= next_arm - 1e-9:
            arm_t.append(t[i])
            arm.append(robot.arm_points() @ Rb.T + b.position)
            next_arm += arm_every
            if recorder is not None:
                robot.record(recorder, float(t[i]), every=arm_every)
        if recorder is not None and i % record_every == 0:
            st = robot.state().pose
            recorder.record_setpoints(float(t[i]), P[i], Q[i])
            if st is not None:
                recorder.record_robot_pose(float(t[i]), st.position, st.orientation)
        if robot.stopped():
            break
    tr = robot.tracking_error()
    return PlanRun(tr, robot.history(), np.array(arm_t), np.array(arm),
                   robot.fault() is None, robot.fault(), time.perf_counter() - w0)
