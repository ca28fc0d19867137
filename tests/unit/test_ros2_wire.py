"""ROS 2 over Zenoh on the wire (meshdmp.protocol.ros2) against golden values.

The goldens are rmw_zenoh's own: the data key of ``/chatter`` from ros2/rmw_zenoh
``docs/design.md``, and a publisher token with the GID rmw_zenoh attached to that talker's
samples (captured from a real ``ros2 run demo_nodes_cpp talker`` on Jazzy). The type hashes are
the RIHS01 values ROS 2 Jazzy computes (``ros2 interface`` / the keys real nodes declare),
independent of rosbags, which computes ours. The attachment is checked against zenoh's own
``ext`` serializer.
"""

from __future__ import annotations

import numpy as np
import pytest
from zenoh.ext import Int64, z_serialize

from meshdmp.errors import ProtocolError
from meshdmp.protocol import ros2

STRING = "std_msgs/msg/String"
STRING_HASH = "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
#: the talker's publisher token and the GID its samples carried (rmw_zenoh, Jazzy)
TALKER_TOKEN = ("@ros2_lv/0/6eeb7dddf6026d46786c8f11706568af/0/11/MP/%/%/talker/%chatter/"
                f"std_msgs::msg::dds_::String_/{STRING_HASH}/::,7:,:,:,,")
TALKER_GID = bytes([0x2a, 0xaf, 0xd1, 0xf8, 0xdf, 0xec, 0xe2, 0x28, 0x8c, 0xb9, 0x8d, 0x1f, 0x04,
                    0xed, 0x0d, 0x66])
JAZZY_HASHES = {
    STRING: STRING_HASH,
    ros2.POSE_STAMPED: "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8",
    ros2.TWIST_STAMPED: "RIHS01_5f0fcd4f81d5d06ad9b4c4c63e3ea51b82d6ae4d0558f1d475229b1121db6f64",
}


@pytest.mark.parametrize("ros_type", sorted(JAZZY_HASHES))
def test_type_hashes_are_the_ones_jazzy_nodes_declare(ros_type):
    assert ros2.type_hash(ros_type) == JAZZY_HASHES[ros_type]
    assert ros2.type_hash(ros_type, "humble") == "TypeHashNotSupported"


def test_data_keys_as_design_md_writes_them():
    assert ros2.dds_type_name(STRING) == "std_msgs::msg::dds_::String_"
    assert ros2.topic_key(0, "/chatter", STRING, STRING_HASH) == \
        f"0/chatter/std_msgs::msg::dds_::String_/{STRING_HASH}"
    assert ros2.topic_key(0, "/robot1/chatter", STRING, STRING_HASH) == \
        f"0/robot1/chatter/std_msgs::msg::dds_::String_/{STRING_HASH}"
    assert ros2.topic_key(7, "/meshdmp/robot1/target_pose", ros2.POSE_STAMPED, "H") == \
        "7/meshdmp/robot1/target_pose/geometry_msgs::msg::dds_::PoseStamped_/H"


def test_publisher_token_qos_and_gid_match_a_real_talker():
    assert ros2.qos_string(depth=7) == "::,7:,:,:,,"
    assert ros2.qos_string(depth=10, reliable=False, transient_local=True) == "2:1:,10:,:,:,,"
    ep = ros2.Endpoint(domain_id=0, session_id="6eeb7dddf6026d46786c8f11706568af", node_id=0,
                       entity_id=11, namespace="/", node="talker", topic="/chatter",
                       ros_type=STRING, hash=ros2.type_hash(STRING), qos=ros2.qos_string(depth=7))
    assert ros2.publisher_token(ep) == TALKER_TOKEN
    assert ros2.gid_of(TALKER_TOKEN) == TALKER_GID
    assert ros2.subscriber_token(ep) == TALKER_TOKEN.replace("/MP/", "/MS/")
    assert ros2.node_token(0, "6eeb7dddf6026d46786c8f11706568af", 0, "/", "talker") == \
        "@ros2_lv/0/6eeb7dddf6026d46786c8f11706568af/0/0/NN/%/%/talker"
    assert ros2.node_token(0, "z", 3, "/meshdmp", "bridge") == "@ros2_lv/0/z/3/3/NN/%/%meshdmp/bridge"


