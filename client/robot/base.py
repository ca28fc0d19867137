"""The robot backend interface: what the bridge commands, and the poses and states it exchanges.

The bridge (:mod:`meshdmp.client.bridge`) runs its own 1 kHz loop and calls, once
per tick, ``backend.command(t, pose)`` with the Cartesian set-point for that tick;
it reads ``backend.state()`` for the pose the robot actually holds.  Everything
robot-specific sits behind :class:`RobotBackend`.

Where a real driver plugs in
----------------------------
A real arm has its own real-time loop (1 kHz) that must never wait for Python.
The pattern is a single-slot mailbox: :meth:`RobotBackend.command` stores the
latest ``(t, pose)`` (lock-free or under a short lock) and the driver's real-time
callback reads it each cycle, interpolating if it runs faster than the bridge.

* **libfranka** (Franka Emika): in ``robot.control(callback)`` with a
  ``franka::CartesianPose`` callback (or a torque callback running the Cartesian
  impedance law with ``K`` below), return the mailbox pose as ``O_T_EE_c``; fill
  :meth:`state` from ``RobotState.O_T_EE`` (followed) and ``O_T_EE_c`` (commanded).
  Python bindings such as ``pylibfranka``/``panda-py`` expose the same loop.
* **KUKA FRI** (iiwa, the paper's robot): an ``LBRClient`` subclass with the
  controller in *Cartesian impedance* mode (``K`` set on the Sunrise side); in
  ``command()`` send the mailbox pose via ``robotCommand().setCartesianPose`` (FRI
  ≥ 2.x) or joint positions from an IK of it; :meth:`state` from
  ``robotState().getMeasuredJointPosition`` through forward kinematics.
* **ros2_control**: run a Cartesian impedance controller (e.g.
  ``cartesian_impedance_controller`` or a ``franka_ros2`` example) and publish the
  mailbox pose as ``geometry_msgs/PoseStamped`` on its target topic from a node
  thread; :meth:`state` from ``/tf`` (``base`` → ``tool``).

Whatever the driver, keep the contract: ``command`` returns within tens of
microseconds, never blocks on I/O, and ``state`` returns the latest sample.

Backends here: :class:`~meshdmp.client.robot.point_mass.SimulatedImpedanceRobot` (a free
6-DoF impedance mass) and :class:`~meshdmp.client.robot.iiwa.Iiwa14Robot` (the paper's arm
in pybullet), both stepped by the loop of :mod:`.simulated`; and
:class:`~meshdmp.client.robot.ros2.Ros2CartesianRobot`, a controller behind ROS 2.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass, field, fields
from typing import Any, Self

import numpy as np

from meshdmp.rotations import quat_normalize, quat_to_matrix_many

__all__ = [
    "PAPER_STIFFNESS",
    "Pose",
    "RobotBackend",
    "RobotState",
    "TrackingError",
    "pose_arrays",
    "rms_and_max",
]

#: the paper's Cartesian stiffness (N/m, N/m, N/m, Nm/rad, Nm/rad, Nm/rad), §IV-B
PAPER_STIFFNESS = (2500.0, 2500.0, 1200.0, 180.0, 180.0, 180.0)


@dataclass(frozen=True)
class Pose:
    """A Cartesian pose in the world frame.

    Attributes
    ----------
    position : array, shape (3,)
        Metres.
    orientation : array, shape (4,)
        Unit quaternion ``(x, y, z, w)``.
    """

    position: np.ndarray
    orientation: np.ndarray

    @classmethod
    def of(cls, position, orientation=(0.0, 0.0, 0.0, 1.0)) -> "Pose":
        """Build a pose from array-likes (copied, float64, quaternion normalised)."""
        p = np.array(position, dtype=np.float64).reshape(3)
        q = np.array(orientation, dtype=np.float64).reshape(4)
        n = np.linalg.norm(q)
        if not (np.isfinite(p).all() and np.isfinite(q).all() and n > 1e-9):
            raise ValueError(f"pose must be finite with a non-zero quaternion, got {p}, {q}")
        return cls(p, q / n)

    def matrix(self) -> np.ndarray:
        """Homogeneous transform, shape (4, 4)."""
        T = np.eye(4)
        T[:3, :3] = quat_to_matrix_many(self.orientation)
        T[:3, 3] = self.position
        return T


@dataclass(frozen=True)
class RobotState:
    """What a backend reports.

    Attributes
    ----------
    t : float
        Backend time of the sample (s), the ``t`` of the last :meth:`RobotBackend.command`.
    pose : Pose or None
        Followed (measured) end-effector pose; None if not known yet.
    commanded : Pose or None
        Last commanded pose.
    velocity : array, shape (6,)
        Linear (m/s) and angular (rad/s) velocity, world frame.
    wrench : array, shape (6,)
        Impedance force (N) and torque (Nm), world frame.
    """

    t: float
    pose: Pose | None
    commanded: Pose | None
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(6))
    wrench: np.ndarray = field(default_factory=lambda: np.zeros(6))


@dataclass(frozen=True)
class TrackingError:
    """Commanded vs followed pose over a run (paper Fig. 3(b)/5(b)).

    Attributes
    ----------
    n : int
        Number of samples.
    position_rms, position_max : float
        Position error: the norm of commanded minus followed position (m), the whole
        error on every backend (a backend reporting a part of it names that part apart,
        e.g. :attr:`~meshdmp.client.robot.iiwa_tracking.IiwaTracking.tangential_rms`).
    orientation_rms, orientation_max : float
        Rotation angle between commanded and followed orientation (rad).
    """

    n: int
    position_rms: float
    position_max: float
    orientation_rms: float
    orientation_max: float

    @classmethod
    def from_errors(cls, position: np.ndarray, angle: np.ndarray, /, **more: Any) -> Self:
        """RMS and max of per-sample position errors (n,) (m) and rotation angles (n,) (rad);
        ``more``: a subclass's own fields."""
        position, angle = np.asarray(position, dtype=np.float64), np.asarray(angle, dtype=np.float64)
        return cls(len(position), *rms_and_max(position), *rms_and_max(angle), **more)

    def to_dict(self) -> dict:
        """JSON-able dict of every field (a subclass's too), in declaration order."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


def rms_and_max(e: np.ndarray) -> tuple[float, float]:
    """Root mean square and maximum of the samples ``e`` (n,), n >= 1."""
    return float(np.sqrt(np.mean(e ** 2))), float(e.max())


def pose_arrays(pose: Pose) -> tuple[np.ndarray, np.ndarray]:
    """A commanded pose as fresh arrays: position (3,) and unit quaternion (4,) ``x, y, z, w``.

    Raises
    ------
    ValueError
        A non-finite position or orientation (a backend never takes one).
    """
    p = np.array(pose.position, dtype=np.float64)
    q = np.array(pose.orientation, dtype=np.float64)
    if not (np.isfinite(p).all() and np.isfinite(q).all()):
        raise ValueError(f"refusing a non-finite pose {p}, {q}")
    return p, quat_normalize(q)


class RobotBackend(abc.ABC):
    """What the bridge drives.  See the module docstring for real drivers.

    Subclasses implement :meth:`command` and :meth:`state`; :meth:`close`
    releases the driver.  ``command`` is called from the bridge's 1 kHz loop and
    must return quickly.
    """

    @abc.abstractmethod
    def command(self, t: float, pose: Pose) -> None:
        """Command the Cartesian set-point ``pose`` for time ``t`` (s, non-decreasing)."""

    @abc.abstractmethod
    def state(self) -> RobotState:
        """The latest state of the robot."""

    def tracking_error(self) -> TrackingError | None:
        """Commanded vs followed error over the run, if the backend keeps it."""
        return None

    def prepare(self, positions: np.ndarray, orientations: np.ndarray) -> "Pose | None":
        """Before the arm moves: the set-points the bridge has buffered, positions (n, 3) and
        quaternions (n, 4) in the mesh frame.  Raise (a :class:`~meshdmp.errors.MeshDMPError`
        or ``ValueError`` saying what is wrong) to refuse the stream: nothing moves then.
        Return the pose the robot holds afterwards if preparing moved it (a simulated arm
        placed at the plan's start), else None (default: nothing to check, None)."""
        return None

    def record(self, recorder, t: float) -> None:
        """Add the backend's own channels to a :class:`~meshdmp.protocol.recording.Recorder` at recorder
        time ``t`` (s); called by the bridge on each recorded tick (default: nothing)."""

    def fault(self) -> str | None:
        """Why the robot stopped itself (e.g. a joint limit), or None; the bridge stops the
        stream when this turns non-None (default: never)."""
        return None

    def close(self) -> None:
        """Release the driver (default: nothing)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
