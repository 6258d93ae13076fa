"""Reliability: the cases the other modules do not cover, each a test that fails without the behaviour.

Covered elsewhere: the estimator's hypothesis tests, out-of-library walks and stamp order/looped
bags/far-future stamps in the estimator (test_estimator_robustness), library-file checks (test_library), a
missing library at start-up (test_node_process), build resumption and build_library's argument errors
(test_build), the recorder killed with SIGKILL (test_replay_record), the node's stale/frame/reset handling
with a fake estimator (test_intent_node). Here:

* node inputs: NaN, inf, 1e9 N, a pulling (negative) normal force and a CoM 10 m underground in every x/z
  field, through the ROS messages into the real estimator (y is ignored by the interface: harmless there); the
  wrong-frame warning is throttled and names the frame;
* the node with the real estimator: a looped bag resets and says so; one GRF stream dying and the CoM stalling
  stop the actuation within stale_timeout, diagnostics ERROR with the reason, automatic recovery;
* rates far from nominal (50 Hz, 5 kHz), bursts (at the estimator and at the node) and 20 % random dropouts;
* a run (flight phase) through the node: WARN, low confidence, clamped, no actuation;
* the node as a process refusing a truncated, wrong-version or hand-edited library in one stderr line;
* synth_walk, replay and report with malformed arguments: a clear message and exit code 2.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
import subprocess
import sys
import time
from collections.abc import Iterator

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from nav_msgs.msg import Odometry
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from test_intent_node import Rig, make_rig, seconds, stamp_of, tiny_library

from dualslip_ros.estimator.intent_estimator import EstimatorConfig, IntentEstimator
from dualslip_ros.library.gait_library import GaitLibrary, load_library, save_library
from dualslip_ros.tools.processes import child_env

from conftest import spin_for, spin_until, test_domain
from walks import Walk, feed_samples, make_walk, running

ROS_DOMAIN_ID = test_domain(55)
REPO = pathlib.Path(__file__).resolve().parents[1]
DEG = math.pi / 180.0
SPEED, SLOPE = 1.25, 2.0 * DEG
STALE = EstimatorConfig().stale_timeout  # 0.25 s: the node's stale_timeout parameter defaults to the same


@pytest.fixture(scope="module")
def lib() -> GaitLibrary:
    return load_library(None)


@pytest.fixture(scope="module")
def walk(lib: GaitLibrary) -> Walk:
    """Nine steps at 200 Hz: enough to lock (3 steps) and to see what happens after a fault."""
    return make_walk(lib, [(SPEED, SLOPE)] * 9, rate=200.0, seed=31)


def _play(est: IntentEstimator, samples: list) -> tuple[list, list]:
    return feed_samples(est, samples, actuation=True)


def _assert_finite(estimates: list, refs: list) -> None:
    for e in estimates:
        assert math.isfinite(e.speed) and math.isfinite(e.slope) and np.isfinite(e.covariance).all()
        assert 0.0 <= e.confidence <= 1.0
    for r in refs:
        for leg in (r.left, r.right):
            assert math.isfinite(leg.free_length) and math.isfinite(leg.free_length_rate)
            assert math.isfinite(leg.axial_force)


# The slope tolerance: on this 200 Hz walk with the noise the estimator assumes (2 % BW, 0.02 m/s) the match,
# which fits the gait family's three coordinates too, scatters by about 0.2 deg per step, and the filter
# follows the last few steps (0.5 deg of intent change allowed per step): 0.24-0.40 deg measured.
def _assert_tracks(estimates: list, speed_tol: float = 0.02, slope_tol_deg: float = 0.5) -> None:
    assert len(estimates) >= 4, f"only {len(estimates)} estimates"
    last = estimates[-3:]
    assert all(abs(e.speed - SPEED) < speed_tol for e in last), [e.speed for e in last]
    assert all(abs(e.slope - SLOPE) < slope_tol_deg * DEG for e in last), [
        math.degrees(e.slope) for e in last
    ]


# ------------------------------------------------------------------------------------------ estimator: values
def test_pulling_normal_force_is_rejected_and_the_walk_tracks(lib: GaitLibrary, walk: Walk) -> None:
    """The ground only pushes: a normal GRF below -max_pull_bw body weights is a sensor fault."""
    samples = walk.samples()
    picked = [n for n, s in enumerate(samples) if s[1] != "com"][50::97][:12]
    for n in picked:
        stamp, stream, vec, vel = samples[n]
        samples[n] = (stamp, stream, np.array([vec[0], vec[1], -2000.0]), vel)
    probe = IntentEstimator(lib)
    _play(probe, samples[: picked[0] + 1])
    assert probe.status.rejected_samples == 1 and "pulls into the ground" in probe.status.last_problem
    est = IntentEstimator(lib)
    estimates, refs = _play(est, samples)
    assert est.status.rejected_samples == len(picked)
    _assert_finite(estimates, refs)
    _assert_tracks(estimates)
    assert est.status.state == "locked"


def test_com_far_underground_is_rejected_and_a_real_odometry_jump_costs_one_sample(
    lib: GaitLibrary, walk: Walk
) -> None:
    samples = walk.samples()
    coms = [n for n, s in enumerate(samples) if s[1] == "com"]
    glitches = coms[40::150][:6]
    for n in glitches:  # one sample 10 m underground, the next ones where they belong
        stamp, stream, vec, vel = samples[n]
        samples[n] = (stamp, stream, vec - np.array([0.0, 0.0, 11.0]), vel)
    est = IntentEstimator(lib)
    probe = IntentEstimator(lib)
    _play(probe, samples[: glitches[0] + 1])
    assert (
        probe.status.rejected_samples == 1 and "from where the previous sample" in probe.status.last_problem
    )
    estimates, refs = _play(est, samples)
    assert est.status.rejected_samples == len(glitches)
    _assert_finite(estimates, refs)
    _assert_tracks(estimates)
    # A source that restarts its odometry 20 m away: one sample is refused, the rest is accepted.
    mid = walk.com_t[walk.com_t.size // 2]
    jumped = [
        (t, s, v + np.array([20.0, 0.0, 0.0]) if s == "com" and t > mid else v, w)
        for t, s, v, w in walk.samples()
    ]
    est = IntentEstimator(lib)
    estimates, refs = _play(est, jumped)
    assert est.status.rejected_samples == 1
    assert est.status.resets == 0
    _assert_tracks(estimates)


def test_nan_in_the_ignored_y_components_is_harmless(lib: GaitLibrary, walk: Walk) -> None:
    """The walk is sagittal (y components are ignored): NaN there neither leaks nor costs samples."""
    nan_y = [
        (t, s, np.array([v[0], np.nan, v[2]]), None if w is None else np.array([w[0], np.inf, w[2]]))
        for t, s, v, w in walk.samples()
    ]
    est = IntentEstimator(lib)
    estimates, refs = _play(est, nan_y)
    assert est.status.rejected_samples == 0
    _assert_finite(estimates, refs)
    _assert_tracks(estimates)


# ------------------------------------------------------------------------------------------- estimator: rates
def test_50_hz_gives_finite_clamped_estimates_near_the_truth(lib: GaitLibrary) -> None:
    w = make_walk(lib, [(SPEED, SLOPE)] * 9, rate=50.0, seed=11)
    est = IntentEstimator(lib)
    estimates, refs = _play(est, w.samples())
    _assert_finite(estimates, refs)
    _assert_tracks(estimates, speed_tol=0.05, slope_tol_deg=1.0)
    lo, hi = lib.speed_range
    assert all(lo <= e.speed <= hi and lib.slopes[0] <= e.slope <= lib.slopes[-1] for e in estimates)
    assert est.status.rejected_samples == 0


def test_5_khz_locks_and_tracks(lib: GaitLibrary) -> None:
    w = make_walk(lib, [(SPEED, SLOPE)] * 7, rate=5000.0, seed=12)
    est = IntentEstimator(lib)
    estimates, refs = _play(est, w.samples())
    _assert_finite(estimates, refs)
    _assert_tracks(estimates)
    assert est.status.state == "locked" and len(refs) > 0.3 * w.com_t.size


def test_bursts_of_one_stream_ahead_of_the_others_still_track(lib: GaitLibrary) -> None:
    """Streams delivered in chunks of 60 ms each (GRF before CoM), as from a bursty transport."""
    w = make_walk(lib, [(SPEED, SLOPE)] * 9, rate=1000.0, seed=13)
    by = {k: [s for s in w.samples() if s[1] == k] for k in ("left", "right", "com")}
    bursty = []
    for i in range(0, len(by["com"]), 60):
        for k in ("left", "right", "com"):
            bursty += by[k][i : i + 60]
    est = IntentEstimator(lib)
    estimates, refs = _play(est, bursty)
    assert est.status.rejected_samples == 0 and est.status.resets == 0
    _assert_finite(estimates, refs)
    _assert_tracks(estimates)
    assert est.status.state == "locked"


@pytest.mark.parametrize("lag", [0.1, 0.2])
def test_one_grf_stream_arriving_late_still_tracks(lib: GaitLibrary, lag: float) -> None:
    """grf/right arrives ``lag`` s after the other streams (a slow transport): stamps, not arrival order,
    decide, so the contact events are merged in stamp order and no step is lost or called a flight."""
    w = make_walk(lib, [(SPEED, SLOPE)] * 9, rate=1000.0, seed=15)
    late = sorted(w.samples(), key=lambda s: s[0] + (lag if s[1] == "right" else 0.0))
    est = IntentEstimator(lib)
    estimates, refs = _play(est, late)
    _assert_finite(estimates, refs)
    _assert_tracks(estimates)
    assert len(estimates) >= 6, [e.flags for e in estimates]
    assert not any(e.flags for e in estimates[2:]), [e.flags for e in estimates]
    assert est.status.state == "locked" and est.status.rejected_samples == 0


def test_twenty_percent_random_dropouts_still_track(lib: GaitLibrary) -> None:
    w = make_walk(lib, [(SPEED, SLOPE)] * 9, rate=1000.0, seed=14)
    samples = w.samples()
    keep = np.random.default_rng(5).random(len(samples)) >= 0.2
    est = IntentEstimator(lib)
    estimates, refs = _play(est, [s for s, k in zip(samples, keep) if k])
    _assert_finite(estimates, refs)
    _assert_tracks(estimates)
    assert est.status.state == "locked" and est.status.rejected_samples == 0


# ------------------------------------------------------------------------------------------- node harness
class LogRecorder:
    """Wraps the node's logger and keeps every warning and error it was asked to log."""

    def __init__(self, logger: object) -> None:
        self._logger = logger
        self.warnings: list[str] = []
        self.errors: list[str] = []

    def warning(self, msg: str, **kw: object) -> None:
        self.warnings.append(msg)
        self._logger.warning(msg, **kw)  # type: ignore[attr-defined]

    warn = warning

    def error(self, msg: str, **kw: object) -> None:
        self.errors.append(msg)
        self._logger.error(msg, **kw)  # type: ignore[attr-defined]

    def __getattr__(self, name: str) -> object:
        return getattr(self._logger, name)


def record_logs(rig: Rig) -> LogRecorder:
    recorder = LogRecorder(rig.node.get_logger())
    rig.node._logger = recorder  # rclpy's Node.get_logger() returns self._logger
    return recorder


def real_rig(ros_context: object, executor: object, lib: GaitLibrary) -> Rig:
    overrides = [
        Parameter("body_mass", value=float(lib.mass)),
        Parameter("leg_length", value=float(lib.nominal_length)),
        Parameter("leg_stiffness", value=float(lib.stiffness)),
    ]
    return make_rig(ros_context, executor, overrides=overrides, factory=IntentEstimator, library=lib)


def actuation_arrays(rig: Rig) -> tuple[np.ndarray, np.ndarray]:
    msgs = rig.feeder.actuation
    stamps = np.array([seconds(m.header.stamp) for m in msgs])
    values = np.array([[*m.position, *m.velocity, *m.effort] for m in msgs]).reshape(len(msgs), 6)
    return stamps, values


def play_grf_only(rig: Rig, samples: list) -> None:
    """Publish only the GRF samples of ``samples``, paced in real time by their stamps (the CoM stalls)."""
    want = list(rig.node.samples_received)
    start_wall, start_stamp = time.monotonic(), samples[0][0]
    for stamp, stream, vec, _ in samples:
        if stream == "com":
            continue
        spin_for(rig.executor, start_wall + (stamp - start_stamp) - time.monotonic())
        rig.feeder.grf_vector(stamp, stream, vec)
        want[1 if stream == "left" else 2] += 1
        spin_until(rig.executor, lambda: all(a >= b for a, b in zip(rig.node.samples_received, want)), 2.0)


