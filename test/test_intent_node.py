"""The intent node in-process: a rclpy.Context per test, node, feeder and listener on one executor.

Most tests drive the node with :class:`FakeEstimator` (deterministic, known truth) so that they test the node:
topics, stamps, frames, the actuation guard, staleness, parameters and diagnostics. One test runs the real
estimator and library on a synthesised walk.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import pathlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import TwistWithCovarianceStamped, WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

import dualslip_ros.estimator.intent_estimator as est
from dualslip_ros.errors import ParameterError
from dualslip_ros.library.gait_library import GaitLibrary, save_library
from dualslip_ros.library.library_format import REQUIRED_CHANNELS
from dualslip_ros.library.stiffness_set import StiffnessSet, as_stiffness_set
from dualslip_ros.model.dual_slip import PARAM_NAMES
from dualslip_ros.node import conversions as conv
from dualslip_ros.node.intent_node import IntentNode

from conftest import spin_for, spin_until, test_domain

ROS_DOMAIN_ID = test_domain(37)
REPO = pathlib.Path(__file__).resolve().parents[1]

STEP_TIME = 0.5  # s, the fake walk's step period
SWITCH_WINDOW_S = 0.05  # s after a step's completing sample within which its gait is followed (match time)
TRUE_SPEED, TRUE_SLOPE = 1.25, math.radians(4.0)


class FakeEstimator:
    """A deterministic stand-in for IntentEstimator with the same public API.

    Every ``samples_per_step`` accepted com samples it "completes a step" with speed = mean com
    x-velocity over the step and slope = ``slope``; it locks after two steps. Actuation is a smooth
    free-length wave with its exact time derivative; streams whose last stamp is older than stale_timeout
    make it return None.
    """

    def __init__(
        self,
        library: GaitLibrary | StiffnessSet,
        wearer: object,
        config: object,
        slope: float = TRUE_SLOPE,
        **opts: object,
    ) -> None:
        # the node hands its estimator a stiffness set (a single library as a set of one)
        self.library = as_stiffness_set(library).primary_library
        self.wearer, self.config, self.slope = wearer, config, slope
        self.samples_per_step = int(opts.get("samples_per_step", 100))
        self.fail_with = opts.get("fail_with")  # an exception to raise from add_com
        self.nan_actuation = bool(opts.get("nan_actuation", False))
        self.never_stale = bool(opts.get("never_stale", False))  # an estimator that misses staleness
        self.last = {"com": -math.inf, "grf/left": -math.inf, "grf/right": -math.inf}
        self.rejected = self.resets = self.steps = 0
        self.problem = ""
        self.vx: list[float] = []
        self.t0 = math.nan
        self._estimate = None

    def add_grf(self, stamp: float, side: str, force: object) -> None:
        key = f"grf/{side}"
        if not stamp > self.last[key]:
            self._reject_or_reset(key, stamp)
        self.last[key] = stamp

    def _reject_or_reset(self, key: str, stamp: float) -> None:
        if stamp < self.last[key] - 0.5:
            self.reset(f"stamp jumped back {self.last[key] - stamp:.3f} s on {key}")
        else:
            self.rejected += 1
            self.problem = f"{key}: stamp not increasing"

    def start_worker(self, on_estimate: Callable[[object, object], None], process: bool = False) -> None:
        self.on_estimate = on_estimate  # called at once, on the caller's thread: the fake has no worker

    def wait_idle(self, timeout: float | None = None) -> bool:
        return True

    def close(self) -> None:
        self.closed = True

    def add_com(
        self, stamp: float, position: object, velocity: tuple[float, float, float], tag: object = None
    ) -> object:
        got = self._add_com(stamp, velocity)
        if got is not None:
            self.on_estimate(got, tag)
        return None

    def _add_com(self, stamp: float, velocity: tuple[float, float, float]) -> object:
        if self.fail_with is not None:
            raise self.fail_with
        if not stamp > self.last["com"]:
            self._reject_or_reset("com", stamp)
        self.last["com"] = stamp
        if math.isnan(self.t0):
            self.t0 = stamp
        self.vx.append(velocity[0])
        if len(self.vx) < self.samples_per_step:
            return None
        self.steps += 1
        cov = np.array([[0.01**2, 1e-6], [1e-6, math.radians(0.5) ** 2]])
        self._estimate = est.IntentEstimate(
            stamp=stamp,
            speed=float(np.mean(self.vx)),
            slope=self.slope,
            covariance=cov,
            confidence=min(1.0, 0.4 * self.steps),
            steps=self.steps,
            in_library=True,
            flags=(),
        )
        self.vx = []
        return self._estimate

    def actuation(self, stamp: float) -> object:
        if self.steps < 2 or self.stale_streams(stamp):
            return None
        w = 2 * math.pi / (2 * STEP_TIME)
        phase = (stamp - self.t0) / (2 * STEP_TIME)

        def leg(offset: float) -> object:
            arg = w * (stamp - self.t0) + offset
            length = 1.0 + 0.005 * math.sin(arg)
            rate = 0.005 * w * math.cos(arg)
            if self.nan_actuation:
                length = math.nan
            return est.LegActuation(length, rate, 700.0 + 100 * math.sin(arg), math.sin(arg) > 0)

        return est.ActuationReference(stamp, leg(0.0), leg(math.pi), phase % 1.0, 0.3, 0.99, 1.01)

    def stale_streams(self, now: float) -> tuple[str, ...]:
        if self.never_stale:
            return ()
        return tuple(k for k, t in self.last.items() if now - t > self.config.stale_timeout)

    @property
    def estimate(self) -> object:
        return self._estimate

    @property
    def status(self) -> object:
        w = self.wearer
        state = "waiting" if self.steps == 0 else ("tracking" if self.steps < 2 else "locked")
        kappa = w.leg_stiffness * w.leg_length / (w.body_mass * 9.81)
        return est.EstimatorStatus(
            state,
            self.steps,
            self.rejected,
            self.resets,
            self.problem,
            kappa,
            self.library.dimensionless_stiffness,
        )

    @property
    def followed_library(self) -> GaitLibrary:
        return self.library

    def reset(self, reason: str) -> None:
        self.resets += 1
        self.problem = reason
        self.steps, self.vx, self.t0, self._estimate = 0, [], math.nan, None
        self.last = dict.fromkeys(self.last, -math.inf)


# ------------------------------------------------------------------------------------------------ library
def tiny_library(source: str = "<tiny test library>") -> GaitLibrary:
    """A valid 3 x 3 library whose gaits obey Eqs 14 and 15 exactly (free lengths 0.9924..1.01 m)."""
    speeds, slopes = np.array([1.0, 1.25, 1.5]), np.radians([-5.0, 0.0, 5.0])
    ns, nt = speeds.size, slopes.size
    t_td, t_lo, t_end = 0.12, 0.25, 0.5
    l_ms, beta_a, beta_b = 1.0, 0.04, 0.02
    l_lo, l_td = l_ms + beta_a * t_lo, l_ms - beta_b * (t_end - t_td)  # Eq 14, Eq 15
    values = {
        "x_i": 0.0,
        "y_i": 0.97,
        "xdot_i": 1.2,
        "free_length_ms": l_ms,
        "free_length_td": l_td,
        "length_td": 0.98,
        "free_length_lo": l_lo,
        "length_lo": 1.0,
        "beta_a": beta_a,
        "beta_b": beta_b,
        "touchdown_angle": 1.2,
    }
    params = np.broadcast_to(np.array([values[n] for n in PARAM_NAMES]), (ns, nt, 11)).copy()
    channels = REQUIRED_CHANNELS
    phases = (40, 30, 40)
    t = np.concatenate(
        [
            np.linspace(0, t_td, phases[0]),
            np.linspace(t_td, t_lo, phases[1]),
            np.linspace(t_lo, t_end, phases[2]),
        ]
    )
    tmpl = np.zeros((len(channels), t.size))
    tmpl[0] = t
    tmpl[1] = 1.2 * t
    tmpl[2] = 0.97
    tmpl[3] = 1.2
    a_on, b_on = t <= t_lo, t >= t_td
    tmpl[9] = np.where(a_on, l_ms + beta_a * t, np.nan)
    tmpl[10] = np.where(b_on, l_td + beta_b * (t - t_td), np.nan)
    tmpl[11] = np.where(a_on, 0.98, np.nan)
    tmpl[12] = np.where(b_on, 0.98, np.nan)
    return GaitLibrary(
        format_version=1,
        package_version="test",
        build_settings=json.dumps({"made_by": "test_intent_node.tiny_library"}),
        mass=80.0,
        stiffness=20000.0,
        gravity=9.81,
        nominal_length=1.0,
        speeds=speeds,
        slopes=slopes,
        param_names=PARAM_NAMES,
        params=params,
        feasible=np.ones((ns, nt), dtype=bool),
        reason=np.full((ns, nt), "", dtype="<U8"),
        events=np.broadcast_to(np.array([t_td, t_lo, t_end]), (ns, nt, 3)).copy(),
        step_length=np.full((ns, nt), 0.6),
        cost=np.zeros((ns, nt)),
        tie_break_value=np.zeros((ns, nt)),
        residual_eq=np.zeros((ns, nt, 6)),
        residual_ineq=np.zeros((ns, nt, 3)),
        min_grf_margin=np.full((ns, nt), 0.01),
        slope_limits=np.tile(slopes[[0, -1]], (ns, 1)),
        template_phase_samples=np.array(phases, dtype=np.int64),
        template_channels=channels,
        templates=np.broadcast_to(tmpl.astype(np.float32), (ns, nt, len(channels), t.size)).copy(),
        source=source,
    )


# ------------------------------------------------------------------------------------------------ harness
def stamp_of(t: float) -> Time:
    ns = round(t * 1e9)  # whole nanoseconds first, so that 13.9999999999 becomes 14 s, not 13 s
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def seconds(stamp: Time) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


class Feeder(Node):
    """Publishes a walk like a bag player (reliable QoS) and collects everything the node publishes."""

    def __init__(self, context: object) -> None:
        super().__init__("feeder", context=context)
        reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self.pub_com = self.create_publisher(Odometry, "com", reliable)
        self.pub_grf = {
            s: self.create_publisher(WrenchStamped, f"grf/{s}", reliable) for s in ("left", "right")
        }
        self.pub_clock = self.create_publisher(Clock, "/clock", 10)
        keep = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
        self.intent: list[TwistWithCovarianceStamped] = []
        self.actuation: list[JointState] = []
        self.preview: list[JointTrajectory] = []
        self.diagnostics: list[DiagnosticArray] = []
        self.create_subscription(TwistWithCovarianceStamped, "intent", self.intent.append, keep)
        self.create_subscription(JointState, "actuation", self.actuation.append, keep)
        self.create_subscription(JointTrajectory, "actuation/preview", self.preview.append, keep)
        self.create_subscription(DiagnosticArray, "diagnostics", self.diagnostics.append, keep)

    def com(self, t: float, frame: str = "odom", child: str = "odom") -> None:
        msg = Odometry()
        msg.header.stamp, msg.header.frame_id, msg.child_frame_id = stamp_of(t), frame, child
        msg.pose.pose.position.x = TRUE_SPEED * t
        msg.pose.pose.position.z = 0.97 + 0.02 * math.cos(2 * math.pi * t / STEP_TIME)
        msg.twist.twist.linear.x = TRUE_SPEED + 0.05 * math.sin(2 * math.pi * t / STEP_TIME)
        msg.twist.twist.linear.z = -0.02 * 2 * math.pi / STEP_TIME * math.sin(2 * math.pi * t / STEP_TIME)
        self.pub_com.publish(msg)

    def com_vectors(self, t: float, p: np.ndarray, v: np.ndarray) -> None:
        msg = Odometry()
        msg.header.stamp, msg.header.frame_id, msg.child_frame_id = stamp_of(t), "odom", "odom"
        pos, lin = msg.pose.pose.position, msg.twist.twist.linear
        pos.x, pos.y, pos.z = (float(c) for c in p)
        lin.x, lin.y, lin.z = (float(c) for c in v)
        self.pub_com.publish(msg)

    def grf_vector(self, t: float, side: str, f: np.ndarray) -> None:
        msg = WrenchStamped()
        msg.header.stamp, msg.header.frame_id = stamp_of(t), "odom"
        force = msg.wrench.force
        force.x, force.y, force.z = (float(c) for c in f)
        self.pub_grf[side].publish(msg)

    def grf(self, t: float, side: str, frame: str = "odom") -> None:
        msg = WrenchStamped()
        msg.header.stamp, msg.header.frame_id = stamp_of(t), frame
        msg.wrench.force.z = 400.0 + 300.0 * math.sin(
            2 * math.pi * t / STEP_TIME + (0 if side == "left" else 1)
        )
        self.pub_grf[side].publish(msg)


@dataclass
class Rig:
    node: IntentNode
    feeder: Feeder
    executor: object

    def feed(
        self,
        times: np.ndarray,
        streams: tuple[str, ...] = ("com", "grf/left", "grf/right"),
        frame: str = "odom",
    ) -> None:
        """Publish one sample per stream at each time and spin until the node has taken them all."""
        names = ("com", "grf/left", "grf/right")
        base = self.node.samples_received
        want = [b + (len(times) if s in streams else 0) for b, s in zip(base, names)]
        for i, t in enumerate(times):
            t = float(t)
            if "grf/left" in streams:
                self.feeder.grf(t, "left", frame)
            if "grf/right" in streams:
                self.feeder.grf(t, "right", frame)
            if "com" in streams:
                self.feeder.com(t, frame, frame)
            target = [b + (i + 1 if s in streams else 0) for b, s in zip(base, names)]
            ok = spin_until(
                self.executor,
                lambda tg=target: all(a >= b for a, b in zip(self.node.samples_received, tg)),
                timeout=2.0,
            )
            assert ok, f"node did not receive sample {i}: {self.node.samples_received} < {target}"
        assert list(self.node.samples_received) == want

    def play(self, samples: list[tuple[float, str, np.ndarray, np.ndarray | None]]) -> None:
        """Publish walks.Walk.samples() in order, spinning until the node has taken each one."""
        index = {"com": 0, "left": 1, "right": 2}
        want = list(self.node.samples_received)
        for stamp, stream, vec, vel in samples:
            if stream == "com":
                self.feeder.com_vectors(stamp, vec, vel)
            else:
                self.feeder.grf_vector(stamp, stream, vec)
            want[index[stream]] += 1
            if stream == "com":  # one spin per com sample keeps the queues short
                ok = spin_until(
                    self.executor,
                    lambda: all(a >= b for a, b in zip(self.node.samples_received, want)),
                    timeout=2.0,
                )
                assert ok, f"node did not receive all samples: {self.node.samples_received} < {want}"
                # and has matched the step it completes, as a node fed in real time would have by the next
                # sample (this feed is as fast as DDS goes: the worker would otherwise fall behind it)
                assert self.node.flush(2.0)

    def diagnostics(self) -> tuple[DiagnosticStatus, dict[str, str]]:
        """Ask the node for a diagnostics message now and return its status and key/values as received."""
        n = len(self.feeder.diagnostics)
        self.node.publish_diagnostics()
        assert spin_until(self.executor, lambda: len(self.feeder.diagnostics) > n, timeout=2.0)
        status = self.feeder.diagnostics[-1].status[0]
        return status, {kv.key: kv.value for kv in status.values}

    def drain(self, seconds_: float = 0.1) -> None:
        spin_for(self.executor, seconds_)


def make_rig(
    ros_context: object,
    executor: object,
    overrides: list[Parameter] | None = None,
    factory: Callable[..., object] | None = None,
    library: GaitLibrary | None = None,
) -> Rig:
    lib = library or tiny_library()
    node = IntentNode(
        context=ros_context,
        parameter_overrides=overrides or [],
        library_loader=lambda path: lib,
        estimator_factory=factory or FakeEstimator,
    )
    feeder = Feeder(ros_context)
    executor.add_node(node)
    executor.add_node(feeder)
    # discovery: wait until the node's subscriptions see the feeder's publishers and vice versa
    assert spin_until(
        executor,
        lambda: (
            feeder.pub_com.get_subscription_count() >= 1
            and all(p.get_subscription_count() >= 1 for p in feeder.pub_grf.values())
            and node.count_subscribers("actuation") >= 1
            and node.count_subscribers("intent") >= 1
        ),
        timeout=5.0,
    ), "DDS discovery between the node and the feeder did not complete"
    return Rig(node, feeder, executor)


@pytest.fixture
def rig(ros_context: object, executor: object) -> Iterator[Rig]:
    yield make_rig(ros_context, executor)


RATE = 200.0  # Hz per stream in these tests (the node is timed at 1 kHz in test_node_process)


def walk_times(start: float, duration: float) -> np.ndarray:
    return start + np.arange(round(duration * RATE)) / RATE


# ----------------------------------------------------------------------------------------------- pure helpers
def test_intent_covariance_is_the_jacobian_transform_of_speed_slope() -> None:
    speed, slope = 1.3, math.radians(-6.0)
    cov = np.array([[0.02**2, 3e-5], [3e-5, 0.01**2]])

    def twist(v: float, th: float) -> np.ndarray:
        return np.array([v * math.cos(th), v * math.sin(th)])

    h = 1e-6  # central differences: an independent Jacobian
    jac = np.column_stack(
        [
            (twist(speed + h, slope) - twist(speed - h, slope)) / (2 * h),
            (twist(speed, slope + h) - twist(speed, slope - h)) / (2 * h),
        ]
    )
    want = jac @ cov @ jac.T
    out = conv.intent_covariance(speed, slope, cov).reshape(6, 6)
    np.testing.assert_allclose(out[np.ix_([0, 2], [0, 2])], want, rtol=1e-6, atol=1e-12)
    for k in (1, 3, 4, 5):
        assert out[k, k] == conv.UNESTIMATED_VARIANCE
    off = out.copy()
    off[np.ix_([0, 2], [0, 2])] = 0.0
    np.fill_diagonal(off, 0.0)
    assert not off.any(), "unestimated rows must not correlate with anything"


def test_step_preview_is_continuous_piecewise_linear_and_scaled() -> None:
    lib = tiny_library()
    wearer = est.WearerScaling(leg_length=0.81)
    pv = conv.step_preview(lib, wearer, 1.2 * 0.9, 0.0)
    assert pv is not None
    s = 0.81
    times, lengths, rates = np.array(pv.times), np.array(pv.lengths), np.array(pv.rates)
    np.testing.assert_allclose(times[1:], np.array([0.12, 0.25, 0.5]) * math.sqrt(s), rtol=1e-12)
    assert lengths[0, 0] == pytest.approx(1.0 * s)  # stance leg at mid-stance: free_length_ms
    assert lengths[1, 1] == pytest.approx((1.0 - 0.02 * 0.38) * s)  # leg B touches down at free_length_td
    assert lengths[2, 0] == pytest.approx((1.0 + 0.04 * 0.25) * s)  # leg A lifts off at free_length_lo
    # every segment's start + rate * duration reaches the next breakpoint (Eqs 4, 9, 14, 15 and the swing)
    for leg in (0, 1):
        for k in range(3):
            reached = lengths[k, leg] + rates[k, leg] * (times[k + 1] - times[k])
            assert reached == pytest.approx(lengths[k + 1, leg], abs=1e-9), (leg, k)
    # periodicity with the legs' roles swapped: B ends where A started and A ends where B started
    assert lengths[3, 1] == pytest.approx(lengths[0, 0], abs=1e-9)
    assert lengths[3, 0] == pytest.approx(lengths[0, 1], abs=1e-9)
    assert rates[3, 1] == pytest.approx(rates[0, 0]) and rates[3, 0] == pytest.approx(rates[0, 1])
    msg = conv.preview_message(pv, "right", stamp_of(5.0))
    assert msg.joint_names == ["left_leg", "right_leg"]
    assert msg.points[0].positions[1] == pytest.approx(lengths[0, 0])  # right leg is the stance leg
    assert msg.points[-1].time_from_start.nanosec == round(times[-1] * 1e9)


def test_actuation_guard_bounds_come_from_the_library_scaled_to_the_wearer() -> None:
    guard = conv.actuation_guard(tiny_library(), est.WearerScaling(leg_length=0.9))
    assert guard.low == pytest.approx((1.0 - 0.02 * 0.38) * 0.9, rel=1e-6)
    assert guard.high == pytest.approx((1.0 + 0.04 * 0.25) * 0.9, rel=1e-6)
    ok = est.LegActuation(0.9, 0.01, 500.0, True)
    ref = est.ActuationReference(1.0, ok, ok, 0.1, 0.3, 0.9, 0.9)
    assert guard.problem(ref) is None
    too_long = dataclasses.replace(ref, right=est.LegActuation(1.2, 0.0, 0.0, True))
    assert "right free length" in guard.problem(too_long)
    nan = dataclasses.replace(ref, left=est.LegActuation(0.9, math.inf, 0.0, True))
    assert "non-finite" in guard.problem(nan)


# ------------------------------------------------------------------------------------------------ node
def test_walk_gives_intent_actuation_and_diagnostics(rig: Rig) -> None:
    times = walk_times(100.0, 2.6)  # 5 fake steps of 0.5 s
    rig.feed(times)
    rig.drain()
    f = rig.feeder
    # intent: once per step, stamped with the com sample that completed the step, v cos th / v sin th
    assert len(f.intent) == 5
    com_stamps = set(np.round(times, 6))
    for msg in f.intent:
        assert msg.header.frame_id == "odom"
        assert round(seconds(msg.header.stamp), 6) in com_stamps
        vx, vz = msg.twist.twist.linear.x, msg.twist.twist.linear.z
        assert math.hypot(vx, vz) == pytest.approx(TRUE_SPEED, abs=0.01)
        assert math.atan2(vz, vx) == pytest.approx(TRUE_SLOPE, abs=1e-9)
        cov = np.array(msg.twist.covariance).reshape(6, 6)
        assert cov[1, 1] == 1e6 and cov[0, 0] > 0 and cov[2, 2] > 0
    # actuation: every com sample after the lock (2 steps = 200 samples), with that sample's stamp
    lock = 2 * 100
    assert len(f.actuation) == len(times) - lock + 1
    stamps = np.array([seconds(m.header.stamp) for m in f.actuation])
    np.testing.assert_allclose(stamps, times[lock - 1 :], atol=1e-8)
    pos = np.array([list(m.position) for m in f.actuation])
    vel = np.array([list(m.velocity) for m in f.actuation])
    assert all(m.name == ["left_leg", "right_leg"] for m in f.actuation)
    assert np.isfinite(pos).all() and np.isfinite(vel).all()
    assert pos.min() >= rig.node._guard.low - 1e-3 and pos.max() <= rig.node._guard.high + 1e-3
    # velocity is d/dt position: compare the mid-point rate with the finite difference
    fd = np.diff(pos, axis=0) / np.diff(stamps)[:, None]
    mid = 0.5 * (vel[1:] + vel[:-1])
    np.testing.assert_allclose(fd, mid, atol=2e-4)
    # preview once per step once locked
    assert 1 <= len(f.preview) <= 4
    assert all(len(p.points) == 4 and p.joint_names == ["left_leg", "right_leg"] for p in f.preview)
    status, kv = rig.diagnostics()
    assert status.level == DiagnosticStatus.OK, status.message
    assert float(kv["speed [m/s]"]) == pytest.approx(TRUE_SPEED, abs=0.01)
    assert float(kv["slope [deg]"]) == pytest.approx(4.0, abs=0.01)
    assert float(kv["slope std [deg]"]) == pytest.approx(0.5, abs=0.01)
    assert kv["steps seen"] == "5" and kv["state"] == "locked"
    assert kv["samples received (com, grf/left, grf/right)"] == f"{len(times)}, {len(times)}, {len(times)}"
    assert float(kv["callback mean [us]"]) > 0 and float(kv["callback max [us]"]) >= float(
        kv["callback mean [us]"]
    )
    assert "tiny test library" in kv["library"]


def test_wrong_frame_is_rejected_with_a_warning_naming_the_expected_frame(rig: Rig) -> None:
    rig.feed(walk_times(10.0, 0.2), frame="map")
    status, kv = rig.diagnostics()
    assert kv["rejected wrong frame"] == str(3 * 40)
    assert kv["state"] == "waiting" and kv["steps seen"] == "0"  # nothing reached the estimator
    assert status.level == DiagnosticStatus.WARN
    assert "frame_id must be 'odom'" in status.message
    assert not rig.feeder.actuation and not rig.feeder.intent


def test_child_frame_must_be_the_world_frame(rig: Rig) -> None:
    rig.feeder.com(1.0, "odom", "base_link")
    assert spin_until(rig.executor, lambda: rig.node.samples_received[0] == 1)
    _, kv = rig.diagnostics()
    assert kv["rejected wrong frame"] == "1"


def test_stale_stream_withholds_actuation_with_error_and_recovers(rig: Rig) -> None:
    rig.feed(walk_times(50.0, 1.2))
    rig.drain()
    n = len(rig.feeder.actuation)
    assert n > 0
    # grf/left falls silent (in stamps) while com and grf/right continue: the estimator withholds actuation
    rig.feed(walk_times(51.2, 0.5), streams=("com", "grf/right"))
    rig.drain()
    got = len(rig.feeder.actuation) - n
    assert got <= 0.25 * RATE + 1, f"{got} actuation messages after grf/left went stale"
    status, kv = rig.diagnostics()
    assert status.level == DiagnosticStatus.ERROR
    assert "grf/left" in kv["stale streams"] and "actuation withheld" in status.message
    # everything silent on the node clock: the stream monitor flags all three
    spin_for(rig.executor, 0.45)
    status, kv = rig.diagnostics()
    assert status.level == DiagnosticStatus.ERROR
    assert kv["stale streams"].count("/") >= 2 and "com" in kv["stale streams"]
    # data returns: actuation resumes, diagnostics recover
    n = len(rig.feeder.actuation)
    rig.feed(walk_times(51.7, 0.3))
    rig.drain()
    assert len(rig.feeder.actuation) - n >= 0.3 * RATE - 2
    status, kv = rig.diagnostics()
    assert status.level == DiagnosticStatus.OK, status.message
    assert kv["stale streams"] == ""


def test_node_withholds_actuation_when_a_stream_stops_even_if_the_estimator_does_not(
    ros_context: object, executor: object
) -> None:
    rig = make_rig(
        ros_context, executor, factory=lambda lib, w, c: FakeEstimator(lib, w, c, never_stale=True)
    )
    rig.feed(walk_times(5.0, 1.1))
    rig.drain()
    n = len(rig.feeder.actuation)
    assert n == 21
    spin_for(rig.executor, 0.4)  # grf streams silent on the node clock ...
    rig.feed(walk_times(6.1, 0.2), streams=("com",))  # ... while com goes on
    rig.drain()
    assert len(rig.feeder.actuation) == n
    status, kv = rig.diagnostics()
    assert status.level == DiagnosticStatus.ERROR and kv["stale streams"] == "grf/left, grf/right"


def test_non_finite_actuation_is_dropped_and_counted(ros_context: object, executor: object) -> None:
    rig = make_rig(
        ros_context, executor, factory=lambda lib, w, c: FakeEstimator(lib, w, c, nan_actuation=True)
    )
    rig.feed(walk_times(5.0, 1.1))
    rig.drain()
    assert not rig.feeder.actuation
    assert len(rig.feeder.intent) == 2
    _, kv = rig.diagnostics()
    assert int(kv["dropped actuation"]) == len(walk_times(5.0, 1.1)) - 200 + 1


def test_estimator_exception_is_contained_and_reported(ros_context: object, executor: object) -> None:
    def broken(lib: GaitLibrary, w: object, c: object) -> FakeEstimator:
        return FakeEstimator(lib, w, c, fail_with=RuntimeError("boom"))

    rig = make_rig(ros_context, executor, factory=broken)
    rig.feed(walk_times(5.0, 0.1))
    status, kv = rig.diagnostics()
    assert status.level == DiagnosticStatus.ERROR
    assert kv["internal errors"] == str(int(0.1 * RATE))
    assert not rig.feeder.actuation


def test_backwards_stamp_jump_resets_and_the_node_keeps_going(rig: Rig) -> None:
    rig.feed(walk_times(200.0, 1.2))
    rig.feed(walk_times(100.0, 1.2))  # bag --loop: stamps start over
    rig.drain(0.15)  # the stale timer notices the reset and logs it
    status, kv = rig.diagnostics()
    assert kv["estimator resets"] == "1"
    assert kv["stale streams"] == ""  # the node's "now" followed the jump back
    assert status.level == DiagnosticStatus.OK, status.message
    late = [m for m in rig.feeder.actuation if seconds(m.header.stamp) < 150.0]
    assert len(late) == int(1.2 * RATE) - 200 + 1


def test_out_of_range_parameters_are_refused_with_the_range(rig: Rig) -> None:
    node = rig.node
    result = node.set_parameters([Parameter("body_mass", value=-5.0)])[0]
    assert not result.successful
    assert "20" in result.reason and "250" in result.reason
    result = node.set_parameters([Parameter("leg_length", value=math.nan)])[0]
    assert not result.successful
    result = node.set_parameters([Parameter("world_frame", value="")])[0]
    assert not result.successful and "world_frame" in result.reason
    assert node.get_parameter("body_mass").value == 80.0
    desc = node.describe_parameter("leg_stiffness")
    # 0 is "unset" (the estimator finds the stiffness), so the ROS range starts at 0 and the text says so
    assert desc.floating_point_range[0].from_value == 0.0 and "N/m" in desc.description
    assert "0 (unset) or [1000, 200000] N/m" in desc.description
    low = node.set_parameters([Parameter("leg_stiffness", value=500.0)])[0]
    assert not low.successful and "0 (unset) or [1000, 200000]" in low.reason
    assert node.get_parameter("leg_stiffness").value == 0.0
    # an accepted change rebuilds the estimator with the new wearer
    old = node.estimator
    assert node.set_parameters([Parameter("body_mass", value=70.0)])[0].successful
    assert node.estimator is not old and node.estimator.wearer.body_mass == 70.0
    assert node.set_parameters([Parameter("world_frame", value="map")])[0].successful
    rig.feed(walk_times(3.0, 0.05), frame="map")
    _, kv = rig.diagnostics()
    assert kv["rejected wrong frame"] == "0" and kv["world frame"] == "map"


def test_com_source_presets_and_their_overrides_reach_the_estimator(rig: Rig) -> None:
    node = rig.node
    cfg = node.estimator.config  # the default com_source, imu: a vertical offset and a horizontal scale
    assert (cfg.bias_vertical_sd, cfg.bias_scale_sd) == pytest.approx((0.02, 0.02))
    assert node.set_parameters([Parameter("com_source", value="odometry")])[0].successful
    cfg = node.estimator.config
    assert cfg.bias_vertical_sd == 0.0 and cfg.bias_vertical_walk == 0.0
    assert cfg.bias_scale_sd == pytest.approx(0.02) and cfg.bias_scale_walk > 0.0
    assert node.set_parameters([Parameter("com_source", value="motion_capture")])[0].successful
    assert (node.estimator.config.bias_vertical_sd, node.estimator.config.bias_scale_sd) == (0.0, 0.0)
    result = node.set_parameters([Parameter("com_source", value="gps")])[0]
    assert not result.successful and "motion_capture, imu, odometry" in result.reason
    # the sds override the preset; -1 is the preset's, other negatives are refused
    assert node.set_parameters([Parameter("com_offset_sd", value=0.03)])[0].successful
    assert node.estimator.config.bias_vertical_sd == pytest.approx(0.03)
    assert node.estimator.config.bias_scale_sd == 0.0  # still motion_capture's
    result = node.set_parameters([Parameter("com_offset_sd", value=-0.01)])[0]
    assert not result.successful and "-1 or [0, 0.5] m/s" in result.reason
    assert node.set_parameters([Parameter("com_offset_sd", value=-1.0)])[0].successful
    assert node.estimator.config.bias_vertical_sd == 0.0
    assert node.set_parameters([Parameter("com_scale_sd", value=0.05)])[0].successful
    assert node.estimator.config.bias_scale_sd == pytest.approx(0.05)


def test_runtime_library_change_is_refused_when_the_file_is_bad(rig: Rig, tmp_path: pathlib.Path) -> None:
    from dualslip_ros.library.gait_library import load_library

    rig.node._load = load_library  # the real loader for this test
    bad = tmp_path / "broken.npz"
    bad.write_bytes(b"not a zip")
    result = rig.node.set_parameters([Parameter("library", value=str(bad))])[0]
    assert not result.successful and "broken.npz" in result.reason
    good = tmp_path / "tiny.npz"
    save_library(tiny_library(), good)
    assert rig.node.set_parameters([Parameter("library", value=str(good))])[0].successful
    _, kv = rig.diagnostics()
    assert str(good) in kv["library"]


def test_out_of_range_startup_value_raises_a_parameter_error(ros_context: object) -> None:
    with pytest.raises(ParameterError, match=r"body_mass = -5\.0 is out of range \[20, 250\] kg"):
        IntentNode(
            context=ros_context,
            parameter_overrides=[Parameter("body_mass", value=-5.0)],
            library_loader=lambda p: tiny_library(),
            estimator_factory=FakeEstimator,
        )
    with pytest.raises(ParameterError, match=r"write 70\.0"):
        IntentNode(
            context=ros_context,
            parameter_overrides=[Parameter("body_mass", value=70)],
            library_loader=lambda p: tiny_library(),
            estimator_factory=FakeEstimator,
        )


def test_wearer_far_from_the_library_warns(ros_context: object, executor: object) -> None:
    rig = make_rig(ros_context, executor, overrides=[Parameter("leg_stiffness", value=60000.0)])
    rig.feed(walk_times(0.0, 1.2))
    status, kv = rig.diagnostics()
    assert status.level == DiagnosticStatus.WARN
    assert "dimensionless stiffness" in status.message
    assert float(kv["dimensionless stiffness (wearer)"]) == pytest.approx(60000.0 / (80 * 9.81), rel=1e-3)


def test_sim_time_drives_the_stale_check(ros_context: object, executor: object) -> None:
    rig = make_rig(ros_context, executor, overrides=[Parameter("use_sim_time", value=True)])
    clock = Clock()

    def tick(t: float) -> None:
        clock.clock = stamp_of(t)
        rig.feeder.pub_clock.publish(clock)

    assert spin_until(rig.executor, lambda: rig.feeder.pub_clock.get_subscription_count() >= 1)
    tick(20.0)
    rig.feed(walk_times(20.0, 0.1))
    tick(20.1)
    spin_for(rig.executor, 0.4)  # wall time passes, sim time does not: nothing is stale
    _, kv = rig.diagnostics()
    assert kv["stale streams"] == ""
    for k in range(1, 8):  # sim time advances 0.35 s without data
        tick(20.1 + 0.05 * k)
        spin_for(rig.executor, 0.03)
    status, kv = rig.diagnostics()
    assert status.level == DiagnosticStatus.ERROR and "com" in kv["stale streams"]
    assert abs(seconds(rig.feeder.diagnostics[-1].header.stamp) - 20.45) < 0.06  # stamped in sim time


# --------------------------------------------------------------------------------------------- real estimator
def _real_library_path() -> pathlib.Path:
    """$DUALSLIP_TEST_LIBRARY when set, else the embedded default library."""
    env = os.environ.get("DUALSLIP_TEST_LIBRARY")
    return pathlib.Path(env) if env else REPO / "dualslip_ros" / "data" / "gait_library.npz"


def test_real_estimator_on_a_synthesised_walk(ros_context: object, executor: object) -> None:
    """The node with the real estimator and library: intent near the truth, sane actuation, diagnostics."""
    path = _real_library_path()
    from dualslip_ros.estimator.intent_estimator import IntentEstimator
    from dualslip_ros.library.gait_library import load_library

    import walks

    lib = load_library(path)
    # the feasible cell nearest the middle of the feasible region, walked for 12 steps at 250 Hz
    ii, jj = np.nonzero(lib.feasible)
    k = int(
        np.argmin(
            (ii - ii.mean()) ** 2 / max(np.ptp(ii), 1) ** 2 + (jj - jj.mean()) ** 2 / max(np.ptp(jj), 1) ** 2
        )
    )
    speed, slope = float(lib.speeds[ii[k]]), float(lib.slopes[jj[k]])
    walk = walks.make_walk(lib, [(speed, slope)] * 12, rate=250.0, seed=3)
    overrides = [
        Parameter("body_mass", value=float(lib.mass)),
        Parameter("leg_length", value=float(lib.nominal_length)),
        Parameter("leg_stiffness", value=float(lib.stiffness)),
    ]
    rig = make_rig(ros_context, executor, overrides=overrides, factory=IntentEstimator, library=lib)
    rig.play(walk.samples())
    rig.drain()
    f = rig.feeder
    assert f.intent, "no intent published over 12 steps"
    last = f.intent[-1]
    cov = np.array(last.twist.covariance).reshape(6, 6)
    vx, vz = last.twist.twist.linear.x, last.twist.twist.linear.z
    est_speed, est_slope = math.hypot(vx, vz), math.atan2(vz, vx)
    sd_speed = math.sqrt(cov[0, 0] * math.cos(est_slope) ** 2 + cov[2, 2] * math.sin(est_slope) ** 2)
    assert abs(est_speed - speed) < max(0.05, 3 * sd_speed), (est_speed, speed)
    assert abs(math.degrees(est_slope - slope)) < 1.0, (math.degrees(est_slope), math.degrees(slope))
    com_stamps = {round(float(t) + 1e-7, 6) for t in walk.com_t}
    assert all(round(seconds(m.header.stamp), 6) in com_stamps for m in f.intent)
    # actuation: finite, within the library's free lengths, velocity = d/dt position inside a phase
    assert f.actuation, "the estimator never locked on an in-library walk"
    pos = np.array([list(m.position) for m in f.actuation])
    vel = np.array([list(m.velocity) for m in f.actuation])
    t = np.array([seconds(m.header.stamp) for m in f.actuation])
    assert np.isfinite(pos).all() and np.isfinite(vel).all()
    guard = conv.actuation_guard(lib, est.WearerScaling(lib.mass, lib.nominal_length, lib.stiffness))
    assert pos.min() >= guard.low - 1e-6 and pos.max() <= guard.high + 1e-6
    dt = np.diff(t)
    # the new gait is followed once its match is done on the estimator's worker, a few samples after the
    # completing sample: pairs of samples that may span that switch are no phase of one gait
    switch = np.array([seconds(m.header.stamp) for m in f.intent])
    after = t[:-1, None] - switch[None, :]
    near_switch = np.any((after >= -1e-9) & (after < SWITCH_WINDOW_S), axis=1)
    same_phase = (np.abs(np.diff(vel, axis=0)) < 1e-9) & (dt[:, None] < 0.01) & ~near_switch[:, None]
    fd = np.diff(pos, axis=0) / dt[:, None]
    assert same_phase.sum() > 0.5 * same_phase.size
    np.testing.assert_allclose(fd[same_phase], vel[1:][same_phase], atol=1e-4)
    status, kv = rig.diagnostics()
    assert kv["state"] == "locked", status.message
    assert float(kv["speed [m/s]"]) == pytest.approx(est_speed, abs=1e-3)
    assert str(path) in kv["library"] or lib.source in kv["library"]
