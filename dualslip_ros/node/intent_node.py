"""``intent_node``: the ROS 2 shell around :class:`~dualslip_ros.estimator.intent_estimator.IntentEstimator`.

It subscribes to ``com`` (nav_msgs/Odometry) and ``grf/left``, ``grf/right`` (geometry_msgs/WrenchStamped)
with the sensor-data QoS, feeds the samples by their header stamps to the estimator and publishes

* ``intent`` (TwistWithCovarianceStamped): ``(v cos theta, 0, v sin theta)`` with the covariance of
  :func:`~dualslip_ros.node.conversions.intent_covariance`, once per completed step;
* ``actuation`` (JointState): the matched gait's free length, its rate (the paper's beta, Eqs 4, 9) and the
  axial leg force of both legs, for every ``com`` sample once locked, never while an input is stale;
* ``actuation/preview`` (JointTrajectory): the next step's free-length schedule, once per step;
* ``diagnostics`` (DiagnosticArray): estimate, health and callback cost, every ``diagnostics_period``.

The node is the shell between messages and the estimator: it holds no model maths. Its publishers are
:class:`~.outputs.NodeOutputs`, its problem counters and throttled warnings
:class:`~.problems.NodeProblems`, its own cost per diagnostics period :class:`~.node_cost.NodeCost`, the
content of its diagnostics :func:`~.diagnostics.diagnostics_content`, the streams' arrival staleness
:class:`~.stream_monitor.StreamMonitor`, its parameters :mod:`.params`.
doc/node.md is the user documentation (topics, parameters, safety and failure behaviour).
"""

from __future__ import annotations

import math
import struct
import sys
import time
from collections.abc import Callable, Sequence
from typing import cast

from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from rclpy.serialization import deserialize_message

from dualslip_ros.errors import CdrError, LibraryError
from dualslip_ros.estimator.intent_estimator import (
    STREAMS,
    EstimatorConfig,
    IntentEstimate,
    IntentEstimator,
    WearerScaling,
)
from dualslip_ros.library.gait_library import GaitLibrary
from dualslip_ros.library.stiffness_set import StiffnessSet, as_stiffness_set, load_stiffness_set
from dualslip_ros.node import conversions as conv
from dualslip_ros.node.diagnostics import (
    DiagnosticsInput,
    diagnostics_content,
    stiffness_mismatch,
    stiffness_setup_text,
    stiffness_text,
    wearer_library_command,
)
from dualslip_ros.node.node_cost import NodeCost
from dualslip_ros.node.outputs import IntentHook, NodeOutputs
from dualslip_ros.node.params import (
    NODE_PARAMETERS,
    STIFFNESS_PRIOR_SD,
    NodeSettings,
    check_parameters,
    declare_parameters,
    estimator_changes,
    estimator_config,
    settings_from,
    wearer_of,
)
from dualslip_ros.node.problems import NodeProblems
from dualslip_ros.node.spin import run
from dualslip_ros.node.stream_monitor import COM, GRF_LEFT, GRF_RIGHT, StreamMonitor

INPUT_QUEUE_DEPTH = 1000  # samples per input topic queued (sensor-data QoS keeps 5): a 1 s burst at 1 kHz

EstimatorFactory = Callable[[StiffnessSet, WearerScaling, EstimatorConfig], IntentEstimator]


