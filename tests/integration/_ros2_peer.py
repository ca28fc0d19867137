"""An independent ROS 2-over-Zenoh peer for the ROS 2 tests, run in .venv-ros2 (PyPI zenoh-ros2-sdk).

zenoh-ros2-sdk implements rmw_zenoh's keys, liveliness tokens and type hashes itself (its own
RIHS01 code from the .msg texts), so a subscription of its that receives our samples shows
that our keys and hashes are the ones a ROS 2 node computes. It is given its message
definitions locally (``msgdir``: it would clone them from the network otherwise).

    python _ros2_peer.py '{"mode": "listen", "router_port": P, "msgdir": D, "topic": T, "out": F}'
        subscribe T (PoseStamped), also read each sample's attachment with the SDK's decoder;
        print ``ready``; on ``list`` (stdin) discover the graph (topics and T's publishers) and
        print ``listed``; on ``stop`` write F: the graph, the messages and the attachments
    python _ros2_peer.py '{"mode": "echo", "router_port": P, "msgdir": D, "target": T,
                           "feedback": F, "delay": S}'
        a stand-in Cartesian controller: every PoseStamped on T is published on F after S
        seconds, and the last pose (at first ``initial``, x y z qx qy qz qw) every 10 ms in
        between; print ``ready``; run until ``stop``
"""

from __future__ import annotations

import json
import sys
import threading
import time


def main() -> None:
    opts = json.loads(sys.argv[1])
    from zenoh_ros2_sdk import ROS2Publisher, ROS2Subscriber, get_registry
    from zenoh_ros2_sdk.attachment import Attachment
    from zenoh_ros2_sdk.discovery import get_topic_info, get_topic_names_and_types

    get_registry(messages_dir=opts["msgdir"])
    port = int(opts["router_port"])
    pose = "geometry_msgs/msg/PoseStamped"
    if opts["mode"] == "listen":
        msgs: list = []
        atts: list = []

        def on_msg(m) -> None:
            p, q = m.pose.position, m.pose.orientation
            msgs.append([p.x, p.y, p.z, q.x, q.y, q.z, q.w, m.header.stamp.sec,
                         m.header.stamp.nanosec, m.header.frame_id])

        sub = ROS2Subscriber(opts["topic"], pose, on_msg, router_port=port,
                             node_name="meshdmp_test_listener")

        def on_raw(sample) -> None:
            a = sample.attachment
            if a is None:
                atts.append(None)
                return
            att = Attachment.from_bytes(a.to_bytes())
            atts.append([att.sequence_id, att.timestamp_ns, att.gid.hex()])

        raw = sub.session_mgr.session.declare_subscriber(sub.keyexpr, on_raw)
        print("ready", flush=True)
        graph: dict = {}
        while (line := sys.stdin.readline().strip()) == "list":  # what `ros2 topic list -t` and
            graph["topics"] = get_topic_names_and_types(router_port=port, timeout=3.0)  # `ros2
            info = get_topic_info(opts["topic"], router_port=port, timeout=3.0, verbose=True)
            graph["publishers"] = [[p.node_namespace, p.node_name, p.topic_type]  # topic info -v`
                                   for p in (info.publishers if info else [])]
            print("listed", flush=True)
        time.sleep(0.3)
        raw.undeclare()
        with open(opts["out"], "w") as f:
            json.dump({"key": sub.keyexpr, **graph, "messages": msgs,
                       "attachments": atts}, f)
        print("written", flush=True)
    elif opts["mode"] == "echo":
        pub = ROS2Publisher(opts["feedback"], pose, router_port=port,
                            node_name="meshdmp_test_controller")
        delay = float(opts["delay"])
        import collections

        pending: collections.deque = collections.deque()
        wake = threading.Event()

        def on_target(m) -> None:
            pending.append((time.monotonic() + delay, m))
            wake.set()

        start = opts.get("initial", [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])

        def release() -> None:
            # one thread: each target back as the current pose, `delay` later; between targets
            # the last pose again every 10 ms, as a controller publishes its current pose
            header, pose_ = None, None
            last = 0.0
            while True:
                wake.wait(0.01)
                wake.clear()
                while pending:
                    due, m = pending[0]
                    if time.monotonic() < due:
                        time.sleep(max(0.0, due - time.monotonic()))
                    pending.popleft()
                    header, pose_ = m.header, m.pose
                    pub.publish(header=header, pose=pose_)
                    last = time.monotonic()
                if time.monotonic() - last >= 0.01:
                    if pose_ is None:
                        T = pub.session_mgr.store.types
                        header = T["std_msgs/msg/Header"](
                            stamp=T["builtin_interfaces/msg/Time"](sec=0, nanosec=0),
                            frame_id="base_link")
                        pose_ = T["geometry_msgs/msg/Pose"](
                            position=T["geometry_msgs/msg/Point"](*start[:3]),
                            orientation=T["geometry_msgs/msg/Quaternion"](*start[3:]))
                        pub.publish(header=header, pose=pose_)
                    else:
                        pub.publish(header=header, pose=pose_)
                    last = time.monotonic()

        threading.Thread(target=release, daemon=True).start()

        ROS2Subscriber(opts["target"], pose, on_target, router_port=port,
                       node_name="meshdmp_test_target")
        print("ready", flush=True)
        sys.stdin.readline()
    else:
        raise SystemExit(f"unknown mode {opts['mode']!r}")
    sys.stdout.flush()
    import os

    os._exit(0)  # the SDK's singleton session has no clean shutdown in a script


if __name__ == "__main__":
    main()
