"""Robot backends: what the bridge drives at 1 kHz.

* :mod:`.base`: the :class:`RobotBackend` interface (where a real driver plugs in:
  libfranka, KUKA FRI, ros2_control), :class:`Pose`, :class:`RobotState`,
  :class:`TrackingError`;
* :mod:`.point_mass`: :class:`SimulatedImpedanceRobot`, a free 6-DoF mass under the
  paper's Cartesian impedance law (no arm, no contact);
* :mod:`.iiwa`: :class:`Iiwa14Robot`, the paper's KUKA LBR iiwa 14 in pybullet, pressing on
  the part, with its joint limits and reach check.
"""

from __future__ import annotations

from .base import PAPER_STIFFNESS, Pose, RobotBackend, RobotState, TrackingError, pose_arrays
from .iiwa import (
    IIWA14_LIMITS,
    Iiwa14Robot,
    IiwaTracking,
    JointLimits,
    JointLimitViolation,
    PlanRun,
    Tool,
    UnreachableError,
    default_part_pose,
    follow_plan,
)
from .point_mass import SimulatedImpedanceRobot

__all__ = [
    "IIWA14_LIMITS",
    "PAPER_STIFFNESS",
    "Iiwa14Robot",
    "IiwaTracking",
    "JointLimitViolation",
    "JointLimits",
    "PlanRun",
    "Pose",
    "RobotBackend",
    "RobotState",
    "SimulatedImpedanceRobot",
    "Tool",
    "TrackingError",
    "UnreachableError",
    "default_part_pose",
    "follow_plan",
    "pose_arrays",
]
