"""What the node publishes: ``intent``, ``actuation``, ``actuation/preview`` and ``diagnostics``.

:class:`NodeOutputs` creates the four publishers on the node and turns what the estimator returns into their
messages (:mod:`.conversions`); the node decides when. ``actuation`` goes out as CDR bytes laid out once
(:class:`~.conversions.ActuationEncoder`), the others as message objects.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistWithCovarianceStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from dualslip_ros.estimator.intent_estimator import ActuationReference, IntentEstimate, WearerScaling
from dualslip_ros.library.gait_library import GaitLibrary
from dualslip_ros.node import conversions as conv

IntentHook = Callable[[int, int], None]
"""Called after each ``intent`` publish with the stamp (ns) of the sample that completed the step and the
``time.perf_counter_ns()`` at the entry of that sample's callback (the benchmark's latency probe)."""


class NodeOutputs:
    """The node's four publishers (queue depth 10 each) and the messages they carry."""

    def __init__(self, node: Node, on_intent: IntentHook | None = None) -> None:
        self._intent = node.create_publisher(TwistWithCovarianceStamped, "intent", 10)
        self._actuation = node.create_publisher(JointState, "actuation", 10)
        self._preview = node.create_publisher(JointTrajectory, "actuation/preview", 10)
        self._diagnostics = node.create_publisher(DiagnosticArray, "diagnostics", 10)
        self._encoder = conv.ActuationEncoder()
        self._on_intent = on_intent

    def intent(self, estimate: IntentEstimate, frame: str, sec: int, nanosec: int, entry_ns: int) -> Time:
        """Publish ``estimate`` stamped ``sec.nanosec`` in ``frame``, then call the intent hook with the
        completing sample's callback entry ``entry_ns``; returns the stamp."""
        stamp = Time(sec=sec, nanosec=nanosec)
        self._intent.publish(conv.intent_message(estimate, frame, stamp))
        if self._on_intent is not None:
            self._on_intent(sec * 1_000_000_000 + nanosec, entry_ns)
        return stamp

    def actuation(self, sec: int, nanosec: int, reference: ActuationReference) -> None:
        """Publish ``reference`` stamped ``sec.nanosec`` (checked by the node's guard before)."""
        self._actuation.publish(self._encoder.encode(sec, nanosec, reference))

    def preview(
        self,
        library: GaitLibrary,
        wearer: WearerScaling,
        estimate: IntentEstimate,
        reference: ActuationReference,
        stamp: Time,
    ) -> None:
        """Publish the next step's free-length schedule of the gait ``estimate`` matched in ``library``, from
        the leg that is in stance in ``reference``; nothing in double support or flight (no single stance
        leg to preview from) or where the library has no schedule there."""
        left, right = reference.left.in_stance, reference.right.in_stance
        if left == right:
            return
        member = None if math.isnan(estimate.family_member) else estimate.family_member
        preview = conv.step_preview(library, wearer, estimate.speed, estimate.slope, member)
        if preview is not None:
            self._preview.publish(conv.preview_message(preview, "left" if left else "right", stamp))

    def diagnostics(
        self, stamp: Time, name: str, level: bytes, message: str, values: list[tuple[str, str]]
    ) -> None:
        """Publish one ``diagnostics`` status ``name`` (:func:`~.conversions.diagnostic_array`)."""
        self._diagnostics.publish(conv.diagnostic_array(stamp, name, level, message, values))
