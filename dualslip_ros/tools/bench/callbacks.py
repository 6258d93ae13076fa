"""The node's per-sample callback cost, in process and in real time: what a sample waits for in the node.

:func:`node_callback_cost` builds an :class:`~dualslip_ros.node.intent_node.IntentNode` in this process
(its publishers live, nobody listening) and calls its three subscription callbacks directly with the
serialised messages of a synthesised 1 kHz walk, paced to the walk's own clock as DDS would deliver them,
so that a step's match (on the estimator's worker thread) runs while the next samples arrive. Each
callback is timed with ``perf_counter_ns``: decoding, estimation, actuation and its publish are included,
DDS transport and the executor are not. Callbacks that start while a step is being matched (from the
completing sample's callback entry to its intent's publish) are also reported alone.

Run as a script (``python PATH/callbacks.py OUT.json``) it imports ``dualslip_ros`` from
``PYTHONPATH``: the node benchmark's ``--against TREE`` times another source tree's node with it.
"""

from __future__ import annotations

import importlib
import json
import sys
import time

import numpy as np

DEFAULT_SECONDS = 10.0  # s of the walk fed (30 000 callbacks at 1 kHz)


def _summary(values: list[int]) -> tuple[float, float, float]:
    a = np.asarray(values, dtype=np.float64) * 1e-3  # us
    if a.size == 0:
        return float("nan"), float("nan"), float("nan")
    return float(a.mean()), float(np.percentile(a, 99.0)), float(a.max())


def node_callback_cost(seconds: float, rate_hz: float, domain_id: int) -> dict[str, float]:
    """Callback cost (us) over ``seconds`` of a ``rate_hz`` walk fed in real time (module docstring)."""
    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message

    from dualslip_ros.node import spin
    from dualslip_ros.node.intent_node import IntentNode

    try:
        bench_estimator = importlib.import_module("dualslip_ros.tools.bench.estimator")
    except ImportError:  # a source tree whose benchmarks lie flat in tools/ (bench_estimator.py)
        bench_estimator = importlib.import_module("dualslip_ros.tools.bench_estimator")
    make_walk = bench_estimator.make_walk

    # as the node process runs (node/spin.py), where that tree sets it
    sys.setswitchinterval(getattr(spin, "SWITCH_INTERVAL_S", sys.getswitchinterval()))
    walk = make_walk(seconds, rate_hz)
    rclpy.logging.set_logger_level("intent_node", rclpy.logging.LoggingSeverity.WARN)  # no start-up banner
    context = rclpy.context.Context()
    rclpy.init(context=context, domain_id=domain_id)
    intents: list[tuple[int, int]] = []  # (completing callback's entry, publish) perf_counter_ns
    try:
        node = IntentNode(
            context=context, on_intent=lambda _s, t0: intents.append((t0, time.perf_counter_ns()))
        )
        callbacks = {s.topic_name.lstrip("/"): s.callback for s in node.subscriptions}
        on_com, on_left, on_right = callbacks["com"], callbacks["grf/left"], callbacks["grf/right"]
        com, grf_l, grf_r = Odometry(), WrenchStamped(), WrenchStamped()
        com.header.frame_id = com.child_frame_id = grf_l.header.frame_id = grf_r.header.frame_id = "odom"
        n = min(int(seconds * rate_hz), walk.t.size)
        t = walk.t[:n].tolist()
        pos, vel = walk.com_position[:n].tolist(), walk.com_velocity[:n].tolist()
        left, right = walk.grf_left[:n].tolist(), walk.grf_right[:n].tolist()
        feed = []
        for i in range(n):  # serialised before the clock starts, as the node's raw subscriptions get them
            sec, nsec = divmod(round(t[i] * 1e9), 1_000_000_000)
            for h in (grf_l.header.stamp, grf_r.header.stamp, com.header.stamp):
                h.sec, h.nanosec = sec, nsec
            grf_l.wrench.force.x, grf_l.wrench.force.y, grf_l.wrench.force.z = left[i]
            grf_r.wrench.force.x, grf_r.wrench.force.y, grf_r.wrench.force.z = right[i]
            com.pose.pose.position.x, com.pose.pose.position.y, com.pose.pose.position.z = pos[i]
            com.twist.twist.linear.x, com.twist.twist.linear.y, com.twist.twist.linear.z = vel[i]
            feed.append((serialize_message(grf_l), serialize_message(grf_r), serialize_message(com)))
        clock = time.perf_counter_ns
        calls: list[tuple[int, int]] = []  # (entry, duration) ns
        start = clock()
        for i, (data_l, data_r, data_c) in enumerate(feed):
            due = start + round((t[i] - t[0]) * 1e9)
            while (wait := due - clock()) > 0:
                time.sleep(wait * 1e-9)
            for callback, data in ((on_left, data_l), (on_right, data_r), (on_com, data_c)):
                a = clock()
                callback(data)
                calls.append((a, clock() - a))
        flush = getattr(node, "flush", None)
        if flush is not None:
            flush(5.0)
        node.destroy_node()
    finally:
        context.try_shutdown()
    entries = np.array([c[0] for c in calls], np.int64)
    durations = [c[1] for c in calls]
    # the completing sample's callback: the one whose span holds the entry time the node recorded
    at = np.searchsorted(entries, [t0 for t0, _ in intents], side="right") - 1
    step = [durations[k] for k in at.tolist() if k >= 0]
    during = np.zeros(entries.size, bool)
    for t0, done in intents:  # callbacks that began while a step was being matched
        during |= (entries > t0) & (entries <= done)
    mean, p99, worst = _summary(durations)
    step_mean, _, step_max = _summary(step)
    _, during_p99, during_max = _summary([d for d, m in zip(durations, during) if m])
    lat_mean, lat_p99, lat_max = _summary([done - t0 for t0, done in intents])
    return {
        "inprocess_intent_latency_mean_us": lat_mean,
        "inprocess_intent_latency_p99_us": lat_p99,
        "inprocess_intent_latency_max_us": lat_max,
        "node_callback_mean_us": mean,
        "node_callback_p99_us": p99,
        "node_callback_max_us": worst,
        "node_step_callback_mean_us": step_mean,
        "node_step_callback_max_us": step_max,
        "node_callback_during_match_p99_us": during_p99,
        "node_callback_during_match_max_us": during_max,
        "node_callbacks_during_match": float(during.sum()),
    }


def main(argv: list[str] | None = None) -> int:
    """``OUT.json [SECONDS RATE_HZ DOMAIN]``: write :func:`node_callback_cost` as JSON."""
    args = sys.argv[1:] if argv is None else argv
    if not args:
        print("usage: callbacks.py OUT.json [SECONDS RATE_HZ DOMAIN]", file=sys.stderr)
        return 2
    seconds = float(args[1]) if len(args) > 1 else DEFAULT_SECONDS
    rate = float(args[2]) if len(args) > 2 else 1000.0
    domain = int(args[3]) if len(args) > 3 else 93
    with open(args[0], "w", encoding="ascii") as out:
        json.dump(node_callback_cost(seconds, rate, domain), out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
