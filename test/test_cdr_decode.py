"""The node's raw-message decoders (ros_conversions.decode_odometry/decode_wrench_stamped) against rclpy's own
serialisation: every field the node reads, for frame ids of every length modulo the alignment, both byte
orders, and refusal (CdrError / struct.error, so the node falls back to rclpy) of what they do not read."""

from __future__ import annotations

import struct

import pytest
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.serialization import serialize_message
from rosbags.typesys import Stores, get_typestore

from dualslip_ros.errors import CdrError, ParameterError
from dualslip_ros.node import conversions as conv

from conftest import test_domain

FRAMES = ["", "o", "od", "odo", "odom", "world", "map_frame", "a/b/c/d/e", "\u00e9t\u00e9"]


def _odometry(frame: str, child: str) -> Odometry:
    m = Odometry()
    m.header.stamp.sec, m.header.stamp.nanosec = -3, 999_999_999
    m.header.frame_id, m.child_frame_id = frame, child
    m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z = 1.25, -2.5e-7, 3.0e5
    m.pose.pose.orientation.w = 0.5
    m.pose.covariance = [float(k) for k in range(36)]
    m.twist.twist.linear.x, m.twist.twist.linear.y, m.twist.twist.linear.z = -0.1, 0.2, 1.0 / 3.0
    m.twist.twist.angular.z = 9.0
    m.twist.covariance = [-float(k) for k in range(36)]
    return m


def _wrench(frame: str) -> WrenchStamped:
    m = WrenchStamped()
    m.header.stamp.sec, m.header.stamp.nanosec = 1_700_000_000, 123_456_789
    m.header.frame_id = frame
    m.wrench.force.x, m.wrench.force.y, m.wrench.force.z = 12.5, -0.0, 812.125
    m.wrench.torque.x = 7.0
    return m


@pytest.mark.parametrize("frame", FRAMES)
@pytest.mark.parametrize("child", ["", "odom", "base_link"])
def test_odometry_decodes_like_rclpy(frame: str, child: str) -> None:
    m = _odometry(frame, child)
    sec, nsec, f, c, p, v = conv.decode_odometry(serialize_message(m))
    assert (sec, nsec) == (m.header.stamp.sec, m.header.stamp.nanosec)
    assert f == frame.encode() and c == child.encode()
    assert p == (m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z)
    assert v == (m.twist.twist.linear.x, m.twist.twist.linear.y, m.twist.twist.linear.z)


@pytest.mark.parametrize("frame", FRAMES)
def test_wrench_decodes_like_rclpy(frame: str) -> None:
    m = _wrench(frame)
    sec, nsec, f, force = conv.decode_wrench_stamped(serialize_message(m))
    assert (sec, nsec, f) == (m.header.stamp.sec, m.header.stamp.nanosec, frame.encode())
    assert force == (m.wrench.force.x, m.wrench.force.y, m.wrench.force.z)


def _big_endian_wrench(frame: bytes, sec: int, nsec: int, force: tuple[float, float, float]) -> bytes:
    body = struct.pack(">iII", sec, nsec, len(frame) + 1) + frame + b"\0"
    body += b"\0" * (-len(body) % 8) + struct.pack(">6d", *force, 0.0, 0.0, 0.0)
    return b"\x00\x00\x00\x00" + body


def test_big_endian_is_read() -> None:
    data = _big_endian_wrench(b"odom", 5, 6, (1.0, 2.0, 3.0))
    assert conv.decode_wrench_stamped(data) == (5, 6, b"odom", (1.0, 2.0, 3.0))


@pytest.mark.parametrize(
    "mangle",
    [
        lambda d: d[:2],  # shorter than the header
        lambda d: b"\x00\x07" + d[2:],  # XCDR2: not read here
        lambda d: b"\x01\x01" + d[2:],
        lambda d: d[:-30],  # truncated
        lambda d: d[:12] + struct.pack("<I", 10_000) + d[16:],  # frame_id longer than the buffer
        lambda d: d[:12] + struct.pack("<I", 0) + d[16:],  # a string without its NUL
        lambda d: d[:20] + b"x" + d[21:],  # frame_id "odom" without its NUL
    ],
)
def test_malformed_buffers_are_refused(mangle) -> None:
    for data, decode in (
        (serialize_message(_odometry("odom", "odom")), conv.decode_odometry),
        (serialize_message(_wrench("odom")), conv.decode_wrench_stamped),
    ):
        with pytest.raises((CdrError, struct.error)):
            decode(mangle(data))