# --------------------------------------------------------------------------------------- node: values, frames
def test_node_rejects_bad_values_in_every_field_and_publishes_only_finite_output(
    ros_context: object, executor: object, lib: GaitLibrary, walk: Walk
) -> None:
    rig = real_rig(ros_context, executor, lib)
    samples = walk.samples()
    com_bad = [(0, math.nan), (0, math.inf), (2, -math.inf), (2, math.nan), (2, -11.0)]  # position x, z
    vel_bad = [(0, math.nan), (0, 1e9), (2, math.inf), (2, -1e9)]  # velocity x, z
    grf_bad = [(0, math.nan), (0, 1e9), (2, math.inf), (2, 1e9), (2, -2000.0), (0, -math.inf)]
    coms = [n for n, s in enumerate(samples) if s[1] == "com"][20:]
    grfs = [n for n, s in enumerate(samples) if s[1] != "com"][40:]
    plan: dict[int, tuple[str, int, float]] = {}
    for k, (i, v) in enumerate(com_bad):
        plan[coms[37 * k]] = ("p", i, v)
    for k, (i, v) in enumerate(vel_bad):
        plan[coms[37 * k + 200]] = ("v", i, v)
    for k, (i, v) in enumerate(grf_bad):
        plan[grfs[53 * k + 7]] = ("f", i, v)
    corrupted = []
    for n, (stamp, stream, vec, vel) in enumerate(samples):
        vec, vel = np.array(vec, dtype=float), None if vel is None else np.array(vel, dtype=float)
        if n in plan:
            what, i, v = plan[n]
            if what == "p":
                vec[i] = vec[i] + v if v == -11.0 else v
            elif what == "v":
                vel[i] = v  # type: ignore[index]
            else:
                vec[i] = v
        corrupted.append((stamp, stream, vec, vel))
    rig.play(corrupted)
    rig.drain()
    status, kv = rig.diagnostics()
    assert kv["rejected samples"] == str(len(plan)), kv["last problem"]
    assert rig.feeder.intent, "no intent over nine steps"
    for m in rig.feeder.intent:
        assert np.isfinite([m.twist.twist.linear.x, m.twist.twist.linear.z, *m.twist.covariance]).all()
    _, values = actuation_arrays(rig)
    assert values.size and np.isfinite(values).all()
    last = rig.feeder.intent[-1].twist.twist.linear
    assert math.hypot(last.x, last.z) == pytest.approx(SPEED, abs=0.03)
    assert kv["state"] == "locked" and kv["internal errors"] == "0", status.message