class IntentNode(Node):
    """The intent node.

    ``library_loader``/``estimator_factory`` exist so tests can substitute stand-ins; ``on_intent`` (see
    :data:`~.outputs.IntentHook`) lets a benchmark time each intent without the node knowing about it.

    Its state: the settings, the library set (and one being loaded for a parameter change), the estimator
    and the actuation guard built for them, the latest input stamp, the streams' monitor, the problem
    counters, the period's cost and the timers; everything else is computed where it is asked for.
    """

    def __init__(
        self,
        *,
        context: Context | None = None,
        parameter_overrides: list[Parameter] | None = None,
        library_loader: Callable[[str], StiffnessSet | GaitLibrary] = load_stiffness_set,
        estimator_factory: EstimatorFactory = IntentEstimator,
        on_intent: IntentHook | None = None,
    ) -> None:
        super().__init__("intent_node", context=context, parameter_overrides=parameter_overrides)
        self._load = library_loader
        self._make_estimator = estimator_factory
        self._settings = declare_parameters(self)
        self._libraries = as_stiffness_set(self._load(self._settings.library))
        self._pending_libraries: dict[str, StiffnessSet] = {}
        self._stamp_now = math.nan
        self._problems = NodeProblems(self.get_logger)
        self._cost = NodeCost()
        self._last_resets = 0
        self._build_estimator()

        self._out = NodeOutputs(self, on_intent)
        # Sensor-data QoS (best effort, volatile) with a deeper queue than its 5: at 1 kHz a step's
        # estimate takes a few ms, and a queue of 5 would drop the samples that arrive meanwhile.
        sensor_qos = QoSProfile(**{**_qos_fields(qos_profile_sensor_data), "depth": INPUT_QUEUE_DEPTH})
        self.create_subscription(Odometry, "com", self._on_com_raw, sensor_qos, raw=True)
        self.create_subscription(WrenchStamped, "grf/left", self._on_left_raw, sensor_qos, raw=True)
        self.create_subscription(WrenchStamped, "grf/right", self._on_right_raw, sensor_qos, raw=True)
        self._monitor = StreamMonitor(self._settings.stale_timeout)
        self._stale_timer = self.create_timer(self._settings.stale_timeout / 4.0, self._on_stale_tick)
        self._diag_timer = self.create_timer(self._settings.diagnostics_period, self.publish_diagnostics)
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self._log_configuration()

    @property
    def samples_received(self) -> tuple[int, int, int]:
        """Samples that arrived on (com, grf/left, grf/right), accepted or not."""
        return self._monitor.received()

    @property
    def settings(self) -> NodeSettings:
        return self._settings

    @property
    def estimator(self) -> IntentEstimator:
        return self._estimator

    # ----------------------------------------------------------------------------------------- setup
    @property
    def _config(self) -> EstimatorConfig:
        """The configuration the estimator was built with."""
        return self._estimator.config

    @property
    def _frame(self) -> str:
        return self._settings.world_frame

    @property
    def _library(self) -> GaitLibrary:
        """The primary library of the stiffness set (its model's constants, the grid the log names)."""
        return self._libraries.primary_library

    def _wearer(self) -> WearerScaling:
        return wearer_of(self._settings, self._library)

    def _build_estimator(self) -> None:
        """A new estimator (the old one's worker stopped first), its step matches on its worker thread."""
        old = getattr(self, "_estimator", None)
        if old is not None:
            old.close()
        wearer = self._wearer()
        self._estimator = self._make_estimator(self._libraries, wearer, estimator_config(self._settings))
        # the step path in a process of its own: no GIL shared with the samples (estimator/step_process.py)
        self._estimator.start_worker(self._on_estimate, process=True)
        self._guard = conv.actuation_guard(self._libraries.libraries, wearer)
        self._last_resets = self._estimator.status.resets

    def _log_configuration(self) -> None:
        s, status = self._settings, self._estimator.status
        log = self.get_logger()
        log.info(f"gait library: {self._libraries.describe()}")
        told = f"{s.leg_stiffness:g} N/m" if s.leg_stiffness > 0.0 else "unset"
        stiffness = stiffness_setup_text(status, s.leg_stiffness > 0.0, STIFFNESS_PRIOR_SD)
        log.info(
            f"wearer: body_mass {s.body_mass:g} kg, leg_length {s.leg_length:g} m, leg_stiffness {told}; "
            f"{stiffness}; lengths and times scale with "
            f"leg_length/{self._library.nominal_length:g} m; actuation lengths kept in "
            f"[{self._guard.low:.3f}, {self._guard.high:.3f}] m"
        )
        if stiffness_mismatch(status, self._config.stiffness_tolerance):
            command = wearer_library_command(
                self._library, s.body_mass, self._wearer().leg_stiffness, s.leg_length
            )
            log.warning(f"{stiffness_text(status)}; {command}")
        log.info(
            f"inputs com, grf/left, grf/right in frame '{s.world_frame}' (sensor-data QoS, depth "
            f"{INPUT_QUEUE_DEPTH}, header stamps); "
            f"outputs intent, actuation{', actuation/preview' if s.publish_preview else ''}, diagnostics; "
            f"contact_threshold {s.contact_threshold:g} N, stale_timeout {s.stale_timeout:g} s; com_source "
            f"{s.com_source}: CoM velocity offset sd {s.com_priors[0]:g} m/s, scale sd {s.com_priors[1]:g}"
        )

    # ----------------------------------------------------------------------------------------- inputs
    # The subscriptions are raw: the callbacks read the serialised messages with the small exact decoders
    # of conversions (rclpy's conversion to message objects costs a quarter of the node's CPU at
    # 3 x 1 kHz) and fall back to rclpy's deserialisation for an encoding those do not read.
    def _on_com_raw(self, data: bytes) -> None:
        t0 = time.perf_counter_ns()
        try:
            fields = conv.decode_odometry(data)
        except (CdrError, struct.error):
            try:
                fields = conv.odometry_fields(deserialize_message(data, Odometry))
            except Exception as exc:  # noqa: BLE001 - an undecodable sample is dropped, counted, logged
                self._undecodable(COM, exc, t0)
                return
        self._com(t0, *fields)

    def _on_left_raw(self, data: bytes) -> None:
        self._on_grf_raw(data, GRF_LEFT, "left")

    def _on_right_raw(self, data: bytes) -> None:
        self._on_grf_raw(data, GRF_RIGHT, "right")

    def _on_grf_raw(self, data: bytes, k: int, side: str) -> None:
        t0 = time.perf_counter_ns()
        try:
            fields = conv.decode_wrench_stamped(data)
        except (CdrError, struct.error):
            try:
                fields = conv.wrench_fields(deserialize_message(data, WrenchStamped))
            except Exception as exc:  # noqa: BLE001 - see _on_com_raw
                self._undecodable(k, exc, t0)
                return
        self._grf(t0, k, side, *fields)

    def _com(
        self,
        t0: int,
        sec: int,
        nanosec: int,
        frame: bytes,
        child: bytes,
        position: tuple[float, float, float],
        velocity: tuple[float, float, float],
    ) -> None:
        try:
            if self._monitor.arrived(COM):
                self._log_recovered(COM)
            world = self._settings.world_frame_bytes
            if frame != world or (child and child != world):
                self._reject_frame("com", _text(frame if frame != world else child))
                return
            stamp = sec + nanosec * 1e-9
            self._note_stamp(stamp)
            # a step this sample completes is matched on the estimator's worker: see _on_estimate
            self._estimator.add_com(stamp, position, velocity, (sec, nanosec, t0))
            reference = None if self._monitor.any_stale else self._estimator.actuation(stamp)
            if reference is not None:
                problem = self._guard.problem(reference)
                if problem is None:
                    self._out.actuation(sec, nanosec, reference)
                else:
                    self._problems.count(
                        "dropped_actuation", "actuation", lambda: f"actuation dropped: {problem}"
                    )
        except Exception as exc:  # noqa: BLE001 - a bug must not kill diagnostics; actuation stops instead
            self._internal_error(exc)
        finally:
            self._cost.callbacks.add(t0)

    def _on_estimate(self, estimate: IntentEstimate, tag: object) -> None:
        """A step's estimate from the estimator's worker thread; ``tag`` is the completing ``com`` sample's
        ``(sec, nanosec, callback entry)``: the intent is stamped with that sample's stamp."""
        try:
            sec, nanosec, t0 = cast(tuple[int, int, int], tag)
            stamp = self._out.intent(estimate, self._frame, sec, nanosec, t0)
            self._cost.intents.add(t0)
            if not self._monitor.any_stale and not estimate.provisional:  # the actuation's next step
                reference = self._estimator.actuation(estimate.stamp)
                if self._settings.publish_preview and reference is not None:
                    library = self._estimator.followed_library
                    self._out.preview(library, self._wearer(), estimate, reference, stamp)
        except Exception as exc:  # noqa: BLE001 - see _com
            self._internal_error(exc)

    def flush(self, timeout: float | None = None) -> bool:
        """Wait until the estimator's worker has published every step it was given (tests, shutdown)."""
        return self._estimator.wait_idle(timeout)

    def destroy_node(self) -> None:
        self._estimator.close()
        super().destroy_node()

    def _grf(
        self,
        t0: int,
        k: int,
        side: str,
        sec: int,
        nanosec: int,
        frame: bytes,
        force: tuple[float, float, float],
    ) -> None:
        try:
            if self._monitor.arrived(k):
                self._log_recovered(k)
            if frame != self._settings.world_frame_bytes:
                self._reject_frame(STREAMS[k], _text(frame))
                return
            stamp = sec + nanosec * 1e-9
            self._note_stamp(stamp)
            self._estimator.add_grf(stamp, side, force)
        except Exception as exc:  # noqa: BLE001 - see _com
            self._internal_error(exc)
        finally:
            self._cost.callbacks.add(t0)

    def _undecodable(self, k: int, exc: Exception, t0: int) -> None:
        if self._monitor.arrived(k):
            self._log_recovered(k)
        self._internal_error(exc)
        self._cost.callbacks.add(t0)

    def _note_stamp(self, stamp: float) -> None:
        """Latest input stamp: the estimator's notion of "now"; follows a jump back by more than the
        estimator's ``backwards_reset`` (bag --loop), as the estimator itself does."""
        if not stamp <= self._stamp_now or stamp < self._stamp_now - self._config.backwards_reset:
            self._stamp_now = stamp

    # ----------------------------------------------------------------------------------------- outputs
    def _on_stale_tick(self) -> None:
        now = self.get_clock().now().nanoseconds * 1e-9
        became = self._monitor.tick(now)
        for k in became:
            self.get_logger().error(
                f"input {STREAMS[k]} silent for more than stale_timeout {self._monitor.timeout:g} s: "
                "actuation withheld until it returns"
            )
        status = self._estimator.status
        if status.resets != self._last_resets:
            self._last_resets = status.resets
            self.get_logger().warning(f"estimator reset: {status.last_problem or 'no reason given'}")
        if became:
            self.publish_diagnostics()

    def _log_recovered(self, k: int) -> None:
        self.get_logger().info(f"input {STREAMS[k]} is back")

    def publish_diagnostics(self) -> None:
        """Publish the ``diagnostics`` message now (the timer calls it every diagnostics_period)."""
        level, message, values = self.diagnostics_content()
        stamp = self.get_clock().now().to_msg()
        self._problems.mark_reported()
        self._out.diagnostics(stamp, f"{self.get_name()}: intent estimate", level, message, values)
        self._cost.restart()

    def diagnostics_content(self) -> tuple[bytes, str, list[tuple[str, str]]]:
        """Level, summary and key/values of the current state (:func:`~.diagnostics.diagnostics_content`)."""
        stale = self._monitor.stale_names()
        if math.isfinite(self._stamp_now):
            stale += [s for s in self._estimator.stale_streams(self._stamp_now) if s not in stale]
        return diagnostics_content(
            DiagnosticsInput(
                status=self._estimator.status,
                estimate=self._estimator.estimate,
                stale=stale,
                waiting=self._monitor.waiting(),
                received=self._monitor.received(),
                counters=self._problems.counts,
                recent=self._problems.recent,
                callback_ns=self._cost.callbacks.figures,
                library=self._libraries.describe(),
                frame=self._frame,
                stiffness_tolerance=self._config.stiffness_tolerance,
                intent_ns=self._cost.intents.figures,
            )
        )

    # ----------------------------------------------------------------------------------------- problems
    def _reject_frame(self, stream: str, got: str) -> None:
        self._problems.count(
            "wrong_frame",
            f"frame:{stream}",
            lambda: f"{stream}: rejected a sample in frame '{got}'; expected world_frame '{self._frame}'",
        )

    def _internal_error(self, exc: Exception) -> None:
        self._problems.count(
            "internal_errors",
            "internal",
            lambda: f"internal error, sample dropped: {type(exc).__name__}: {exc}",
        )

    # ----------------------------------------------------------------------------------------- parameters
    def _validate_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        problem = check_parameters(parameters)
        if problem is not None:
            return SetParametersResult(successful=False, reason=problem)
        for param in parameters:
            if param.name == "library" and param.value != self._settings.library:
                try:
                    self._pending_libraries = {param.value: as_stiffness_set(self._load(param.value))}
                except (LibraryError, OSError) as exc:
                    return SetParametersResult(successful=False, reason=f"library not changed: {exc}")
        return SetParametersResult(successful=True)

    def _apply_parameters(self, parameters: Sequence[Parameter]) -> None:
        names = {p.name for p in parameters}
        if not names & {spec.name for spec in NODE_PARAMETERS}:
            return
        values = {spec.name: self.get_parameter(spec.name).value for spec in NODE_PARAMETERS}
        old, self._settings = self._settings, settings_from(values)
        if self._settings.library != old.library:
            self._libraries = self._pending_libraries.pop(self._settings.library)
        self._pending_libraries = {}
        if self._settings.stale_timeout != old.stale_timeout:
            self._monitor.timeout = self._settings.stale_timeout
            self.destroy_timer(self._stale_timer)
            self._stale_timer = self.create_timer(self._settings.stale_timeout / 4.0, self._on_stale_tick)
        if self._settings.diagnostics_period != old.diagnostics_period:
            self.destroy_timer(self._diag_timer)
            self._diag_timer = self.create_timer(self._settings.diagnostics_period, self.publish_diagnostics)
        changed = estimator_changes(old, self._settings)
        if changed:
            self._build_estimator()
            self.get_logger().warning(f"parameters {', '.join(changed)} changed: estimator restarted")
            self._log_configuration()


def _text(frame: bytes) -> str:
    return frame.decode("utf-8", errors="replace")


def main(args: list[str] | None = None) -> int:
    """Entry point: spin until Ctrl-C or shutdown and return 0; a bad setting returns 2 after one line."""
    return run(IntentNode, args)


def _qos_fields(profile: QoSProfile) -> dict[str, object]:
    return {"history": profile.history, "reliability": profile.reliability, "durability": profile.durability}


if __name__ == "__main__":
    sys.exit(main())
