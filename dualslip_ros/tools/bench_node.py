"""The benchmark of the estimator and of the running intent node (``python -m dualslip_ros.tools.bench_node``).

Two measurements, each returning a flat ``{name_with_unit: value}`` dict (NaN where nothing was measured):

* :func:`run_estimator_benchmark` - in process, no ROS: the embedded library's load time and the cost of
  every :class:`~dualslip_ros.estimator.intent_estimator.IntentEstimator` call on a synthesised 1 kHz walk (the model's own
  periodic gait, :func:`~dualslip_ros.bags.walk_synthesis.synthesise`), fed in stamp order. Calls of ``add_com``
  that complete a step carry the per-step work (segmentation, features, library match, Bayes update).
* :func:`run_node_benchmark` - the real node as a subprocess (``python -m dualslip_ros.node.intent_node``) on its
  own DDS domain, fed ``com``, ``grf/left`` and ``grf/right`` at ``rate_hz`` each by a feeder subprocess
  (this module with ``--feeder``: publishing 3 kHz from Python is CPU-heavy on its own, so it gets its own
  process and GIL) whose header stamps are the walk's sample times moved onto the current ROS time. This
  process listens to ``intent``, ``actuation`` and ``diagnostics`` and reports

  - CPU share of the node: ``(utime + stime) / wall`` from ``/proc/<pid>/stat``, after a warm-up;
  - publish latency: receive time of an ``intent`` (``actuation``) minus the publish wall time of the ``com``
    sample whose stamp it carries (same host, CLOCK_REALTIME in both processes);
  - queue growth: samples the node received versus sent, the actuation lag at the start versus the end of the
    run (a node that falls behind shows a growing lag), and the stamp gap between the last fed and the last
    actuated sample after draining;
  - the node's callback cost from its ``diagnostics`` (mean and max per period), and the per-sample callback
    cost (mean, p99, max) of an :class:`~dualslip_ros.node.intent_node.IntentNode` built in this process whose
    subscription callbacks are called directly with the same messages (no DDS in the timing).
"""

from __future__ import annotations

import argparse
import gc
import math
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from dualslip_ros.errors import DualSlipError

STEP_TIME_S = 0.5  # s, a little under the step time of the walk below: steps needed to cover a duration
WALK_SPEED = 1.3  # m/s on level ground: inside the embedded library's range
START_TIMEOUT_S = 90.0  # s: the node's first start may compile numba kernels
DRAIN_S = 0.3  # s of listening after the last sample so the queues empty and a final diagnostics arrives
CPU_SAMPLE_PERIOD_S = 0.25
DEFAULT_DOMAIN_ID = 93


