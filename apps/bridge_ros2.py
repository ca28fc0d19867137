"""``meshdmp bridge``'s ROS 2 options: the bridge as a ROS 2 publisher, and the ROS 2 backend.

``--ros2`` publishes the commanded pose, twist and state as ROS 2 topics over rmw_zenoh
(:mod:`meshdmp.client.bridge.ros2_out`); ``--robot ros2`` drives a ROS 2 Cartesian controller
(:mod:`meshdmp.client.robot.ros2`). Both join the ROS 2 graph as a zenoh peer of its router
(``rmw_zenohd``, ``--ros2-router``), on a session of their own beside the bridge's session to
the planning server.
"""

from __future__ import annotations

import argparse
import os
from typing import Any

# the options themselves are added by bridge_cmd.py (a command's --help imports that module only)


class Ros2Link:
    """The ROS 2 session and what the bridge command made on it (closed by :meth:`close`)."""

    def __init__(self, args: argparse.Namespace, part_pose: Any = None,
                 base_link: str | None = None):
        import zenoh

        from meshdmp.client.ros2 import Ros2Node, ros2_config
        from meshdmp.errors import MeshDMPError

        self.args = args
        self.part_pose = part_pose
        self.frame = args.ros2_frame or base_link or ("lbr_iiwa_link_0" if args.robot == "iiwa14"
                                                      else "base_link")
        domain = args.ros2_domain if args.ros2_domain is not None else \
            int(os.environ.get("ROS_DOMAIN_ID", "0") or 0)
        router = args.ros2_router or "tcp/127.0.0.1:7447"
        try:
            self.session = zenoh.open(ros2_config(router))
        except Exception as exc:
            raise MeshDMPError(f"cannot join the ROS 2 graph at {router}: {exc}; is rmw_zenohd "
                               "running there (ros2 run rmw_zenoh_cpp rmw_zenohd)?") from None
        self._node = lambda name: Ros2Node(self.session, name, namespace="/meshdmp",
                                           domain_id=domain, distro=args.ros2_distro)
        self.output: Any = None
        self.robot: Any = None

    def make_output(self, stream_id: str) -> Any:
        from meshdmp.client.bridge.ros2_out import Ros2Output

        self.output = Ros2Output(self._node(f"bridge_{stream_id}"), stream_id,
                                 frame_id=self.frame, part_pose=self.part_pose,
                                 prefix=self.args.ros2_prefix)
        return self.output

    def make_robot(self, stream_id: str) -> Any:
        from meshdmp.client.robot.ros2 import Ros2CartesianRobot
        from meshdmp.errors import MeshDMPError

        if not (self.args.target_topic and self.args.feedback_topic):
            raise MeshDMPError("--robot ros2 needs --target-topic (the controller's PoseStamped "
                               "target) and --feedback-topic (the PoseStamped of the arm's "
                               "current pose)")
        self.robot = Ros2CartesianRobot(self._node(f"robot_{stream_id}"), self.args.target_topic,
                                        self.args.feedback_topic, frame_id=self.frame,
                                        part_pose=self.part_pose,
                                        feedback_timeout=self.args.feedback_timeout)
        return self.robot

    def close(self) -> None:
        for e in (self.output, self.robot):
            if e is not None:
                e.close()
        self.session.close()
