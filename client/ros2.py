"""A ROS 2 node on a zenoh session, as rmw_zenoh makes one: publishers and subscriptions.

The wire form (keys, tokens, attachments, CDR) is :mod:`meshdmp.protocol.ros2`'s; this module
declares it on a session. A session for ROS 2 is a zenoh **peer** connected to the ROS 2
router (``rmw_zenohd``, ``tcp/localhost:7447`` by default), multicast scouting off, as
rmw_zenoh's own default session config has it (:func:`ros2_config`).

``Ros2Node(session, "meshdmp_bridge", namespace="/meshdmp")`` declares the node's liveliness
token; ``node.publisher(topic, type)`` a publisher (its token, its data key) whose
``publish(message, stamp_ns)`` sends the CDR bytes with the mandatory attachment (sequence
numbers from 1, the source timestamp, the GID); ``node.subscription(topic, type, callback)``
delivers decoded messages with the sender's sequence number and timestamp.
"""

from __future__ import annotations

import itertools
import logging
import threading
import time
from typing import Any, Callable

import numpy as np

from meshdmp.client.robot.base import Pose
from meshdmp.errors import ProtocolError
from meshdmp.protocol import ros2
from meshdmp.protocol.zconfig import make_config
from meshdmp.rotations import quat_conjugate, quat_multiply, quat_rotate

__all__ = ["DEFAULT_ROS2_ROUTER", "Ros2Node", "Ros2Publisher", "Ros2Subscription", "ros2_config",
           "to_base_frame", "to_part_frame"]

log = logging.getLogger("meshdmp.ros2")

#: where rmw_zenoh's sessions find the router (rmw_zenohd's default listener)
DEFAULT_ROS2_ROUTER = "tcp/127.0.0.1:7447"


def to_base_frame(part_pose: Pose | None, position: Any,
                  orientation: Any) -> tuple[np.ndarray, np.ndarray]:
    """A pose in the part frame (the stream's) -> the robot's base frame, ``part_pose`` being the
    part's frame in the base frame (identity without one)."""
    p = np.asarray(position, dtype=np.float64)
    q = np.asarray(orientation, dtype=np.float64)
    if part_pose is None:
        return p, q
    return (quat_rotate(part_pose.orientation, p) + part_pose.position,
            quat_multiply(part_pose.orientation, q))


def to_part_frame(part_pose: Pose | None, position: Any,
                  orientation: Any) -> tuple[np.ndarray, np.ndarray]:
    """The inverse of :func:`to_base_frame`."""
    p = np.asarray(position, dtype=np.float64)
    q = np.asarray(orientation, dtype=np.float64)
    if part_pose is None:
        return p, q
    inv = quat_conjugate(part_pose.orientation)
    return quat_rotate(inv, p - part_pose.position), quat_multiply(inv, q)


def ros2_config(router: str | None = None) -> Any:
    """A zenoh config for joining a ROS 2 graph: a peer connected to ``router``."""
    return make_config(mode="peer", connect=[router or DEFAULT_ROS2_ROUTER],
                       listen=["tcp/127.0.0.1:0"])


def _undeclare(*handles: Any) -> None:
    for handle in handles:
        try:
            handle.undeclare()
        except Exception:  # a closed session: nothing left to undeclare
            pass


class Ros2Publisher:
    """One topic's publisher (see :meth:`Ros2Node.publisher`). ``publish`` is thread-safe."""

    def __init__(self, node: "Ros2Node", topic: str, ros_type: str, depth: int = 10):
        self.node = node
        self.endpoint = node.endpoint(topic, ros_type, depth)
        self.topic = topic
        self.ros_type = ros_type
        self.token_key = ros2.publisher_token(self.endpoint)
        self.gid = ros2.gid_of(self.token_key)
        self.key = self.endpoint.key
        self._pub = node.session.declare_publisher(self.key)
        self._token = node.session.liveliness().declare_token(self.token_key)
        self._seq = itertools.count(1)
        self._lock = threading.Lock()
        self.published = 0

    def publish(self, message: Any, stamp_ns: int | None = None) -> int:
        """Send ``message`` (a rosbags message of this topic's type); return its sequence number.

        ``stamp_ns`` is the attachment's source timestamp (default: now).
        """
        return self.publish_cdr(ros2.serialize(message, self.ros_type), stamp_ns)

    def publish_cdr(self, data: bytes, stamp_ns: int | None = None) -> int:
        """Send a message already in CDR (e.g. from a :class:`~meshdmp.protocol.ros2.Encoder`)."""
        with self._lock:
            seq = next(self._seq)
            att = ros2.attachment(seq, time.time_ns() if stamp_ns is None else stamp_ns,
                                  self.gid)
            self._pub.put(data, attachment=att)
            self.published += 1
        return seq

    def close(self) -> None:
        _undeclare(self._token, self._pub)