# ------------------------------------------------------------------------------------------------ statistics
def summary(values: np.ndarray | list[float]) -> tuple[float, float, float]:
    """(mean, 99th percentile, max) of ``values``; NaNs when there are none."""
    a = np.asarray(values, dtype=np.float64)
    if a.size == 0:
        return math.nan, math.nan, math.nan
    return float(a.mean()), float(np.percentile(a, 99.0)), float(a.max())


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of process ``pid`` so far (s), from /proc/<pid>/stat (fields 14, 15)."""
    fields = pathlib.Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def cpu_share(samples: list[tuple[int, float]], start_ns: int, end_ns: int) -> float:
    """CPU share (fraction of one core) between the first and last (wall ns, cpu s) samples in the window."""
    inside = [s for s in samples if start_ns <= s[0] <= end_ns]
    if len(inside) < 2 or inside[-1][0] == inside[0][0]:
        return math.nan
    return (inside[-1][1] - inside[0][1]) / ((inside[-1][0] - inside[0][0]) * 1e-9)


def latencies_ms(
    stamp_ns: np.ndarray, recv_ns: np.ndarray, fed_stamp_ns: np.ndarray, fed_pub_ns: np.ndarray
) -> np.ndarray:
    """Receive time minus the publish time of the fed sample with the same stamp (ms); unknown stamps go."""
    if stamp_ns.size == 0 or fed_stamp_ns.size == 0:
        return np.zeros(0)
    idx = np.clip(np.searchsorted(fed_stamp_ns, stamp_ns), 0, fed_stamp_ns.size - 1)
    known = fed_stamp_ns[idx] == stamp_ns
    return (recv_ns[known] - fed_pub_ns[idx[known]]) * 1e-6


# ------------------------------------------------------------------------------------------------ the walk
def make_walk(duration_s: float, rate_hz: float) -> object:
    """A synthesised level walk at WALK_SPEED of at least ``duration_s`` (the model's own periodic gait)."""
    from dualslip_ros.bags.walk_synthesis import SensorModel, scenario, synthesise
    from dualslip_ros.library.gait_library import load_library

    steps = max(4, math.ceil(duration_s / STEP_TIME_S) + 2)
    sensor = SensorModel(rate_hz=rate_hz, grf_noise=0.02, com_velocity_noise=0.02)
    return synthesise(load_library(None), scenario("constant", WALK_SPEED, 0.0, steps), sensor)


# ------------------------------------------------------------------------------------------------ estimator
def run_estimator_benchmark(steps: int = 40, rate_hz: float = 1000.0) -> dict[str, float]:
    """Library load time and per-call cost of the estimator on a ``steps``-step walk at ``rate_hz``."""
    from dualslip_ros.bags.walk_synthesis import SensorModel, scenario, synthesise
    from dualslip_ros.estimator.intent_estimator import IntentEstimator
    from dualslip_ros.library.gait_library import load_library

    t0 = time.perf_counter()
    library = load_library(None)
    load_s = time.perf_counter() - t0
    sensor = SensorModel(rate_hz=rate_hz, grf_noise=0.02, com_velocity_noise=0.02)
    walk = synthesise(library, scenario("constant", WALK_SPEED, 0.0, max(2, steps)), sensor)
    estimator = IntentEstimator(library)
    t, pos, vel = walk.t.tolist(), walk.com_position.tolist(), walk.com_velocity.tolist()
    left, right = walk.grf_left.tolist(), walk.grf_right.tolist()
    clock = time.perf_counter_ns
    sample_ns: list[int] = []
    step_ns: list[int] = []
    actuation_ns: list[int] = []
    for i, stamp in enumerate(t):  # the GRFs of an instant first: the CoM sample is what completes a step
        a = clock()
        estimator.add_grf(stamp, "left", left[i])
        b = clock()
        estimator.add_grf(stamp, "right", right[i])
        c = clock()
        estimate = estimator.add_com(stamp, pos[i], vel[i])
        d = clock()
        estimator.actuation(stamp)
        e = clock()
        sample_ns += (b - a, c - b)
        (step_ns if estimate is not None else sample_ns).append(d - c)
        actuation_ns.append(e - d)
    every = np.array(sample_ns + step_ns) * 1e-3
    plain, step, act = (np.array(x) * 1e-3 for x in (sample_ns, step_ns, actuation_ns))
    mean, p99, worst = summary(every)
    plain_mean, plain_p99, _ = summary(plain)
    step_mean, _, step_max = summary(step)
    act_mean, act_p99, act_max = summary(act)
    busy_s = (every.sum() + act.sum()) * 1e-6
    walk_s = float(t[-1] - t[0]) if len(t) > 1 else math.nan
    return {
        "library_load_s": load_s,
        "walk_samples_per_stream": float(len(t)),
        "steps_completed": float(len(step_ns)),
        "estimator_state_final_locked": float(estimator.status.state == "locked"),
        "sample_cost_mean_us": mean,
        "sample_cost_p99_us": p99,
        "sample_cost_max_us": worst,
        "non_step_sample_cost_mean_us": plain_mean,
        "non_step_sample_cost_p99_us": plain_p99,
        "step_cost_mean_us": step_mean,
        "step_cost_max_us": step_max,
        "actuation_cost_mean_us": act_mean,
        "actuation_cost_p99_us": act_p99,
        "actuation_cost_max_us": act_max,
        "estimator_cpu_share_pct": 100.0 * busy_s / walk_s,
    }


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


def save_walk(walk: object, rate_hz: float, duration_s: float, path: pathlib.Path) -> None:
    """The part of ``walk`` that covers ``duration_s``, as the feeder reads it (stamp offsets in ns)."""
    t = walk.t  # type: ignore[attr-defined]
    n = min(t.size, int(duration_s * rate_hz) + 1)
    offsets = np.round((t[:n] - t[0]) * 1e9).astype(np.int64)
    np.savez(
        path,
        offset_ns=offsets,
        pos=walk.com_position[:n],
        vel=walk.com_velocity[:n],  # type: ignore[attr-defined]
        left=walk.grf_left[:n],
        right=walk.grf_right[:n],
    )  # type: ignore[attr-defined]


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
            raw.append(tuple(bytearray(serialize_message(m)) for m in (grf_l, grf_r, com)))  # type: ignore[misc]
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


# ------------------------------------------------------------------------------------------------ listener
class Listener:
    """Receive times of intent/actuation (by stamp) and the diagnostics key/values, in this process."""

    def __init__(self, context: object) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import TwistWithCovarianceStamped
        from rclpy.node import Node
        from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
        from sensor_msgs.msg import JointState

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
        from dualslip_ros.node.conversions import stamp_ns

        def record(data: bytes) -> None:
            now = time.time_ns()
            store.append((stamp_ns(data), now))

        return record

    def _on_diag(self, msg: object) -> None:
        s = msg.header.stamp  # type: ignore[attr-defined]
        stamp = s.sec * 1_000_000_000 + s.nanosec  # the node's clock when it wrote them, not when they came
        for status in msg.status:  # type: ignore[attr-defined]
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


# ------------------------------------------------------------------------------------------ in-process node
def node_callback_cost(walk: object, samples: int, domain_id: int) -> dict[str, float]:
    """Per-sample cost (us) of the node's subscription callbacks, called directly for ``samples`` instants.

    Builds an :class:`~dualslip_ros.node.intent_node.IntentNode` in this process (its publishers are live but
    nobody listens) and times each callback with ``perf_counter_ns``, called with what its subscription
    hands over (the serialised message for the node's raw subscriptions): decoding, estimation and
    publishing are included, DDS transport and the executor are not.
    """
    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message

    from dualslip_ros.node.intent_node import IntentNode

    rclpy.logging.set_logger_level("intent_node", rclpy.logging.LoggingSeverity.WARN)  # no start-up banner
    context = rclpy.context.Context()
    rclpy.init(context=context, domain_id=domain_id)
    try:
        node = IntentNode(context=context)
        callbacks = {s.topic_name.lstrip("/"): s.callback for s in node.subscriptions}
        raw = all(s.raw for s in node.subscriptions)
        on_com, on_left, on_right = callbacks["com"], callbacks["grf/left"], callbacks["grf/right"]
        com, grf_l, grf_r = Odometry(), WrenchStamped(), WrenchStamped()
        com.header.frame_id = com.child_frame_id = grf_l.header.frame_id = grf_r.header.frame_id = "odom"
        n = min(samples, walk.t.size)  # type: ignore[attr-defined]
        t = walk.t[:n].tolist()  # type: ignore[attr-defined]
        pos, vel = walk.com_position[:n].tolist(), walk.com_velocity[:n].tolist()  # type: ignore[attr-defined]
        left, right = walk.grf_left[:n].tolist(), walk.grf_right[:n].tolist()  # type: ignore[attr-defined]
        clock = time.perf_counter_ns
        plain: list[int] = []
        step: list[int] = []
        for i in range(n):
            sec, nsec = divmod(round(t[i] * 1e9), 1_000_000_000)
            for h in (grf_l.header.stamp, grf_r.header.stamp, com.header.stamp):
                h.sec, h.nanosec = sec, nsec
            grf_l.wrench.force.x, grf_l.wrench.force.y, grf_l.wrench.force.z = left[i]
            grf_r.wrench.force.x, grf_r.wrench.force.y, grf_r.wrench.force.z = right[i]
            com.pose.pose.position.x, com.pose.pose.position.y, com.pose.pose.position.z = pos[i]
            com.twist.twist.linear.x, com.twist.twist.linear.y, com.twist.twist.linear.z = vel[i]
            # what the node's subscriptions hand over: raw subscriptions get the serialised message
            data_l, data_r, data_c = (
                serialize_message(m) if raw else m for m in (grf_l, grf_r, com)
            )
            before = node.estimator.estimate
            a = clock()
            on_left(data_l)
            b = clock()
            on_right(data_r)
            c = clock()
            on_com(data_c)
            d = clock()
            plain += (b - a, c - b)
            (step if node.estimator.estimate is not before else plain).append(d - c)
        node.destroy_node()
    finally:
        context.try_shutdown()
    mean, p99, worst = summary(np.array(plain + step) * 1e-3)
    step_mean, _, step_max = summary(np.array(step) * 1e-3)
    return {
        "node_callback_mean_us": mean,
        "node_callback_p99_us": p99,
        "node_callback_max_us": worst,
        "node_step_callback_mean_us": step_mean,
        "node_step_callback_max_us": step_max,
    }


# ------------------------------------------------------------------------------------------- node benchmark
def _env(domain_id: int) -> dict[str, str]:
    env = dict(os.environ)
    repo = str(pathlib.Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = os.pathsep.join([repo, *filter(None, [env.get("PYTHONPATH")])])
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["PYTHONUNBUFFERED"] = "1"
    env["RCUTILS_COLORIZED_OUTPUT"] = "0"
    return env


def _stop(proc: subprocess.Popen[bytes] | None) -> None:
    """SIGINT, then SIGKILL if it is still there after a few seconds; never hangs."""
    if proc is None or proc.poll() is not None:
        return
    proc.send_signal(2)
    try:
        proc.wait(timeout=5.0)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout=5.0)


def _tail(path: pathlib.Path, lines: int = 8) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-lines:])
    except OSError:
        return ""


