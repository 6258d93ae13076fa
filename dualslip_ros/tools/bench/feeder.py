"""The node benchmark's feeder process: a saved walk published on ``com``, ``grf/left``, ``grf/right``.

Publishing 3 kHz from Python is CPU-heavy on its own, so the feeder gets its own process and GIL
(``python -m dualslip_ros.tools.bench.feeder WALK OUT --domain D``). Its header stamps are the walk's
sample times moved onto the current wall time; what it did is saved to ``OUT`` (:class:`FeedResult`).
"""

from __future__ import annotations

import argparse
import gc
import pathlib
import sys
import time
from dataclasses import dataclass

import numpy as np

from dualslip_ros.bags.walk_synthesis import SynthesisedWalk

START_TIMEOUT_S = 90.0  # s: the node's first start may compile numba kernels


# ------------------------------------------------------------------------------------------------ feeder
@dataclass(frozen=True)
class FeedResult:
    """What the feeder did: stamps and publish wall times (CLOCK_REALTIME ns) of the com samples."""

    com_stamp_ns: np.ndarray
    com_publish_ns: np.ndarray
    late_ns: np.ndarray  # publish time minus due time, per instant
    start_ns: int
    end_ns: int
    sent_per_stream: int


def save_walk(walk: SynthesisedWalk, rate_hz: float, duration_s: float, path: pathlib.Path) -> None:
    """The part of ``walk`` that covers ``duration_s``, as the feeder reads it (stamp offsets in ns)."""
    t = walk.t
    n = min(t.size, int(duration_s * rate_hz) + 1)
    offsets = np.round((t[:n] - t[0]) * 1e9).astype(np.int64)
    np.savez(
        path,
        offset_ns=offsets,
        pos=walk.com_position[:n],
        vel=walk.com_velocity[:n],
        left=walk.grf_left[:n],
        right=walk.grf_right[:n],
    )


def feed(walk_path: pathlib.Path, out_path: pathlib.Path, domain_id: int, frame: str = "odom") -> int:
    """Feeder subprocess: publish the saved walk on com, grf/left, grf/right on schedule; save FeedResult.

    Samples are due at ``base + offset``; the loop sleeps until the next one is due and then publishes every
    sample that is due (so a late wake-up costs latency, not samples). Returns a process exit code.
    """
    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from nav_msgs.msg import Odometry
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.serialization import serialize_message

    from dualslip_ros.node.conversions import set_stamp

    data = np.load(walk_path)
    offsets = data["offset_ns"].tolist()
    pos, vel = data["pos"].tolist(), data["vel"].tolist()
    left, right = data["left"].tolist(), data["right"].tolist()
    context = rclpy.context.Context()
    rclpy.init(context=context, domain_id=domain_id)
    try:
        node = rclpy.create_node("bench_feeder", context=context)
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        pub_com = node.create_publisher(Odometry, "com", qos)
        pub_l = node.create_publisher(WrenchStamped, "grf/left", qos)
        pub_r = node.create_publisher(WrenchStamped, "grf/right", qos)
        deadline = time.monotonic() + START_TIMEOUT_S
        while min(p.get_subscription_count() for p in (pub_com, pub_l, pub_r)) < 1:
            if time.monotonic() > deadline:
                print("feeder: the node's subscriptions never matched", file=sys.stderr)
                return 3
            time.sleep(0.05)
        time.sleep(0.3)  # let the matches settle both ways before the first sample
        # Serialised once, before the clock starts: a sensor driver does not pay for Python message objects,
        # and the feeder's CPU would otherwise compete with the node on two cores. Per sample only the
        # stamp is written into the bytes.
        com, grf_l, grf_r = Odometry(), WrenchStamped(), WrenchStamped()
        com.header.frame_id = com.child_frame_id = grf_l.header.frame_id = grf_r.header.frame_id = frame
        p, v, fl, fr = com.pose.pose.position, com.twist.twist.linear, grf_l.wrench.force, grf_r.wrench.force
        n = len(offsets)
        raw: list[tuple[bytearray, bytearray, bytearray]] = []
        for i in range(n):
            fl.x, fl.y, fl.z = left[i]
            fr.x, fr.y, fr.z = right[i]
            p.x, p.y, p.z = pos[i]
            v.x, v.y, v.z = vel[i]
            raw.append(
                (
                    bytearray(serialize_message(grf_l)),
                    bytearray(serialize_message(grf_r)),
                    bytearray(serialize_message(com)),
                )
            )
        if any(b[:2] != b"\x00\x01" for b in raw[0]):
            print("feeder: rclpy did not write little-endian CDR", file=sys.stderr)
            return 4
        stamps, published, late = [0] * n, [0] * n, [0] * n
        # The loop makes no reference cycles: without the collector, a full pass over the 3 n buffers
        # cannot hold up a sample by tens of ms.
        gc.collect()
        gc.freeze()
        gc.disable()
        now_ns = time.time_ns
        base = now_ns() + 50_000_000
        i = 0
        while i < n:
            now = now_ns()
            due = base + offsets[i]
            if due > now:
                time.sleep((due - now) * 1e-9)
                continue
            while i < n and base + offsets[i] <= now:
                stamp = base + offsets[i]
                sec, nsec = divmod(stamp, 1_000_000_000)
                b_l, b_r, b_com = raw[i]
                for b in raw[i]:
                    set_stamp(b, sec, nsec)
                pub_l.publish(bytes(b_l))
                pub_r.publish(bytes(b_r))
                published[i] = now_ns()  # the com sample is the one an intent or actuation is stamped with
                pub_com.publish(bytes(b_com))
                stamps[i], late[i] = stamp, published[i] - stamp
                i += 1
        end = now_ns()
        gc.enable()
        np.savez(
            out_path,
            com_stamp_ns=np.array(stamps, np.int64),
            com_publish_ns=np.array(published, np.int64),
            late_ns=np.array(late, np.int64),
            start_ns=base,
            end_ns=end,
            sent=n,
        )
        time.sleep(0.2)  # keep the writers alive while the last samples leave
        node.destroy_node()
    finally:
        context.try_shutdown()
    return 0


def load_feed(path: pathlib.Path) -> FeedResult:
    d = np.load(path)
    return FeedResult(
        d["com_stamp_ns"],
        d["com_publish_ns"],
        d["late_ns"],
        int(d["start_ns"]),
        int(d["end_ns"]),
        int(d["sent"]),
    )


def main(argv: list[str] | None = None) -> int:
    """``WALK OUT --domain D``: the feeder process that :func:`~.node.run_node_benchmark` starts."""
    parser = argparse.ArgumentParser(prog="bench_feeder", description=__doc__.split("\n", 1)[0])
    parser.add_argument("walk", type=pathlib.Path, help="walk saved by save_walk (.npz)")
    parser.add_argument("out", type=pathlib.Path, help="where the FeedResult goes (.npz)")
    parser.add_argument("--domain", type=int, required=True, help="ROS_DOMAIN_ID of the run")
    args = parser.parse_args(argv)
    return feed(args.walk, args.out, args.domain)


if __name__ == "__main__":
    sys.exit(main())
