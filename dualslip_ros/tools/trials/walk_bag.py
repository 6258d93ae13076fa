"""Lab walks to rosbag2 bags and bags back to the estimator's streams: the ROS edge of ``import_walk`` and
``estimate``.

:func:`write_lab_bag` writes a :class:`~dualslip_ros.lab.recording.LabWalk` with the interface's topics:
``/com`` (nav_msgs/Odometry: ``pose.pose.position``, ``twist.twist.linear``, frame and child frame the
world frame) and ``/grf/left``, ``/grf/right`` (geometry_msgs/WrenchStamped: ``wrench.force``, the force
on the body; torque 0), in stamp order (a stamp's GRF before its CoM), stamped with the sample times
rounded to the nanosecond, and the walk's provenance as the bag's ``dualslip_ros`` metadata.

:func:`read_bag_walk` reads a bag's three inputs (the node's CDR decoders, rclpy's deserialisation where
they do not apply) with the node's stamps, ``sec + nanosec 1e-9``; samples in another frame than the world
frame are left out and counted, as the node rejects them; ``/truth/intent`` where the bag has it.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from rclpy.serialization import deserialize_message

from dualslip_ros.bags.rosbag_io import BagWriter, bag_info, read_serialized
from dualslip_ros.errors import BagError, CdrError
from dualslip_ros.estimator.feed import COM, LEFT, SampleStreams
from dualslip_ros.lab.recording import LabWalk
from dualslip_ros.node import conversions as conv
from dualslip_ros.tools.demo_summary import TRUTH_TOPIC, Truth

INPUTS = ("/com", "/grf/left", "/grf/right")


def _stamp(msg: object, ns: int) -> None:
    stamp = msg.header.stamp  # type: ignore[attr-defined]
    stamp.sec, stamp.nanosec = divmod(ns, 1_000_000_000)


def write_lab_bag(path: Path, walk: LabWalk, metadata: Mapping[str, str], frame: str = "odom") -> int:
    """Write ``walk`` to the bag ``path`` (module docstring), atomically; returns the number of messages."""
    from geometry_msgs.msg import WrenchStamped
    from nav_msgs.msg import Odometry

    streams = SampleStreams(
        com_time=walk.com_time,
        com_position=walk.com_position,
        com_velocity=walk.com_velocity,
        left_time=walk.grf_time,
        left_force=walk.grf_left,
        right_time=walk.grf_time,
        right_force=walk.grf_right,
    )
    kinds, indices = streams.order()
    forces = (walk.grf_left, walk.grf_right)
    topics = ("/grf/left", "/grf/right")
    with BagWriter(path, dict(metadata)) as bag:
        for kind, i in zip(kinds.tolist(), indices.tolist()):
            if kind == COM:
                ns = round(float(walk.com_time[i]) * 1e9)
                odom = Odometry()
                _stamp(odom, ns)
                odom.header.frame_id = frame
                odom.child_frame_id = frame
                p, v = walk.com_position[i], walk.com_velocity[i]
                pos, lin = odom.pose.pose.position, odom.twist.twist.linear
                pos.x, pos.y, pos.z = float(p[0]), float(p[1]), float(p[2])
                lin.x, lin.y, lin.z = float(v[0]), float(v[1]), float(v[2])
                odom.pose.pose.orientation.w = 1.0
                bag.write("/com", odom, ns)
            else:
                ns = round(float(walk.grf_time[i]) * 1e9)
                wrench = WrenchStamped()
                _stamp(wrench, ns)
                wrench.header.frame_id = frame
                f = forces[kind - LEFT][i]
                force = wrench.wrench.force
                force.x, force.y, force.z = float(f[0]), float(f[1]), float(f[2])
                bag.write(topics[kind - LEFT], wrench, ns)
        return bag.message_count


@dataclass(frozen=True)
class BagWalk:
    """A bag's inputs as streams, its truth (None without ``/truth/intent``), its ``dualslip_ros``
    metadata and the samples left out for their frame."""

    streams: SampleStreams
    truth: Truth | None
    metadata: dict[str, str]
    wrong_frame: int


def read_bag_walk(path: Path, world_frame: str = "odom") -> BagWalk:
    """The bag ``path``'s walk (module docstring); BagError if it has no inputs."""
    from geometry_msgs.msg import TwistWithCovarianceStamped, WrenchStamped
    from nav_msgs.msg import Odometry

    frame_b = world_frame.encode()
    com: list[tuple[float, tuple[float, float, float], tuple[float, float, float]]] = []
    grf: dict[str, list[tuple[float, tuple[float, float, float]]]] = {"/grf/left": [], "/grf/right": []}
    truth: list[tuple[float, float, float]] = []
    wrong = 0
    for item in read_serialized(path, (*INPUTS, TRUTH_TOPIC)):
        data = item.data
        if item.topic == "/com":
            try:
                sec, nsec, frame, child, p, v = conv.decode_odometry(data)
            except (CdrError, struct.error):
                sec, nsec, frame, child, p, v = conv.odometry_fields(deserialize_message(data, Odometry))
            if frame != frame_b or (child and child != frame_b):
                wrong += 1
                continue
            com.append((sec + nsec * 1e-9, p, v))
        elif item.topic == TRUTH_TOPIC:
            msg = deserialize_message(data, TwistWithCovarianceStamped)
            lin = msg.twist.twist.linear
            stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
            truth.append((stamp, math.hypot(lin.x, lin.z), math.atan2(lin.z, lin.x)))
        else:
            try:
                sec, nsec, frame, force = conv.decode_wrench_stamped(data)
            except (CdrError, struct.error):
                sec, nsec, frame, force = conv.wrench_fields(deserialize_message(data, WrenchStamped))
            if frame != frame_b:
                wrong += 1
                continue
            grf[item.topic].append((sec + nsec * 1e-9, force))
    if not com or not grf["/grf/left"] or not grf["/grf/right"]:
        counts = f"/com {len(com)}, /grf/left {len(grf['/grf/left'])}, /grf/right {len(grf['/grf/right'])}"
        extra = f"; {wrong} samples in another frame than {world_frame!r}" if wrong else ""
        raise BagError(f"{path}: the bag lacks the walk's inputs ({counts} samples{extra})")

    def arrays(rows: list[tuple[float, tuple[float, float, float]]]) -> tuple[np.ndarray, np.ndarray]:
        return np.array([r[0] for r in rows]), np.array([r[1] for r in rows], dtype=np.float64)

    lt, lf = arrays(grf["/grf/left"])
    rt, rf = arrays(grf["/grf/right"])
    streams = SampleStreams(
        com_time=np.array([r[0] for r in com]),
        com_position=np.array([r[1] for r in com], dtype=np.float64),
        com_velocity=np.array([r[2] for r in com], dtype=np.float64),
        left_time=lt,
        left_force=lf,
        right_time=rt,
        right_force=rf,
    )
    got_truth = None
    if truth:
        truth.sort()
        t = np.array(truth)
        got_truth = Truth(t[:, 0], t[:, 1], t[:, 2])
    metadata = dict(bag_info(path).metadata.get("dualslip_ros", {}))
    return BagWalk(streams, got_truth, metadata, wrong)
