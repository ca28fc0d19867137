"""The bridge seen by ROS 2, checked by an independent rmw_zenoh peer (zenoh-ros2-sdk).

Real zenoh on loopback (multicast off): a router standing in for ``rmw_zenohd``, the stand-in
set-point server (``_stream_publisher.py``), the bridge with :class:`Ros2Output` and, in
``.venv-ros2`` (``make test`` creates it from ``requirements-ros2.lock``), the SDK's
subscriber / stand-in Cartesian controller (``_ros2_peer.py``).
"""

from __future__ import annotations

import json
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh

from meshdmp.client.bridge import Bridge, BridgeConfig
from meshdmp.client.bridge.ros2_out import Ros2Output
from meshdmp.client.robot import SimulatedImpedanceRobot
from meshdmp.client.robot.ros2 import Ros2CartesianRobot
from meshdmp.client.ros2 import Ros2Node, ros2_config
from meshdmp.protocol import ros2
from meshdmp.protocol.zconfig import make_config

from _stream_helpers import Publisher, free_port as _free_port, session as _session

ROOT = Path(__file__).resolve().parents[2]
PEER = Path(__file__).with_name("_ros2_peer.py")
SDK_PYTHON = ROOT / ".venv-ros2" / "bin" / "python"

#: the standard ROS 2 message definitions the SDK is given (it would clone them otherwise)
MSGS = {
    "builtin_interfaces/msg/Time.msg": "int32 sec\nuint32 nanosec\n",
    "std_msgs/msg/Header.msg": "builtin_interfaces/Time stamp\nstring frame_id\n",
    "geometry_msgs/msg/Point.msg": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/msg/Quaternion.msg": "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
    "geometry_msgs/msg/Pose.msg": "Point position\nQuaternion orientation\n",
    "geometry_msgs/msg/PoseStamped.msg": "std_msgs/Header header\nPose pose\n",
}


@pytest.fixture
def msgdir(tmp_path):
    for rel, text in MSGS.items():
        f = tmp_path / "msgs" / rel
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_text(text)
    return tmp_path / "msgs"


@pytest.fixture
def ros_router():
    """A zenoh router on loopback, as rmw_zenohd is one: yields its port."""
    assert SDK_PYTHON.exists(), (
        f"{SDK_PYTHON} is missing: `make test` (or `make .venv-ros2/.installed`) creates the "
        "ROS 2 peer's venv from requirements-ros2.lock")
    port = _free_port()
    router = zenoh.open(make_config(mode="router", listen=[f"tcp/127.0.0.1:{port}"],
                                    multicast=False))
    try:
        yield port
    finally:
        router.close()