def test_wrong_frame_warning_is_throttled_and_names_the_expected_frame(rig_fake: Rig) -> None:
    logs = record_logs(rig_fake)
    rig_fake.feed(10.0 + np.arange(60) / 200.0, frame="base_link")
    frame_warnings = [w for w in logs.warnings if "frame" in w]
    assert len(frame_warnings) == 3, frame_warnings  # one per stream, not one per sample
    assert all("expected world_frame 'odom'" in w and "'base_link'" in w for w in frame_warnings)
    status, kv = rig_fake.diagnostics()
    assert kv["rejected wrong frame"] == str(3 * 60)
    assert status.level == DiagnosticStatus.WARN and "frame_id must be 'odom'" in status.message


@pytest.fixture
def rig_fake(ros_context: object, executor: object) -> Iterator[Rig]:
    yield make_rig(ros_context, executor)


# ------------------------------------------------------------------------------------------- node: stamps
def test_node_resets_on_a_looped_bag_and_says_so(
    ros_context: object, executor: object, lib: GaitLibrary
) -> None:
    short = make_walk(lib, [(SPEED, SLOPE)] * 6, rate=200.0, seed=32)
    rig = real_rig(ros_context, executor, lib)
    logs = record_logs(rig)
    rig.play(short.samples())
    first = len(rig.feeder.intent)
    assert first >= 3
    rig.play(short.samples())  # the same stamps again: bag --loop
    rig.drain(0.15)  # the stale timer notices the reset and logs it
    status, kv = rig.diagnostics()
    assert kv["estimator resets"] == "1"
    assert "jumped back" in kv["last problem"]
    assert any("estimator reset" in w and "jumped back" in w for w in logs.warnings), logs.warnings
    assert len(rig.feeder.intent) >= first + 2, "the estimator did not start over after the reset"
    assert kv["stale streams"] == "" and kv["internal errors"] == "0"
    assert status.level in (DiagnosticStatus.OK, DiagnosticStatus.WARN), status.message