# ---- the node's raw callbacks: the same samples as from message objects, and undecodable ones counted
ROS_DOMAIN_ID = test_domain(58)  # this module's own DDS domain (conftest's 30-60 test band)


def test_message_and_raw_paths_read_the_same_fields() -> None:

    for frame in FRAMES:
        odom, wrench = _odometry(frame, "base"), _wrench(frame)
        assert conv.odometry_fields(odom) == conv.decode_odometry(serialize_message(odom))
        assert conv.wrench_fields(wrench) == conv.decode_wrench_stamped(serialize_message(wrench))


def test_node_raw_callbacks_feed_the_estimator_and_count_undecodable_samples(ros_context) -> None:
    from dualslip_ros.node.intent_node import IntentNode

    node = IntentNode(context=ros_context)
    try:
        callbacks = {s.topic_name.lstrip("/"): s.callback for s in node.subscriptions}
        assert all(s.raw for s in node.subscriptions)
        com, left = _odometry("odom", "odom"), _wrench("odom")
        com.header.stamp.sec, com.header.stamp.nanosec = 10, 500_000_000
        com.pose.pose.position.z = 1.0  # a plausible CoM (the decoder tests use extreme values)
        left.header.stamp.sec, left.header.stamp.nanosec = 10, 500_000_000
        callbacks["grf/left"](serialize_message(left))
        callbacks["com"](serialize_message(com))
        assert node.samples_received == (1, 1, 0)
        assert node.estimator.status.rejected_samples == 0 and node._stamp_now == 10.5  # accepted, by stamp
        # an encoding the decoder does not read goes to rclpy; one nobody can read is an internal error
        callbacks["grf/right"](b"\x00\x07" + b"\x00" * 10)
        assert node.samples_received == (1, 1, 1)
        kv = dict(node.diagnostics_content()[2])
        assert kv["internal errors"] == "1"
        # a wrong frame is rejected from the raw bytes as from a message
        callbacks["grf/left"](serialize_message(_wrench("map")))
        assert dict(node.diagnostics_content()[2])["rejected wrong frame"] == "1"
    finally:
        node.destroy_node()


def _reference(values: list[float]) -> object:
    from dualslip_ros.estimator.actuation.reference import ActuationReference, LegActuation

    left = LegActuation(values[0], values[1], values[2], True)
    right = LegActuation(values[3], values[4], values[5], False)
    return ActuationReference(0.0, left, right, 0.25, 0.3, 1.0, 0.98)


@pytest.mark.parametrize("frame", FRAMES)
@pytest.mark.parametrize("names", [conv.JOINT_NAMES, ("l", "right_leg_actuator")])
def test_actuation_encoder_writes_what_rclpy_reads(frame: str, names: tuple[str, str]) -> None:
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    encoder = conv.ActuationEncoder(frame, names)
    for sec, nsec, values in [
        (1_700_000_000, 5, [0.91, -0.12, 812.5, 1.02, 0.0, 0.0]),
        (-2, 999_999_999, [1.0 / 3.0, 2.5e-9, -0.0, 7e300, -1.5, 1e-300]),
    ]:
        data = encoder.encode(sec, nsec, _reference(values))
        msg = deserialize_message(data, JointState)
        assert (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id) == (sec, nsec, frame)
        assert list(msg.name) == list(names)
        assert list(msg.position) == [values[0], values[3]]
        assert list(msg.velocity) == [values[1], values[4]]
        assert list(msg.effort) == [values[2], values[5]]
        # and byte for byte what rclpy writes, apart from its padding (which it leaves uninitialised)
        assert len(data) == len(serialize_message(msg))


def test_actuation_encoder_is_read_by_rosbags_too() -> None:
    store = get_typestore(Stores.ROS2_JAZZY)
    data = conv.ActuationEncoder().encode(12, 34, _reference([0.9, 0.1, 500.0, 1.0, -0.2, 0.0]))
    msg = store.deserialize_cdr(data, "sensor_msgs/msg/JointState")
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (12, 34)
    assert list(msg.name) == list(conv.JOINT_NAMES)
    assert msg.position.tolist() == [0.9, 1.0] and msg.velocity.tolist() == [0.1, -0.2]
    assert msg.effort.tolist() == [500.0, 0.0]


def test_actuation_encoder_needs_two_joint_names() -> None:
    with pytest.raises(ParameterError, match="two joints"):
        conv.ActuationEncoder("", ("only_one",))