class Ros2Subscription:
    """One topic's subscription: ``callback(message, sequence, timestamp_ns)`` per sample.

    A sample without a valid attachment is dropped and counted in ``dropped``, as a ROS 2
    subscription drops it; an undecodable payload too.
    """

    def __init__(self, node: "Ros2Node", topic: str, ros_type: str,
                 callback: Callable[[Any, int, int], None], depth: int = 10):
        self.topic = ros2.check_topic(topic)  # before anything is declared
        self.ros_type = ros_type
        self.callback = callback
        self.endpoint = node.endpoint(topic, ros_type, depth)
        self.dropped = 0
        self.received = 0
        self._sub = node.session.declare_subscriber(self.endpoint.key, self._on_sample)
        self._token = node.session.liveliness().declare_token(
            ros2.subscriber_token(self.endpoint))

    def _on_sample(self, sample: Any) -> None:
        try:
            att = sample.attachment
            if att is None:
                raise ProtocolError("no attachment")
            seq, ts, _gid = ros2.decode_attachment(att.to_bytes())
            msg = ros2.deserialize(sample.payload.to_bytes(), self.ros_type)
        except ProtocolError as exc:
            self.dropped += 1
            log.debug("dropped a sample on %s: %s", self.topic, exc)
            return
        self.received += 1
        try:
            self.callback(msg, seq, ts)
        except Exception:  # a subscriber's bug must not kill zenoh's callback thread
            log.exception("ROS 2 subscription callback failed on %s", self.topic)

    def close(self) -> None:
        _undeclare(self._token, self._sub)


class Ros2Node:
    """A ROS 2 node on an open zenoh session (its ``NN`` liveliness token declared at once).

    Parameters
    ----------
    session : zenoh.Session
        Connected to the ROS 2 graph's router (:func:`ros2_config`).
    name : str
        Node name.
    namespace : str
        ``/`` or a fully qualified namespace (``/meshdmp``).
    domain_id : int
        ``ROS_DOMAIN_ID`` (0).
    distro : str
        ``jazzy`` (RIHS01 type hashes, the default) or ``humble``.
    """

    #: node and entity ids, unique in the process (rmw_zenoh counts both in one sequence per
    #: context; tokens of one session must not share an entity id)
    _ids = itertools.count(0)

    def __init__(self, session: Any, name: str, *, namespace: str = "/", domain_id: int = 0,
                 distro: str = "jazzy"):
        if distro not in ros2.DISTROS:
            raise ProtocolError(f"ROS 2 distribution {distro!r} is not supported: one of "
                                f"{ros2.DISTROS}")
        if namespace != "/":
            ros2.check_topic(namespace)
        if not (0 <= int(domain_id) <= 232):
            raise ProtocolError(f"ROS_DOMAIN_ID {domain_id} is out of range 0..232")
        self.session = session
        self.name = name
        self.namespace = namespace
        self.domain_id = int(domain_id)
        self.distro = distro
        self.session_id = str(session.info.zid())
        self.node_id = next(self._ids)
        self.token_key = ros2.node_token(self.domain_id, self.session_id, self.node_id,
                                         namespace, name)
        self._token = session.liveliness().declare_token(self.token_key)
        self._entities: list[Any] = []

    def endpoint(self, topic: str, ros_type: str, depth: int = 10) -> ros2.Endpoint:
        """A new entity of this node on ``topic``: what its token and data key say."""
        return ros2.Endpoint(
            domain_id=self.domain_id, session_id=self.session_id, node_id=self.node_id,
            entity_id=next(self._ids), namespace=self.namespace, node=self.name,
            topic=ros2.check_topic(topic), ros_type=ros_type,
            hash=ros2.type_hash(ros_type, self.distro), qos=ros2.qos_string(depth=depth))

    def publisher(self, topic: str, ros_type: str, depth: int = 10) -> Ros2Publisher:
        pub = Ros2Publisher(self, topic, ros_type, depth)
        self._entities.append(pub)
        return pub

    def subscription(self, topic: str, ros_type: str, callback: Callable[[Any, int, int], None],
                     depth: int = 10) -> Ros2Subscription:
        sub = Ros2Subscription(self, topic, ros_type, callback, depth)
        self._entities.append(sub)
        return sub

    def close(self) -> None:
        for e in self._entities:
            e.close()
        self._entities.clear()
        _undeclare(self._token)
