"""ROS 2 over Zenoh (rmw_zenoh) on the wire: keys, liveliness tokens, attachments, CDR.

What a ROS 2 node using ``rmw_zenoh_cpp`` (ROS 2's Zenoh middleware, Tier 1 from Jazzy on)
expects of a publisher, after ros2/rmw_zenoh ``docs/design.md`` and
``rmw_zenoh_cpp/src/detail/liveliness_utils.cpp``; no ROS 2 installation is needed:

* **data key** ``<domain>/<topic without its leading '/'>/<DDS type>/<type hash>``, e.g.
  ``0/meshdmp/robot1/target_pose/geometry_msgs::msg::dds_::PoseStamped_/RIHS01_10f3…``
  (:func:`topic_key`); the DDS type name is ``pkg::msg::dds_::Name_`` (:func:`dds_type_name`);
  the hash is RIHS01 (Jazzy and later, :func:`type_hash`) or the constant
  ``TypeHashNotSupported`` (Humble);
* **payload**: CDR, little endian, with its 4-byte encapsulation header ``00 01 00 00``
  (:func:`serialize`, by rosbags, which also computes the RIHS01 hashes);
* **attachment**, mandatory (a ROS 2 subscription drops a sample without it): int64
  sequence number, int64 source timestamp (ns since the epoch), the GID's length (one byte,
  16) and the 16-byte publisher GID, as zenoh's ``ext`` serializer writes ``(i64, i64,
  bytes)``: 33 bytes (:func:`attachment`);
* **discovery**: liveliness tokens ``@ros2_lv/<domain>/<session id>/<node id>/<node id>/NN/
  <enclave>/<namespace>/<node>`` for a node and ``…/<node id>/<entity id>/MP/<enclave>/
  <namespace>/<node>/<topic>/<type>/<hash>/<qos>`` for a publisher, names mangled ``/`` ->
  ``%`` (``%`` alone for an empty one), the QoS string's default fields left empty
  (:func:`qos_string`); this is what ``ros2 topic list`` reads. rmw_zenoh takes a publisher's
  GID as the 128-bit xxh3 hash of its token, little endian (:func:`gid_of`).

Only standard message types are used (``geometry_msgs/msg/PoseStamped``, ``TwistStamped``,
``diagnostic_msgs/msg/DiagnosticStatus``), so nothing custom must be built on the robot PC.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

from meshdmp.errors import ProtocolError

__all__ = [
    "DISTROS",
    "HUMBLE_TYPE_HASH",
    "POSE_STAMPED",
    "TWIST_STAMPED",
    "DIAGNOSTIC_STATUS",
    "Encoder",
    "Endpoint",
    "attachment",
    "check_topic",
    "dds_type_name",
    "decode_attachment",
    "deserialize",
    "gid_of",
    "mangle",
    "node_token",
    "pose_stamped",
    "publisher_token",
    "qos_string",
    "serialize",
    "subscriber_token",
    "topic_key",
    "twist_stamped",
    "diagnostic_status",
    "type_hash",
]

POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
TWIST_STAMPED = "geometry_msgs/msg/TwistStamped"
DIAGNOSTIC_STATUS = "diagnostic_msgs/msg/DiagnosticStatus"

#: what Humble's rmw_zenoh puts where Jazzy puts the RIHS01 hash
HUMBLE_TYPE_HASH = "TypeHashNotSupported"
#: the ROS 2 distributions whose key/token form is implemented here
DISTROS = ("jazzy", "humble")

#: the administration space of rmw_zenoh's liveliness tokens
ADMIN_SPACE = "@ros2_lv"


def check_topic(name: str) -> str:
    """A fully qualified ROS 2 topic name (``/a/b_c``), else ProtocolError saying why."""
    ok = (isinstance(name, str) and name.startswith("/") and len(name) > 1
          and not name.endswith("/") and "//" not in name
          and all(part and (part[0].isalpha() or part[0] == "_")
                  and all(c.isalnum() or c == "_" for c in part)
                  for part in name[1:].split("/")))
    if not ok:
        raise ProtocolError(f"ROS 2 topic {name!r} is not valid: a fully qualified name such as "
                            "/meshdmp/robot1/target_pose (letters, digits and _ between '/', "
                            "each part starting with a letter or _)")
    return name


def dds_type_name(ros_type: str) -> str:
    """``geometry_msgs/msg/PoseStamped`` -> ``geometry_msgs::msg::dds_::PoseStamped_``."""
    pkg, kind, name = ros_type.split("/")
    return f"{pkg}::{kind}::dds_::{name}_"


@lru_cache(maxsize=None)
def _typestore() -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def type_hash(ros_type: str, distro: str = "jazzy") -> str:
    """The type hash rmw_zenoh puts in keys and tokens: RIHS01 (rosbags) or Humble's constant."""
    if distro == "humble":
        return HUMBLE_TYPE_HASH
    if distro != "jazzy":
        raise ProtocolError(f"ROS 2 distribution {distro!r} is not supported: one of {DISTROS}")
    return str(_typestore().hash_rihs01(ros_type))


