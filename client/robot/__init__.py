"""Robot backends: what the bridge drives at 1 kHz.

* :mod:`.base`: the :class:`RobotBackend` interface (where a real driver plugs in:
  libfranka, KUKA FRI, ros2_control), :class:`Pose`, :class:`RobotState`,
  :class:`TrackingError`;
* :mod:`.simulated`: :class:`SimulatedRobot`, the stepping loop and history the simulated
  backends share;
* :mod:`.point_mass`: :class:`SimulatedImpedanceRobot`, a free 6-DoF mass under the
  paper's Cartesian impedance law (no arm, no contact);
* :mod:`.iiwa`: :class:`Iiwa14Robot`, the paper's KUKA LBR iiwa 14 in pybullet, pressing on
  the part, with its joint limits and reach check; its parts: :mod:`.joint_limits`,
  :mod:`.tool` (the tool and the URDF), :mod:`.impedance` (the control law),
  :mod:`.pybullet_arm` (the pybullet plumbing), :mod:`.iiwa_ik` (inverse kinematics, the reach
  check, where the arm waits), :mod:`.workpiece` (the part: its pose, its collision patch, the
  start check), :mod:`.iiwa_tracking` (the report), :mod:`.iiwa_run` (a plan run without a
  bridge);
* :mod:`.ros2`: :class:`~.ros2.Ros2CartesianRobot`, a Cartesian controller behind ROS 2.
"""

from __future__ import annotations

from meshdmp.errors import UnreachableError

from .base import PAPER_STIFFNESS, Pose, RobotBackend, RobotState, TrackingError, pose_arrays
from .iiwa import Iiwa14Robot
from .iiwa_run import PlanRun, follow_plan
from .iiwa_tracking import IiwaTracking
from .joint_limits import IIWA14_LIMITS, JointLimits, JointLimitViolation
from .point_mass import SimulatedImpedanceRobot
from .simulated import SimulatedRobot
from .tool import Tool
from .workpiece import default_part_pose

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
    "SimulatedRobot",
    "Tool",
    "TrackingError",
    "UnreachableError",
    "default_part_pose",
    "follow_plan",
    "pose_arrays",
]