def run_node_benchmark(
    duration_s: float = 60.0,
    rate_hz: float = 1000.0,
    domain_id: int = DEFAULT_DOMAIN_ID,
    warmup_s: float | None = None,
    callback_samples: int | None = None,
) -> dict[str, float]:
    """The node process fed 3 x ``rate_hz`` for ``duration_s``: CPU share, latency, queue growth, cost.

    ``warmup_s`` (default min(5 s, 20 % of the run)) is left out of the CPU share and latency statistics;
    ``callback_samples`` instants (default min(10 s of the walk, the run)) go to :func:`node_callback_cost`.
    Raises DualSlipError when the node does not start or the feeder fails; always stops both processes.
    """
    import rclpy

    from dualslip_ros.node.intent_node import TIMING_ENV, make_executor

    if not (duration_s > 0 and 10.0 <= rate_hz <= 10000.0):
        raise DualSlipError(
            f"benchmark needs a positive duration and 10-10000 Hz, got {duration_s} s, {rate_hz} Hz"
        )
    warmup = min(5.0, 0.2 * duration_s) if warmup_s is None else warmup_s
    tmp = pathlib.Path(tempfile.mkdtemp(prefix="dualslip_bench_"))
    walk_path, feed_path, node_log, feeder_log, timing_path = (
        tmp / n for n in ("walk.npz", "feed.npz", "node.log", "feeder.log", "intent_timing.txt")
    )
    env = _env(domain_id)
    node_env = {**env, TIMING_ENV: str(timing_path)}  # the node records each intent's node-side latency
    node_timing = np.zeros((0, 3), np.int64)
    node_proc = feeder = None
    context = rclpy.context.Context()
    rclpy.init(context=context, domain_id=domain_id)
    executor = make_executor(context)  # the node's own choice: the events executor where there is one
    listener = Listener(context)
    executor.add_node(listener.node)
    cpu_node: list[tuple[int, float]] = []
    cpu_feeder: list[tuple[int, float]] = []
    cpu_self: list[tuple[int, float]] = []
    # This process is the consumer whose receive times are the latencies: its lists of (stamp, time) tuples
    # would otherwise trigger full collections of its large heap (tens of ms) in the middle of the run.
    gc.collect()
    gc.freeze()
    gc.disable()
    try:
        spawn_ns = time.time_ns()
        with open(node_log, "wb") as log:
            node_proc = subprocess.Popen(
                [sys.executable, "-m", "dualslip_ros.node.intent_node"],
                env=node_env,
                stdout=log,
                stderr=subprocess.STDOUT,
            )
        walk = make_walk(duration_s, rate_hz)  # while the node starts
        save_walk(walk, rate_hz, duration_s, walk_path)
        feeder_cmd = [sys.executable, "-m", "dualslip_ros.tools.bench_node", "--feeder", str(walk_path),
                      str(feed_path), "--domain", str(domain_id)]  # fmt: skip
        with open(feeder_log, "wb") as log:  # it waits for the node's subscriptions itself
            feeder = subprocess.Popen(feeder_cmd, env=env, stdout=log, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + START_TIMEOUT_S + duration_s + 30.0
        next_cpu = 0.0
        while feeder.poll() is None:
            if time.monotonic() > deadline:
                raise DualSlipError(
                    f"the run did not finish in time:\n{_tail(feeder_log)}\n{_tail(node_log)}"
                )
            if node_proc.poll() is not None:
                raise DualSlipError(f"the node exited with {node_proc.returncode}:\n{_tail(node_log)}")
            if time.monotonic() >= next_cpu:
                next_cpu = time.monotonic() + CPU_SAMPLE_PERIOD_S
                for store, pid in (
                    (cpu_node, node_proc.pid),
                    (cpu_feeder, feeder.pid),
                    (cpu_self, os.getpid()),
                ):
                    store.append((time.time_ns(), cpu_seconds(pid)))
            executor.spin_once(timeout_sec=0.005)
        if feeder.returncode != 0:
            raise DualSlipError(
                f"the feeder failed with {feeder.returncode}:\n{_tail(feeder_log)}\nnode:\n{_tail(node_log)}"
            )
        fed = load_feed(feed_path)
        drain_end = time.monotonic() + DRAIN_S + 2.0
        while time.monotonic() < drain_end:  # until a diagnostics message written after the drain arrives
            executor.spin_once(timeout_sec=0.01)
            if listener.diagnostics and listener.diagnostics[-1][0] > fed.end_ns + DRAIN_S * 1e9:
                break
        if not listener.diagnostics:
            raise DualSlipError(f"no diagnostics from the node during the run:\n{_tail(node_log)}")
        startup_s = (listener.diagnostics[0][0] - spawn_ns) * 1e-9
    finally:
        gc.enable()
        gc.unfreeze()
        _stop(feeder)
        _stop(node_proc)  # SIGINT: the node writes timing_path on its way out
        node_timing = load_intent_timing(timing_path)
        executor.remove_node(listener.node)
        listener.node.destroy_node()
        executor.shutdown(timeout_sec=1.0)
        context.try_shutdown()
        shutil.rmtree(tmp, ignore_errors=True)
    results = _node_results(fed, listener, cpu_node, cpu_feeder, walk, rate_hz, warmup, startup_s, node_timing)
    results["listener_cpu_share_pct"] = 100.0 * cpu_share(
        cpu_self, fed.start_ns + int(warmup * 1e9), fed.end_ns
    )
    results["system_load_avg_1min"] = float(pathlib.Path("/proc/loadavg").read_text().split()[0])
    samples = int(min(10.0, duration_s) * rate_hz) if callback_samples is None else callback_samples
    results.update(node_callback_cost(walk, samples, domain_id))
    return results


def _node_results(
    fed: FeedResult,
    listener: Listener,
    cpu_node: list[tuple[int, float]],
    cpu_feeder: list[tuple[int, float]],
    walk: object,
    rate_hz: float,
    warmup_s: float,
    startup_s: float,
    node_timing: np.ndarray | None = None,
) -> dict[str, float]:
    """The numbers of :func:`run_node_benchmark` from what the feeder, the listener and the node recorded.

    ``node_timing`` rows are the node's ``(stamp, callback entry, intent published)`` ns per intent.
    """
    measured_from = fed.start_ns + int(warmup_s * 1e9)
    intent = np.array(listener.intent, np.int64).reshape(-1, 2)
    act = np.array(listener.actuation, np.int64).reshape(-1, 2)
    intent = intent[intent[:, 0] >= fed.start_ns]  # leftovers from nothing else: the domain is ours
    act = act[act[:, 0] >= fed.start_ns]
    all_intent_lat = latencies_ms(intent[:, 0], intent[:, 1], fed.com_stamp_ns, fed.com_publish_ns)
    steady = intent[:, 0] >= measured_from
    lat = latencies_ms(intent[steady, 0], intent[steady, 1], fed.com_stamp_ns, fed.com_publish_ns)
    act_steady = act[act[:, 0] >= measured_from]
    act_lat = latencies_ms(act_steady[:, 0], act_steady[:, 1], fed.com_stamp_ns, fed.com_publish_ns)
    tenth = max(1, act_lat.size // 10)
    lag_start = float(np.median(act_lat[:tenth])) if act_lat.size else math.nan
    lag_end = float(np.median(act_lat[-tenth:])) if act_lat.size else math.nan
    last_fed = int(fed.com_stamp_ns[-1]) if fed.com_stamp_ns.size else 0
    final_gap = (last_fed - int(act[:, 0].max())) * 1e-6 if act.size else math.nan
    # steps fed: step boundaries of the walk inside the fed span (the node publishes one intent per step)
    t0 = float(walk.t[0])  # type: ignore[attr-defined]
    fed_span_s = (last_fed - fed.start_ns) * 1e-9
    starts = np.asarray(walk.step_start) - t0  # type: ignore[attr-defined]
    steps_fed = float(np.count_nonzero((starts > 0.0) & (starts <= fed_span_s)))
    elapsed_s = max((fed.end_ns - fed.start_ns) * 1e-9, 1e-9)
    received = received_counts(listener.diagnostics)
    diag_mean, diag_max = diagnostics_callback_cost(listener.diagnostics, measured_from, fed.end_ns)
    lat_mean, lat_p99, lat_max = summary(lat)
    act_mean, act_p99, act_max = summary(act_lat)
    timing = np.zeros((0, 3), np.int64) if node_timing is None else node_timing
    timing = timing[timing[:, 0] >= measured_from]
    node_mean, node_p99, node_max = summary((timing[:, 2] - timing[:, 1]) * 1e-6)
    # transport in: feeder publish of the completing com sample to the node's callback entry
    in_mean, in_p99, in_max = summary(latencies_ms(timing[:, 0], timing[:, 1], fed.com_stamp_ns, fed.com_publish_ns))
    published = dict(zip(timing[:, 0].tolist(), timing[:, 2].tolist()))
    out = [(r - published[st]) * 1e-6 for st, r in intent[steady].tolist() if st in published]
    out_mean, _, out_max = summary(out)
    late_mean, late_p99, late_max = summary(fed.late_ns * 1e-6)
    return {
        "node_first_diagnostics_s": startup_s,
        "feeder_rate_target_hz": rate_hz,
        "feeder_rate_achieved_hz": fed.sent_per_stream / elapsed_s,
        "feeder_lateness_mean_ms": late_mean,
        "feeder_lateness_p99_ms": late_p99,
        "feeder_lateness_max_ms": late_max,  # a feeder stall sends a burst: the node's queue must hold it
        "feeder_cpu_share_pct": 100.0 * cpu_share(cpu_feeder, measured_from, fed.end_ns),
        "samples_sent_per_stream": float(fed.sent_per_stream),
        "node_received_com": received[0],
        "node_received_grf_left": received[1],
        "node_received_grf_right": received[2],
        "node_lost_samples": 3.0 * fed.sent_per_stream - sum(received),
        "node_cpu_share_pct": 100.0 * cpu_share(cpu_node, measured_from, fed.end_ns),
        "steps_fed": steps_fed,
        "intents_received": float(len(intent)),
        "intent_latency_mean_ms": lat_mean,
        "intent_latency_p99_ms": lat_p99,
        "intent_latency_max_ms": lat_max,
        "intent_latency_max_incl_warmup_ms": float(all_intent_lat.max()) if all_intent_lat.size else math.nan,
        "intent_node_latency_mean_ms": node_mean,
        "intent_node_latency_p99_ms": node_p99,
        "intent_node_latency_max_ms": node_max,
        "intent_transport_in_mean_ms": in_mean,
        "intent_transport_in_p99_ms": in_p99,
        "intent_transport_in_max_ms": in_max,
        "intent_transport_out_mean_ms": out_mean,
        "intent_transport_out_max_ms": out_max,
        "actuation_received": float(len(act)),
        "actuation_latency_mean_ms": act_mean,
        "actuation_latency_p99_ms": act_p99,
        "actuation_latency_max_ms": act_max,
        "actuation_lag_first_tenth_ms": lag_start,
        "actuation_lag_last_tenth_ms": lag_end,
        "final_stamp_gap_ms": final_gap,
        "node_diag_callback_mean_us": diag_mean,
        "node_diag_callback_max_us": diag_max,
    }


def load_intent_timing(path: pathlib.Path) -> np.ndarray:
    """The node's intent timing file (:data:`~dualslip_ros.node.intent_node.TIMING_ENV`) as (n, 3) int64 ns."""
    try:
        rows = [line.split() for line in path.read_text().splitlines() if line.strip()]
    except OSError:
        return np.zeros((0, 3), np.int64)
    return np.array([[int(v) for v in r] for r in rows if len(r) == 3], np.int64).reshape(-1, 3)


# ------------------------------------------------------------------------------------------------ targets
@dataclass(frozen=True)
class Target:
    """One requirement of issue 5, checked on a run's numbers."""

    name: str
    key: str
    limit: float
    unit: str
    at_most: bool = True  # met when value <= limit (else value >= limit)

    def met(self, value: float) -> bool:
        if not math.isfinite(value):
            return False
        return value <= self.limit if self.at_most else value >= self.limit


TARGETS = (
    Target("library load", "library_load_s", 0.5, "s"),
    Target("node CPU at 3 x 1 kHz", "node_cpu_share_pct", 30.0, "% of one core"),
    Target("no lost input samples", "node_lost_samples", 0.0, "samples"),
    Target("no queue growth: actuation lag, last minus first tenth", "actuation_lag_growth_ms", 1.0, "ms"),
    Target("no queue growth: backlog after the last sample", "final_stamp_gap_ms", 2.0, "ms"),
    Target("intent within 5 ms, node side (callback entry to publish), max", "intent_node_latency_max_ms", 5.0, "ms"),
    Target("intent within 5 ms, end to end (incl. DDS both ways), p99", "intent_latency_p99_ms", 5.0, "ms"),
    Target("intent within 5 ms, end to end (incl. DDS both ways), max", "intent_latency_max_ms", 5.0, "ms"),
)


def format_targets(results: dict[str, float]) -> str:
    """Each target with this run's value and whether it is met."""
    values = dict(results)
    values["actuation_lag_growth_ms"] = values.get("actuation_lag_last_tenth_ms", math.nan) - values.get(
        "actuation_lag_first_tenth_ms", math.nan
    )
    rows = []
    for t in TARGETS:
        v = values.get(t.key, math.nan)
        shown = f"{v:.3f}" if math.isfinite(v) else "n/a"
        sign = "<=" if t.at_most else ">="
        rows.append(
            f"{'MET    ' if t.met(v) else 'NOT MET'}  {t.name}: {shown} {sign} {t.limit:g} {t.unit} ({t.key})"
        )
    title = "targets (issue 5), measured in this run"
    return "\n".join([title, "-" * len(title), *rows])


# ------------------------------------------------------------------------------------------------ main
def format_table(title: str, results: dict[str, float]) -> str:
    """``results`` as an aligned two-column table under ``title``."""
    width = max((len(k) for k in results), default=0)
    rows = [
        f"{k:<{width}}  {v:>12.3f}" if math.isfinite(v) else f"{k:<{width}}  {'n/a':>12}"
        for k, v in results.items()
    ]
    return "\n".join([title, "-" * len(title), *rows])


def main(argv: list[str] | None = None) -> int:
    """``--duration``/``--rate``: run both benchmarks and print their tables (``--feeder``: internal)."""
    parser = argparse.ArgumentParser(prog="bench_node_main", description=__doc__.split("\n", 1)[0])
    parser.add_argument("--duration", type=float, default=60.0, help="node run in s (default 60)")
    parser.add_argument(
        "--rate", type=float, default=1000.0, help="sample rate per topic in Hz (default 1000)"
    )
    parser.add_argument("--domain", type=int, default=DEFAULT_DOMAIN_ID, help="ROS_DOMAIN_ID for the run")
    parser.add_argument("--steps", type=int, default=40, help="steps of the in-process estimator walk")
    parser.add_argument("--feeder", nargs=2, metavar=("WALK", "OUT"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.feeder:
        return feed(pathlib.Path(args.feeder[0]), pathlib.Path(args.feeder[1]), args.domain)
    try:
        estimator = run_estimator_benchmark(args.steps, args.rate)
        print(format_table("estimator (in process)", estimator), flush=True)
        print()
        node = run_node_benchmark(args.duration, args.rate, args.domain)
        print(format_table(f"node at 3 x {args.rate:g} Hz for {args.duration:g} s", node))
        print()
        print(format_targets({**estimator, **node}))
    except DualSlipError as exc:
        print(f"bench: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