def topic_key(domain_id: int, topic: str, ros_type: str, hash_: str) -> str:
    """The data key of a topic: ``<domain>/<topic without leading '/'>/<DDS type>/<hash>``."""
    return f"{int(domain_id)}/{topic.strip('/')}/{dds_type_name(ros_type)}/{hash_}"


def mangle(name: str) -> str:
    """A name inside a liveliness token: ``/`` -> ``%``; an empty name (or the root ``/``) is
    ``%``."""
    return name.replace("/", "%") if name else "%"


def qos_string(*, reliable: bool = True, transient_local: bool = False, depth: int = 10) -> str:
    """rmw_zenoh's QoS field of a token, default fields empty.

    ``<reliability>:<durability>:<history kind>,<depth>:<deadline s>,<ns>:<lifespan s>,<ns>:
    <liveliness kind>,<lease s>,<ns>``; reliable, volatile, keep-last and infinite durations are
    the defaults (empty), so a reliable volatile keep-last-10 publisher is ``::,10:,:,:,,``.
    Best effort is ``2``, transient local ``1`` (the ``rmw_qos_*_policy_e`` values).
    """
    rel = "" if reliable else "2"
    dur = "1" if transient_local else ""
    return f"{rel}:{dur}:,{int(depth)}:,:,:,,"


def node_token(domain_id: int, session_id: str, node_id: int, namespace: str, node: str,
               enclave: str = "") -> str:
    """The liveliness token of a node (kind ``NN``)."""
    return (f"{ADMIN_SPACE}/{int(domain_id)}/{session_id}/{node_id}/{node_id}/NN/"
            f"{mangle(enclave)}/{mangle(namespace)}/{node}")


@dataclass(frozen=True)
class Endpoint:
    """A publisher or subscription of a node: what its token and its data key say."""

    domain_id: int
    session_id: str
    node_id: int
    entity_id: int
    namespace: str
    node: str
    topic: str
    ros_type: str
    hash: str
    qos: str
    enclave: str = ""

    def token(self, kind: str) -> str:
        """The entity's liveliness token, ``kind`` ``MP`` (publisher) or ``MS`` (subscription)."""
        return (f"{ADMIN_SPACE}/{self.domain_id}/{self.session_id}/{self.node_id}/"
                f"{self.entity_id}/{kind}/{mangle(self.enclave)}/{mangle(self.namespace)}/{self.node}/"
                f"{mangle(self.topic)}/{dds_type_name(self.ros_type)}/{self.hash}/{self.qos}")

    @property
    def key(self) -> str:
        """The data key."""
        return topic_key(self.domain_id, self.topic, self.ros_type, self.hash)


def publisher_token(ep: Endpoint) -> str:
    """The liveliness token of a publisher (kind ``MP``)."""
    return ep.token("MP")


def subscriber_token(ep: Endpoint) -> str:
    """The liveliness token of a subscription (kind ``MS``)."""
    return ep.token("MS")


def gid_of(token: str) -> bytes:
    """A publisher's 16-byte GID as rmw_zenoh derives it: xxh3-128 of its token, little endian."""
    import xxhash

    return xxhash.xxh3_128_intdigest(token.encode()).to_bytes(16, "little")


_ATTACHMENT = struct.Struct("<qqB16s")


def attachment(sequence: int, timestamp_ns: int, gid: bytes) -> bytes:
    """The 33-byte per-sample attachment: i64 sequence, i64 ns timestamp, u8 16, the GID."""
    if len(gid) != 16:
        raise ProtocolError(f"a ROS 2 GID has 16 bytes, got {len(gid)}")
    return _ATTACHMENT.pack(int(sequence), int(timestamp_ns), 16, bytes(gid))


def decode_attachment(data: bytes) -> tuple[int, int, bytes]:
    """``(sequence, timestamp_ns, gid)`` from an attachment, else ProtocolError."""
    if len(data) != _ATTACHMENT.size:
        raise ProtocolError(f"a rmw_zenoh attachment has {_ATTACHMENT.size} bytes, got {len(data)}")
    seq, ts, n, gid = _ATTACHMENT.unpack(data)
    if n != 16:
        raise ProtocolError(f"a rmw_zenoh attachment's GID length is 16, got {n}")
    return seq, ts, gid


# -- messages (rosbags' generated classes and CDR serialisers) ----------------------------------
def _types() -> Any:
    return _typestore().types


def _header(stamp_ns: int, frame_id: str) -> Any:
    t = _types()
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    return t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec),
                                    frame_id=frame_id)


def pose_stamped(stamp_ns: int, frame_id: str, position: Any, orientation: Any) -> Any:
    """A ``geometry_msgs/msg/PoseStamped``: position (m) and unit quaternion ``x, y, z, w``."""
    t = _types()
    p = [float(v) for v in position]
    q = [float(v) for v in orientation]
    pose = t["geometry_msgs/msg/Pose"](
        position=t["geometry_msgs/msg/Point"](x=p[0], y=p[1], z=p[2]),
        orientation=t["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]))
    return t[POSE_STAMPED](header=_header(stamp_ns, frame_id), pose=pose)


def twist_stamped(stamp_ns: int, frame_id: str, linear: Any, angular: Any) -> Any:
    """A ``geometry_msgs/msg/TwistStamped``: linear (m/s) and angular (rad/s) velocity."""
    t = _types()
    v3 = t["geometry_msgs/msg/Vector3"]
    lin = [float(v) for v in linear]
    ang = [float(v) for v in angular]
    twist = t["geometry_msgs/msg/Twist"](linear=v3(x=lin[0], y=lin[1], z=lin[2]),
                                         angular=v3(x=ang[0], y=ang[1], z=ang[2]))
    return t[TWIST_STAMPED](header=_header(stamp_ns, frame_id), twist=twist)


#: DiagnosticStatus levels (the message's constants)
DIAGNOSTIC_LEVELS = {"ok": 0, "warn": 1, "error": 2, "stale": 3}


def diagnostic_status(level: str, name: str, message: str, hardware_id: str,
                      values: dict[str, str]) -> Any:
    """A ``diagnostic_msgs/msg/DiagnosticStatus`` with ``values`` as its key/value pairs."""
    t = _types()
    kv = t["diagnostic_msgs/msg/KeyValue"]
    return t[DIAGNOSTIC_STATUS](level=DIAGNOSTIC_LEVELS[level], name=name, message=message,
                                hardware_id=hardware_id,
                                values=[kv(key=str(k), value=str(v)) for k, v in values.items()])


def serialize(message: Any, ros_type: str) -> bytes:
    """CDR (little endian, with the 4-byte encapsulation header) of a message."""
    return bytes(_typestore().serialize_cdr(message, ros_type, little_endian=True))


class Encoder:
    """CDR of one message object, serialised again and again into a reused buffer.

    At 1 kHz, building five nested message objects and a new buffer per sample costs more
    Python than the 1 kHz loop can spare; an encoder keeps one message (``message``, its fields
    set in place by :meth:`pose` / :meth:`twist` or by hand) and runs rosbags' generated CDR
    serialiser over it: the same bytes as :func:`serialize`, about 7x cheaper.
    """

    def __init__(self, message: Any, ros_type: str):
        self.message = message
        self.ros_type = ros_type
        self._store = _typestore()
        self._def = self._store.get_msgdef(ros_type)
        self._buf = bytearray(0)

    def encode(self) -> bytes:
        size = 4 + self._def.getsize_cdr(0, self.message, self._store)
        if size != len(self._buf):  # a string field changed length
            self._buf = bytearray(size)
            self._buf[:4] = b"\x00\x01\x00\x00"
        self._def.serialize_cdr_le(memoryview(self._buf)[4:], 0, self.message, self._store)
        return bytes(self._buf)

    def _stamp(self, stamp_ns: int) -> None:
        st = self.message.header.stamp
        st.sec, st.nanosec = divmod(int(stamp_ns), 1_000_000_000)

    def pose(self, stamp_ns: int, position: Any, orientation: Any) -> bytes:
        """A PoseStamped encoder's bytes for this stamp and pose."""
        self._stamp(stamp_ns)
        p, q = self.message.pose.position, self.message.pose.orientation
        p.x, p.y, p.z = (float(v) for v in position)
        q.x, q.y, q.z, q.w = (float(v) for v in orientation)
        return self.encode()

    def twist(self, stamp_ns: int, linear: Any, angular: Any) -> bytes:
        """A TwistStamped encoder's bytes for this stamp and twist."""
        self._stamp(stamp_ns)
        lin, ang = self.message.twist.linear, self.message.twist.angular
        lin.x, lin.y, lin.z = (float(v) for v in linear)
        ang.x, ang.y, ang.z = (float(v) for v in angular)
        return self.encode()


def deserialize(data: bytes, ros_type: str) -> Any:
    """A message from its CDR bytes, else ProtocolError."""
    try:
        return _typestore().deserialize_cdr(bytes(data), ros_type)
    except Exception as exc:  # rosbags' SerdeError and struct errors
        raise ProtocolError(f"not a CDR {ros_type}: {exc}") from exc