def test_attachment_is_what_zenohs_ext_serializer_writes():
    gid = bytes(range(16))
    for seq, ts in ((1, 0), (42, 1_766_000_000_123_456_789), (2**40, 2**62)):
        att = ros2.attachment(seq, ts, gid)
        assert len(att) == 33
        assert att == z_serialize((Int64(seq), Int64(ts), gid)).to_bytes()
        assert ros2.decode_attachment(att) == (seq, ts, gid)
    with pytest.raises(ProtocolError, match="16 bytes"):
        ros2.attachment(1, 1, b"short")
    with pytest.raises(ProtocolError, match="33 bytes"):
        ros2.decode_attachment(b"\x00" * 17)


def test_cdr_payloads_round_trip_with_the_encapsulation_header():
    stamp = 1_766_000_000_123_456_789
    msg = ros2.pose_stamped(stamp, "lbr_iiwa_link_0", [0.1, -0.2, 0.3], [0.0, 0.0, 0.6, 0.8])
    data = ros2.serialize(msg, ros2.POSE_STAMPED)
    assert data[:4] == b"\x00\x01\x00\x00"  # CDR, little endian
    back = ros2.deserialize(data, ros2.POSE_STAMPED)
    assert (back.header.stamp.sec, back.header.stamp.nanosec) == divmod(stamp, 10**9)
    assert back.header.frame_id == "lbr_iiwa_link_0"
    p, q = back.pose.position, back.pose.orientation
    assert [p.x, p.y, p.z, q.x, q.y, q.z, q.w] == [0.1, -0.2, 0.3, 0.0, 0.0, 0.6, 0.8]
    tw = ros2.deserialize(ros2.serialize(ros2.twist_stamped(stamp, "b", [1, 2, 3], [4, 5, 6]),
                                         ros2.TWIST_STAMPED), ros2.TWIST_STAMPED)
    assert [tw.twist.linear.z, tw.twist.angular.x] == [3.0, 4.0]
    st = ros2.deserialize(ros2.serialize(
        ros2.diagnostic_status("error", "meshdmp/r1/bridge", "done: stall", "r1", {"played": 5}),
        ros2.DIAGNOSTIC_STATUS), ros2.DIAGNOSTIC_STATUS)
    assert st.level == 2 and st.values[0].key == "played" and st.values[0].value == "5"
    with pytest.raises(ProtocolError, match="not a CDR"):
        ros2.deserialize(data[:20], ros2.POSE_STAMPED)


@pytest.mark.parametrize("bad", ["", "/", "chatter", "/a//b", "/a/", "/1a", "/a-b", "/a b"])
def test_bad_topic_names_are_refused_saying_why(bad):
    with pytest.raises(ProtocolError, match="fully qualified"):
        ros2.check_topic(bad)


def test_part_frame_to_base_frame_and_back():
    from meshdmp.client.robot import Pose
    from meshdmp.client.ros2 import to_base_frame, to_part_frame
    from meshdmp.rotations import quat_angle

    rng = np.random.default_rng(2235)
    q = rng.normal(size=4)
    part = Pose.of([0.7, -0.1, 0.2], q)
    p, o = rng.normal(size=3), rng.normal(size=4)
    o /= np.linalg.norm(o)
    pb, ob = to_base_frame(part, p, o)
    from meshdmp.rotations import quat_to_matrix_many

    np.testing.assert_allclose(pb, quat_to_matrix_many(part.orientation) @ p + part.position,
                               atol=1e-14)
    p2, o2 = to_part_frame(part, pb, ob)
    np.testing.assert_allclose(p2, p, atol=1e-14)
    assert quat_angle(o2, o) < 1e-12


def test_the_reusing_encoder_writes_what_serialize_writes():
    rng = np.random.default_rng(7)
    enc = ros2.Encoder(ros2.pose_stamped(0, "base", (0, 0, 0), (0, 0, 0, 1)), ros2.POSE_STAMPED)
    tw = ros2.Encoder(ros2.twist_stamped(0, "base", (0, 0, 0), (0, 0, 0)), ros2.TWIST_STAMPED)
    for _ in range(5):
        stamp = int(rng.integers(0, 2**31 * 10**9))
        p, q, w = rng.normal(size=3), rng.normal(size=4), rng.normal(size=3)
        assert enc.pose(stamp, p, q) == ros2.serialize(ros2.pose_stamped(stamp, "base", p, q),
                                                       ros2.POSE_STAMPED)
        assert tw.twist(stamp, p, w) == ros2.serialize(ros2.twist_stamped(stamp, "base", p, w),
                                                       ros2.TWIST_STAMPED)
    enc.message.header.frame_id = "a_longer_frame_name"  # a new size: a new buffer
    assert ros2.deserialize(enc.encode(), ros2.POSE_STAMPED).header.frame_id == "a_longer_frame_name"