def test_node_survives_a_far_future_stamp(rig_fake: Rig) -> None:
    """The node's notion of "now" follows the stamps back after one sample 30 years ahead."""
    rig_fake.feed(20.0 + np.arange(240) / 200.0)
    rig_fake.feeder.com(1e9)
    assert spin_until(rig_fake.executor, lambda: rig_fake.node.samples_received[0] == 241)
    n = len(rig_fake.feeder.actuation)
    rig_fake.feed(21.2 + np.arange(300) / 200.0)
    rig_fake.drain()
    assert len(rig_fake.feeder.actuation) > n, "actuation wedged by one far-future stamp"
    _, kv = rig_fake.diagnostics()
    assert kv["stale streams"] == "" and kv["internal errors"] == "0"


# ----------------------------------------------------------------------------------------- node: streams stop
def test_dead_grf_stream_stops_actuation_within_stale_timeout_and_recovers(
    ros_context: object, executor: object, lib: GaitLibrary, walk: Walk
) -> None:
    rig = real_rig(ros_context, executor, lib)
    samples = walk.samples()
    stop, back = walk.com_t[0] + 2.6, walk.com_t[0] + 3.2  # grf/left silent for 0.6 s of stamps
    rig.play([s for s in samples if s[0] < stop])
    assert rig.node.estimator.status.state == "locked"
    before = len(rig.feeder.actuation)
    assert before > 0
    rig.play([s for s in samples if stop <= s[0] < back and s[1] != "left"])
    stamps, _ = actuation_arrays(rig)
    during = stamps[before:]
    assert during.size == 0 or during.max() <= stop + STALE + 0.01, during.max() - stop
    status, kv = rig.diagnostics()
    assert status.level == DiagnosticStatus.ERROR
    assert "grf/left" in kv["stale streams"] and "actuation withheld" in status.message
    n = len(rig.feeder.actuation)
    rig.play([s for s in samples if s[0] >= back])
    rig.drain()
    assert len(rig.feeder.actuation) - n > 100, "actuation did not resume when grf/left returned"
    status, kv = rig.diagnostics()
    assert kv["stale streams"] == "" and status.level != DiagnosticStatus.ERROR, status.message