class Peer:
    def __init__(self, **opts):
        self.proc = subprocess.Popen([str(SDK_PYTHON), str(PEER), json.dumps(opts)],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        line = self.proc.stdout.readline().strip()
        assert line == "ready", f"the ROS 2 peer did not start: {line!r}"

    def list(self) -> None:
        self.proc.stdin.write("list\n")
        self.proc.stdin.flush()
        assert self.proc.stdout.readline().strip() == "listed"

    def stop(self, expect: str | None = None) -> None:
        self.proc.stdin.write("stop\n")
        self.proc.stdin.flush()
        if expect is not None:
            assert self.proc.stdout.readline().strip() == expect
        self.proc.wait(timeout=20)

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        for f in (self.proc.stdin, self.proc.stdout):
            f.close()


class StampingRobot(SimulatedImpedanceRobot):
    """The free mass, also noting the wall clock of each command: when each tick happened."""

    def __init__(self):
        super().__init__()
        self.wall_ns: list[int] = []

    def command(self, t, pose):
        self.wall_ns.append(time.time_ns())
        super().command(t, pose)


#: the shared test machine can starve the 1 kHz loop for a while; what these tests check is
#: what ROS 2 sees of it, not its lateness (tests/integration/test_bridge_* do that)
CONFIG = BridgeConfig(max_lateness=5.0)


def _ros_session(port: int):
    return zenoh.open(ros2_config(f"tcp/127.0.0.1:{port}"))


def test_an_independent_ros2_peer_lists_and_receives_every_commanded_pose(tmp_path, msgdir,
                                                                         ros_router):
    topic = "/meshdmp/robot1/target_pose"
    out = tmp_path / "received.json"
    peer = Peer(mode="listen", router_port=ros_router, msgdir=str(msgdir), topic=topic,
                out=str(out))
    ros_session = _ros_session(ros_router)
    pub = Publisher(stream_id="robot1", n=10_000, lead=1.0)
    robot = StampingRobot()
    session = _session(*pub.endpoints)
    try:
        node = Ros2Node(ros_session, "meshdmp_bridge_robot1", namespace="/meshdmp")
        output = Ros2Output(node, "robot1", frame_id="lbr_iiwa_link_0")
        time.sleep(0.5)  # the peer's subscription is discovered by the node's session
        bridge = Bridge(session, "robot1", robot, config=CONFIG, ros2=output)
        bridge.start()
        pub.go()
        assert bridge.wait(timeout=25), "the bridge did not finish"
        report = bridge.close()
        peer.list()  # the node and its publishers are still there
        output.close()
        peer.stop(expect="written")
    finally:
        session.close()
        ros_session.close()
        pub.close()
        peer.close()
    assert report.outcome == "completed", report.message
    got = json.loads(out.read_text())
    # discovery: what `ros2 topic list -t` would print
    assert [topic, [ros2.POSE_STAMPED]] in got["topics"], got["topics"]
    for name, typ in (("target_twist", ros2.TWIST_STAMPED), ("state", ros2.DIAGNOSTIC_STATUS)):
        assert [f"/meshdmp/robot1/{name}", [typ]] in got["topics"], got["topics"]
    assert got["publishers"] == [["/meshdmp", "meshdmp_bridge_robot1", ros2.POSE_STAMPED]]
    assert got["key"] == ros2.topic_key(0, topic, ros2.POSE_STAMPED, ros2.type_hash(ros2.POSE_STAMPED))
    h = robot.history()
    n = len(h["commanded_position"])
    assert n == report.commanded >= 10_000
    msgs, atts = got["messages"], got["attachments"]
    assert output.pose_pub.published == n
    assert len(msgs) == len(atts) == n, "every published pose arrives"
    # the values: the bridge's commanded poses, bit for bit (CDR float64)
    M = np.array([m[:7] for m in msgs])
    np.testing.assert_array_equal(M[:, :3], h["commanded_position"])
    np.testing.assert_array_equal(M[:, 3:], h["commanded_orientation"])
    assert {m[9] for m in msgs} == {"lbr_iiwa_link_0"}
    # sequence numbers 1, 2, 3, ... from one GID: the publisher's, as rmw_zenoh derives it
    seqs = np.array([a[0] for a in atts])
    np.testing.assert_array_equal(seqs, np.arange(1, n + 1))
    assert {a[2] for a in atts} == {output.pose_pub.gid.hex()}
    # timestamps (header and attachment alike): each tick's scheduled wall time, one period
    # apart, on the clock the loop really ran on: no command reached the backend before its
    # stamp, and the ticks the loop ran on time got it within 2 ms (a loaded machine can make
    # the loop itself late; that lateness is the bridge's report, not ROS 2's)
    stamps = np.array([m[7] * 10**9 + m[8] for m in msgs], dtype=np.int64)
    np.testing.assert_array_equal(stamps, np.array([a[1] for a in atts], dtype=np.int64))
    ticks_ns = np.round((np.asarray(h["t"]) - h["t"][0]) * 1e9).astype(np.int64)
    np.testing.assert_array_equal(stamps - stamps[0], ticks_ns)
    late = (np.asarray(robot.wall_ns, dtype=np.int64) - stamps) / 1e9
    assert late.min() > -1e-4, f"a command reached the backend {-late.min() * 1e3:.3f} ms before its stamp"
    assert late.min() < 2e-3, f"no tick within 2 ms of its stamp (closest {late.min() * 1e3:.3f} ms)"


def test_the_ros2_backend_drives_a_controller_and_reports_its_echoed_poses(tmp_path, msgdir,
                                                                          ros_router):
    target, feedback = "/cartesian_motion_controller/target_frame", \
        "/cartesian_motion_controller/current_pose"
    # the controller holds the stream's first pose (the stand-in server's circle starts at
    # x = 0.05 m, orientation (1, 0, 0, 0)) and publishes it until targets come
    ctrl = Peer(mode="echo", router_port=ros_router, msgdir=str(msgdir), target=target,
                feedback=feedback, delay=0.005, initial=[0.05, 0, 0, 1, 0, 0, 0])
    ros_session = _ros_session(ros_router)
    pub = Publisher(stream_id="robot1", n=2000, lead=0.5)
    session = _session(*pub.endpoints)
    try:
        robot = Ros2CartesianRobot(Ros2Node(ros_session, "meshdmp_bridge"), target, feedback,
                                   frame_id="base_link")
        deadline = time.monotonic() + 10
        while robot.state().pose is None and time.monotonic() < deadline:
            time.sleep(0.01)
        assert robot.state().pose is not None, "the stand-in controller's pose never arrived"
        bridge = Bridge(session, "robot1", robot, config=CONFIG)
        bridge.start()
        pub.go()
        assert bridge.wait(timeout=20), "the bridge did not finish"
        report = bridge.close()
        robot.close()
    finally:
        session.close()
        ros_session.close()
        pub.close()
        ctrl.stop()
        ctrl.close()
    assert report.outcome == "completed", report.message
    tr = report.tracking
    # the controller echoed the targets 5 ms late: the report shows those poses, lagging by
    # about 5 ms of motion (the stand-in's circle: 0.05 m radius at 0.5 Hz, 0.157 m/s)
    assert tr is not None and tr["n"] >= 100, tr
    assert 0.0 < tr["position_rms"] < 0.02, tr
    # and they are the stream's poses come back: on its circle (radius 0.05 m, z = 0; within
    # 1 um: the play-out interpolates linearly between set-points, across a gap too)
    P = np.array([p for _, p, _ in robot.followed])
    assert len(P) >= 100
    np.testing.assert_allclose(np.linalg.norm(P[:, :2], axis=1), 0.05, atol=1e-6)
    np.testing.assert_allclose(P[:, 2], 0.0, atol=1e-12)


def test_a_silent_feedback_topic_is_a_fault_within_a_second(ros_router):
    ros_session = _ros_session(ros_router)
    pub = Publisher(stream_id="robot1", n=10_000, lead=0.5)
    session = _session(*pub.endpoints)
    try:
        robot = Ros2CartesianRobot(Ros2Node(ros_session, "meshdmp_bridge"),
                                   "/controller/target_frame", "/controller/current_pose",
                                   feedback_timeout=1.0)
        bridge = Bridge(session, "robot1", robot, config=CONFIG)
        bridge.start()
        t0 = time.monotonic()
        pub.go()
        assert bridge.wait(timeout=10), "the bridge did not stop"
        took = time.monotonic() - t0
        report = bridge.close()
        robot.close()
    finally:
        session.close()
        ros_session.close()
        pub.close()
    assert report.outcome != "completed"
    assert "/controller/current_pose" in report.message and "nothing" in report.message, \
        report.message
    # the 0.5 s jitter buffer (the stream's lead), 1 s of silence, the stop ramp, slack
    assert took < 0.5 + 1.0 + 0.1 + 0.4, took


def test_the_bridge_command_says_what_the_ros2_backend_needs(ros_router):
    cli = ROOT / ".venv" / "bin" / "meshdmp"
    proc = subprocess.run([str(cli), "bridge", "robot1", "--robot", "ros2", "--ros2-router",
                           f"tcp/127.0.0.1:{ros_router}", "--connect", "tcp/127.0.0.1:1"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode != 0
    assert "--target-topic" in proc.stderr and "--feedback-topic" in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr
