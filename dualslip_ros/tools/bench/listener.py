"""The node benchmark's listener: receive times of ``intent`` and ``actuation``, and ``diagnostics``.

It stands in for the exoskeleton's controller: it reads the stamps from the raw bytes and keeps the
diagnostics key/values, from which the node's callback cost and received counts are read.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistWithCovarianceStamped
from rclpy.context import Context
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import JointState

from dualslip_ros.node.conversions import stamp_ns


# ------------------------------------------------------------------------------------------------ listener
class Listener:
    """Receive times of intent/actuation (by stamp) and the diagnostics key/values, in this process."""

    def __init__(self, context: Context) -> None:
        self.node = Node("bench_listener", context=context)
        self.intent: list[tuple[int, int]] = []  # (stamp ns, receive ns)
        self.actuation: list[tuple[int, int]] = []
        self.diagnostics: list[tuple[int, dict[str, str]]] = []  # (stamp ns, key/values)
        reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        # Raw subscriptions that read only the stamp: this process stands in for the exoskeleton's
        # controller, and converting 1000 JointStates a second to Python objects would make it the
        # busiest process on the machine, delaying its own receive times (what the latency is).
        self.node.create_subscription(
            TwistWithCovarianceStamped, "intent", self._stamped(self.intent), reliable, raw=True
        )
        # best effort: a listener that falls behind must drop, not slow the node down
        self.node.create_subscription(
            JointState, "actuation", self._stamped(self.actuation), qos_profile_sensor_data, raw=True
        )
        self.node.create_subscription(DiagnosticArray, "diagnostics", self._on_diag, reliable)

    @staticmethod
    def _stamped(store: list[tuple[int, int]]) -> Callable[[bytes], None]:
        def record(data: bytes) -> None:
            now = time.time_ns()
            store.append((stamp_ns(data), now))

        return record

    def _on_diag(self, msg: DiagnosticArray) -> None:
        s = msg.header.stamp
        stamp = s.sec * 1_000_000_000 + s.nanosec  # the node's clock when it wrote them, not when they came
        for status in msg.status:
            if "intent" in status.name:
                self.diagnostics.append((stamp, {kv.key: kv.value for kv in status.values}))


def _number(text: str | None) -> float:
    try:
        return float(text) if text is not None else math.nan
    except ValueError:
        return math.nan


def diagnostics_callback_cost(
    diags: list[tuple[int, dict[str, str]]], start_ns: int, end_ns: int
) -> tuple[float, float]:
    """Callback-count-weighted mean and the max of the node's per-period callback cost (us) in the window."""
    total = count = 0.0
    worst = math.nan
    for t, kv in diags:
        n, mean, peak = (
            _number(kv.get(k)) for k in ("callbacks in period", "callback mean [us]", "callback max [us]")
        )
        if start_ns <= t <= end_ns and n > 0 and math.isfinite(mean):
            total, count = total + n * mean, count + n
            worst = peak if not math.isfinite(worst) else max(worst, peak)
    return (total / count if count else math.nan), worst


def received_counts(diags: list[tuple[int, dict[str, str]]]) -> tuple[float, float, float]:
    """The node's last reported samples received on (com, grf/left, grf/right)."""
    if not diags:
        return math.nan, math.nan, math.nan
    parts = diags[-1][1].get("samples received (com, grf/left, grf/right)", "").split(",")
    values = [_number(p.strip()) for p in parts] + [math.nan] * 3
    return values[0], values[1], values[2]