def test_com_stall_withholds_actuation_with_error_and_recovers(
    ros_context: object, executor: object, lib: GaitLibrary, walk: Walk
) -> None:
    rig = real_rig(ros_context, executor, lib)
    logs = record_logs(rig)
    samples = walk.samples()
    stop, back = walk.com_t[0] + 2.6, walk.com_t[0] + 2.6 + 2 * STALE  # com silent for 2 x stale_timeout
    rig.play([s for s in samples if s[0] < stop])
    rig.drain()
    assert rig.node.estimator.status.state == "locked"
    n = len(rig.feeder.actuation)
    assert n > 0
    play_grf_only(rig, [s for s in samples if stop <= s[0] < back])
    rig.drain()
    assert len(rig.feeder.actuation) == n
    status, kv = rig.diagnostics()
    assert status.level == DiagnosticStatus.ERROR
    assert kv["stale streams"] == "com" and "stale input com" in status.message
    assert any("com silent for more than stale_timeout" in e for e in logs.errors), logs.errors
    rig.play([s for s in samples if s[0] >= back])
    rig.drain()
    assert len(rig.feeder.actuation) - n > 100, "actuation did not resume when com returned"
    status, kv = rig.diagnostics()
    assert kv["stale streams"] == "" and status.level != DiagnosticStatus.ERROR, status.message


def test_node_on_a_run_warns_publishes_low_confidence_and_withholds_actuation(
    ros_context: object, executor: object, lib: GaitLibrary
) -> None:
    """Running (a flight phase) is not in the library: WARN, confidence <= 0.2, clamped, no actuation."""
    rig = real_rig(ros_context, executor, lib)
    rig.play(running(duration=4.0, rate=250.0).samples())
    rig.drain()
    status, kv = rig.diagnostics()
    assert status.level == DiagnosticStatus.WARN and "walk outside the library" in status.message
    assert kv["in library"] == "False" and float(kv["confidence"]) <= 0.2
    assert "flight_phase" in kv["flags"]
    lo, hi = lib.speed_range
    assert lo - 1e-3 <= float(kv["speed [m/s]"]) <= hi + 1e-3
    assert rig.feeder.intent and not rig.feeder.actuation
    assert kv["internal errors"] == "0"


# ---------------------------------------------------------------------------------------- node: rates, bursts
def test_node_takes_a_burst_of_150_samples_per_stream(rig_fake: Rig) -> None:
    """150 samples per stream published at once (a stalled transport catching up) all reach the estimator."""
    node, feeder = rig_fake.node, rig_fake.feeder
    deep = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    pub = feeder.create_publisher(Odometry, "com", deep)
    assert spin_until(rig_fake.executor, lambda: pub.get_subscription_count() >= 1)
    times = 30.0 + np.arange(150) / 5000.0  # and at 5 kHz
    for t in times:
        msg = Odometry()
        msg.header.stamp, msg.header.frame_id, msg.child_frame_id = stamp_of(float(t)), "odom", "odom"
        msg.twist.twist.linear.x = SPEED
        pub.publish(msg)
    assert spin_until(rig_fake.executor, lambda: node.samples_received[0] >= 150, timeout=5.0)
    spin_for(rig_fake.executor, 0.05)
    assert node.samples_received[0] == 150
    _, kv = rig_fake.diagnostics()
    assert kv["rejected samples"] == "0" and kv["internal errors"] == "0"
    assert len(feeder.intent) == 1  # FakeEstimator: a step per 100 com samples


# ------------------------------------------------------------------------------------- process: library files
def _write_raw(path: pathlib.Path, lib: GaitLibrary, **override: object) -> pathlib.Path:
    arrays = {}
    for f in dataclasses.fields(GaitLibrary):
        if f.name == "source":
            continue
        v = override.get(f.name, getattr(lib, f.name))
        arrays[f.name] = np.array(list(v)) if isinstance(v, tuple) else np.asarray(v)
    np.savez_compressed(path, **arrays)
    return path


