"""The bridge seen by ROS 2: its commanded pose, twist and state as ROS 2 topics.

Opt-in (``meshdmp bridge --ros2``). On a ROS 2 graph reached through rmw_zenoh's router
(:mod:`meshdmp.client.ros2`), a node ``/meshdmp/bridge_<robot>`` publishes

* ``<prefix>/<robot>/target_pose``, ``geometry_msgs/msg/PoseStamped``, every play-out tick
  (1 kHz): the pose the bridge commands, ``header.stamp`` (and the attachment's source
  timestamp) the tick's time on the wall clock: tick 0's wall time plus k periods, the time the
  target is for, whatever the loop's lateness;
* ``<prefix>/<robot>/target_twist``, ``geometry_msgs/msg/TwistStamped``, every tick: the
  commanded velocity (the difference of consecutive commanded poses over the tick period);
* ``<prefix>/<robot>/state``, ``diagnostic_msgs/msg/DiagnosticStatus``, at the bridge's state
  rate (25 Hz): play-out state, counts and outcome (level ERROR once a fault stopped it).

Poses are in ``frame_id`` (the cell's base link): the part frame the stream is planned in
is mapped through ``part_pose`` (the part's frame in the robot's base frame) when given.

The 1 kHz loop only appends ``(tick time, wall ns, pose)`` to a queue (:meth:`commanded`);
a thread of its own, polling it every millisecond, serialises (CDR, one reused message per
topic: :class:`~meshdmp.protocol.ros2.Encoder`) and publishes, so ROS 2 costs the loop an
append.
"""

from __future__ import annotations

import collections
import logging
import threading
from typing import Any

import numpy as np

from meshdmp.client.robot import Pose
from meshdmp.client.ros2 import Ros2Node, to_base_frame
from meshdmp.protocol import ros2
from meshdmp.rotations import angular_velocity

__all__ = ["Ros2Output"]

log = logging.getLogger("meshdmp.bridge.ros2")


class Ros2Output:
    """Publish a bridge's commanded pose, twist and state on ROS 2 (see the module docstring).

    Parameters
    ----------
    node : Ros2Node
    robot : str
        The robot's id (the stream id), part of the topic names.
    frame_id : str
        ``header.frame_id`` of poses and twists (the cell's base link).
    part_pose : Pose, optional
        The part's frame in ``frame_id``.
    prefix : str
        Topic prefix (``/meshdmp``).
    period : float
        The play-out period (s), for the twist.
    """

    def __init__(self, node: Ros2Node, robot: str, *, frame_id: str = "world",
                 part_pose: Pose | None = None, prefix: str = "/meshdmp",
                 period: float = 1e-3):
        self.node = node
        self.frame_id = frame_id
        self.part_pose = part_pose
        self.period = float(period)
        base = f"{prefix.rstrip('/')}/{robot}"
        self.pose_topic = ros2.check_topic(f"{base}/target_pose")
        self.pose_pub = node.publisher(self.pose_topic, ros2.POSE_STAMPED)
        self.twist_pub = node.publisher(ros2.check_topic(f"{base}/target_twist"),
                                        ros2.TWIST_STAMPED)
        self.state_pub = node.publisher(ros2.check_topic(f"{base}/state"),
                                        ros2.DIAGNOSTIC_STATUS)
        self.hardware_id = robot
        self._pose_cdr = ros2.Encoder(ros2.pose_stamped(0, frame_id, (0, 0, 0), (0, 0, 0, 1)),
                                      ros2.POSE_STAMPED)
        self._twist_cdr = ros2.Encoder(ros2.twist_stamped(0, frame_id, (0, 0, 0), (0, 0, 0)),
                                       ros2.TWIST_STAMPED)
        self._queue: collections.deque = collections.deque()
        self._wake = threading.Event()
        self._closing = False
        self._prev: tuple[float, np.ndarray, np.ndarray] | None = None
        self.failures = 0
        self._thread = threading.Thread(target=self._run, name="bridge-ros2", daemon=True)
        self._thread.start()

    # -- from the 1 kHz loop: append only ---------------------------------------------------
    def commanded(self, T: float, wall_ns: int, pose: Pose) -> None:
        """The pose commanded at play-out tick time ``T`` (s), wall clock ``wall_ns``."""
        self._queue.append((T, wall_ns, pose.position, pose.orientation))

    # -- from the state thread -----------------------------------------------------------------
    def state(self, st: Any, fault: bool) -> None:
        """Publish a :class:`~meshdmp.protocol.setpoints.BridgeState` as DiagnosticStatus."""
        level = "error" if fault else ("ok" if st.state in ("play", "done", "wait", "approach")
                                       else "warn")
        text = st.state + (f": {st.outcome} ({st.message})" if st.outcome else "")
        values = {"state": st.state, "t": f"{st.t:.3f}", "received": st.received,
                  "accepted": st.accepted, "played": st.played, "missing": st.missing,
                  "rejected": sum(st.rejected.values()), "outcome": st.outcome,
                  "final": str(bool(st.final)).lower()}
        try:
            self.state_pub.publish(ros2.diagnostic_status(
                level, f"meshdmp/{self.hardware_id}/bridge", text, self.hardware_id, values))
        except Exception:  # a closing session must not take the bridge down
            self.failures += 1
            log.debug("ROS 2 state not published", exc_info=True)

    # -- the publishing thread -----------------------------------------------------------------
    def _run(self) -> None:
        q = self._queue
        while True:
            # polled every millisecond: waking it from the 1 kHz loop would cost that loop a lock
            self._wake.wait(0.001)
            while q:
                T, wall_ns, p, o = q.popleft()
                try:
                    self._publish(T, wall_ns, p, o)
                except Exception:
                    self.failures += 1
                    log.debug("ROS 2 set-point not published", exc_info=True)
            if self._closing:
                return

    def _publish(self, T: float, wall_ns: int, p: np.ndarray, o: np.ndarray) -> None:
        pb, ob = to_base_frame(self.part_pose, p, o)
        self.pose_pub.publish_cdr(self._pose_cdr.pose(wall_ns, pb, ob), wall_ns)
        prev = self._prev
        if prev is not None and T > prev[0]:
            dt = T - prev[0]
            lin, ang = (pb - prev[1]) / dt, angular_velocity(prev[2], ob, dt)
        else:
            lin, ang = np.zeros(3), np.zeros(3)
        self._prev = (T, pb, ob)
        self.twist_pub.publish_cdr(self._twist_cdr.twist(wall_ns, lin, ang), wall_ns)

    def close(self) -> None:
        """Publish what is queued, then undeclare the node's entities."""
        self._closing = True
        self._wake.set()
        self._thread.join(timeout=5.0)
        self.node.close()
