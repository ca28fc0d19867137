"""A real arm behind ROS 2: the bridge's set-points to a Cartesian controller's target topic.

``meshdmp bridge --robot ros2 --target-topic /cartesian_motion_controller/target_frame
--feedback-topic /cartesian_motion_controller/current_pose``: the bridge's play-out, limits,
stop ramp and watchdogs stay as they are; each tick's commanded pose goes out as a
``geometry_msgs/msg/PoseStamped`` on the controller's target topic (``frame_id`` = the robot's
base link; cartesian_controllers' ``target_frame``, the Cartesian-Impedance-Controller's
``reference_pose``: they read the latest target each control cycle, 100-1000 Hz), and the
pose the arm follows is read back from a PoseStamped feedback topic, so the operator's page
and the stream report show what the real arm did.

A feedback topic that says nothing for ``feedback_timeout`` (1 s) once commanding has begun
is a fault (the bridge ramps down and reports it): a controller that is not running, or a
topic name that is wrong, is said within a second, not discovered at the end.

``command`` only stores the pose in a single-slot mailbox and wakes the publishing thread:
it returns in microseconds, as :class:`~.base.RobotBackend` requires.
"""

from __future__ import annotations

import threading
import time
from typing import Any

import numpy as np

from meshdmp.client.ros2 import Ros2Node, to_base_frame, to_part_frame
from meshdmp.protocol import ros2
from meshdmp.rotations import quat_angle

from .base import Pose, RobotBackend, RobotState, TrackingError, pose_arrays

__all__ = ["Ros2CartesianRobot"]


class Ros2CartesianRobot(RobotBackend):
    """Drive a ROS 2 Cartesian controller (see the module docstring).

    Parameters
    ----------
    node : Ros2Node
        On the robot's ROS 2 graph (closed by :meth:`close`).
    target_topic, feedback_topic : str
        The controller's PoseStamped target, and the PoseStamped the arm's pose is read from.
    frame_id : str
        ``header.frame_id`` of the targets (the robot's base link).
    part_pose : Pose, optional
        The part's frame in the base frame (the stream is planned in the part's frame).
    feedback_timeout : float
        s of feedback silence, once commanding has begun, that make a fault.
    """

    def __init__(self, node: Ros2Node, target_topic: str, feedback_topic: str, *,
                 frame_id: str = "world", part_pose: Pose | None = None,
                 feedback_timeout: float = 1.0):
        self.node = node
        self.frame_id = frame_id
        self.part_pose = part_pose
        self.feedback_timeout = float(feedback_timeout)
        self.target_topic = ros2.check_topic(target_topic)
        self.feedback_topic = ros2.check_topic(feedback_topic)
        self._pub = node.publisher(self.target_topic, ros2.POSE_STAMPED)
        self._cdr = ros2.Encoder(ros2.pose_stamped(0, frame_id, (0, 0, 0), (0, 0, 0, 1)),
                                 ros2.POSE_STAMPED)
        self._lock = threading.Lock()
        self._mailbox: tuple[float, int, np.ndarray, np.ndarray] | None = None
        self._wake = threading.Event()
        self._closing = False
        self._t = 0.0
        self._commanded: Pose | None = None
        self._followed: Pose | None = None
        self._first_command: float | None = None
        self._last_feedback: float | None = None
        self.feedback_count = 0
        self._errors: list[tuple[float, float]] = []  # (position m, angle rad) per feedback
        #: every feedback pose as received: (stamp ns, position (3,), orientation (4,)), part frame
        self.followed: list[tuple[int, np.ndarray, np.ndarray]] = []
        self._fault: str | None = None
        self._sub = node.subscription(self.feedback_topic, ros2.POSE_STAMPED, self._on_feedback)
        self._thread = threading.Thread(target=self._run, name="ros2-robot", daemon=True)
        self._thread.start()

    # -- RobotBackend ----------------------------------------------------------------------
    def command(self, t: float, pose: Pose) -> None:
        p, q = pose_arrays(pose)
        now = time.monotonic()
        with self._lock:
            self._t = t
            self._commanded = Pose(p, q)
            self._mailbox = (t, time.time_ns(), p, q)
            if self._first_command is None:
                self._first_command = now
        self._wake.set()

    def state(self) -> RobotState:
        with self._lock:
            return RobotState(self._t, self._followed, self._commanded)

    def fault(self) -> str | None:
        if self._fault is None and self._first_command is not None:
            now = time.monotonic()
            since = self._last_feedback if self._last_feedback is not None else self._first_command
            if now - since > self.feedback_timeout:
                what = ("has said nothing since commanding began" if self._last_feedback is None
                        else "went silent")
                self._fault = (f"ROS 2 feedback topic {self.feedback_topic} {what} "
                               f"({now - since:.2f} s > {self.feedback_timeout:g} s): is the "
                               f"controller running and publishing its current pose there?")
        return self._fault

    def tracking_error(self) -> TrackingError | None:
        with self._lock:
            errs = np.asarray(self._errors, dtype=np.float64).reshape(-1, 2)
        if not len(errs):
            return None
        return TrackingError.from_errors(errs[:, 0], errs[:, 1])

    def close(self) -> None:
        self._closing = True
        self._wake.set()
        self._thread.join(timeout=5.0)
        self.node.close()

    # -- threads ---------------------------------------------------------------------------
    def _run(self) -> None:
        while not self._closing:
            self._wake.wait(0.05)
            self._wake.clear()
            with self._lock:
                box, self._mailbox = self._mailbox, None
            if box is None:
                continue
            _, wall_ns, p, q = box
            pb, qb = to_base_frame(self.part_pose, p, q)
            try:
                self._pub.publish_cdr(self._cdr.pose(wall_ns, pb, qb), wall_ns)
            except Exception:  # a closing session; the feedback watchdog notices a dead link
                pass

    def _on_feedback(self, msg: Any, seq: int, stamp_ns: int) -> None:
        pos = msg.pose.position
        ori = msg.pose.orientation
        p, q = to_part_frame(self.part_pose, [pos.x, pos.y, pos.z], [ori.x, ori.y, ori.z, ori.w])
        n = float(np.linalg.norm(q))
        if not (np.isfinite(p).all() and np.isfinite(q).all() and n > 1e-9):
            return  # a non-finite feedback pose is not a pose
        followed = Pose(p, q / n)
        with self._lock:
            self._followed = followed
            self._last_feedback = time.monotonic()
            self.feedback_count += 1
            self.followed.append((stamp_ns, p, followed.orientation))
            c = self._commanded
            if c is not None:
                self._errors.append((float(np.linalg.norm(c.position - p)),
                                     float(quat_angle(c.orientation, followed.orientation))))