def _bad_library(kind: str, tmp: pathlib.Path) -> tuple[pathlib.Path, str]:
    small = tiny_library()
    if kind == "truncated":
        good = tmp / "good.npz"
        save_library(small, good)
        data = good.read_bytes()
        path = tmp / "truncated.npz"
        path.write_bytes(data[: len(data) // 2])
        return path, "npz"
    if kind == "wrong_version":
        return _write_raw(tmp / "v7.npz", small, format_version=np.int64(7)), "format_version 7"
    params = small.params.copy()  # hand-edited: a NaN typed into a feasible gait
    params[1, 1, 3] = np.nan
    return _write_raw(tmp / "edited.npz", small, params=params), "params"


@pytest.fixture(scope="module")
def bad_library_runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[pathlib.Path, str, object]]:
    """Start the three refusing nodes in parallel (each pays the interpreter and import start-up)."""
    tmp = tmp_path_factory.mktemp("libs")
    env = child_env(ROS_DOMAIN_ID)
    procs = {}
    for kind in ("truncated", "wrong_version", "hand_edited"):
        path, needle = _bad_library(kind, tmp)
        cmd = [sys.executable, "-m", "dualslip_ros.node.intent_node", "--ros-args", "-p", f"library:={path}"]
        procs[kind] = (
            path,
            needle,
            subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True),
        )
    out = {}
    for kind, (path, needle, proc) in procs.items():
        try:
            _, err = proc.communicate(timeout=60)
        finally:
            if proc.poll() is None:
                proc.kill()
        out[kind] = (path, needle, (proc.returncode, err))
    return out


@pytest.mark.parametrize("kind", ["truncated", "wrong_version", "hand_edited"])
def test_node_process_refuses_a_bad_library_in_one_line(kind: str, bad_library_runs: dict) -> None:
    path, needle, (code, err) = bad_library_runs[kind]
    assert code not in (0, None)
    assert "Traceback" not in err, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, lines
    assert str(path) in lines[0] and needle in lines[0], lines[0]


# ---------------------------------------------------------------------------------------- CLIs: bad arguments
def _exit_code(main: object, argv: list[str]) -> int:
    try:
        return int(main(argv))  # type: ignore[operator]
    except SystemExit as exc:
        return int(exc.code)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--speed", "fast"], "invalid float value"),
        (["--steps", "1"], "--steps 1 is outside"),
        (["--slope", "45"], "--slope 45.0 is outside"),
        (["--rate", "5"], "outside 10-10000 Hz"),
        (["--drop", "1.5"], "drop_fraction must be in [0, 1)"),
        (["--com-drift", "1"], "is not VX,VZ"),
        (["--body-mass", "5"], "body mass 5.0 kg is outside"),
        (["--seed", "-1"], "--seed -1 must be a non-negative integer"),
        (["--com-drift", "nan,0"], "must be finite"),
        (["--frame", ""], "--frame must not be empty"),
    ],
)
def test_synth_walk_bad_arguments_exit_2(
    argv: list[str], message: str, tmp_path: pathlib.Path, capsys
) -> None:
    from dualslip_ros.tools.synth_cli import main

    out = tmp_path / "w.mcap"
    assert _exit_code(main, [*argv, "--output", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err, err
    assert not out.exists()


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--rate", "0"], "rate"),
        (["--rate", "abc"], "invalid float value"),
        (["--start-offset", "-1"], "offset"),
        (["--remap", "/com"], "--remap expects FROM:=TO"),
        (["--qos-reliability", "sometimes"], "invalid choice"),
        ([], "the following arguments are required: bag"),
    ],
)
def test_replay_bad_arguments_exit_2(argv: list[str], message: str, tmp_path: pathlib.Path, capsys) -> None:
    from dualslip_ros.bags.replay import main

    bag = [] if not argv else [str(tmp_path / "walk.mcap")]
    assert _exit_code(main, [*bag, *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err, err


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--bogus", "--output", "OUT"], "unrecognized arguments"),
        (["--output"], "expected one argument"),
        (["--library", "/nonexistent/lib.npz", "--output", "OUT"], "/nonexistent/lib.npz"),
        (["--reference", "/nonexistent/ref.csv", "--output", "OUT"], "/nonexistent/ref.csv"),
    ],
)
def test_report_bad_arguments_exit_2(argv: list[str], message: str, tmp_path: pathlib.Path, capsys) -> None:
    from dualslip_ros.tools.report.cli import main

    argv = [str(tmp_path / "r") if a == "OUT" else a for a in argv]
    assert _exit_code(main, argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err, err
    assert len([line for line in err.splitlines() if line.strip()]) <= 3
