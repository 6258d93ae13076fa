"""End to end: every shipped walk (bags/*.mcap) replayed by the package's own player into the real
``IntentNode``, its outputs recorded to an MCAP and read back, and judged against the bag's ``/truth/intent``.

Targets, from the third estimate on: slope RMSE <= 0.3 deg, speed RMSE <= 0.02 m/s (for a bag
whose truth changes, the steady RMSE that leaves out the estimates whose step straddles a change); every
change of truth followed within 2 estimates (error < 1 deg and 0.05 m/s); 2-sigma coverage >= 90 % per
axis (speed and slope separately). ``actuation``: finite, joints left_leg/right_leg, free lengths within
the library's range scaled to the wearer, velocity = d/dt of position where a leg stays in one phase.
``diagnostics``: present and naming the library.

Also: a bag written by the independent ``rosbags`` writer replayed into the node; ``intent_node`` and
``replay`` as two child processes over DDS; every shipped bag decoded by ``rosbags``; a damaged shipped
bag replayed up to the damage. One rclpy Context per test (fixtures of conftest.py), no launch.

The in-process replay uses ``_Player`` directly: it starts only once DDS matched the player's publishers
with the node's subscriptions (``replay_bag``'s ``delay_s`` is a guess, and a late match loses the first
samples of a best-effort topic), and it sleeps while a thread spins the node, so that the player never
publishes a burst that lets one GRF stream lag the other (the estimator pairs the streams by stamp). The
test first asserts that the node received every input sample, so a machine that is too slow for the rate
shows up as lost input, not as an estimator failure. ``replay_bag`` itself is used for the corrupt bag.
"""

from __future__ import annotations

import math
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistWithCovarianceStamped, WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.qos import QoSProfile
from sensor_msgs.msg import JointState

from dualslip_ros.bags.replay import ReplayOptions, ReplaySchedule, _Player, replay_bag
from dualslip_ros.bags.rosbag_io import BagWriter, bag_info, read_bag
from dualslip_ros.errors import BagDamaged
from dualslip_ros.library.gait_library import load_library
from dualslip_ros.library.stiffness_set import load_stiffness_set
from dualslip_ros.node.conversions import actuation_guard
from dualslip_ros.node.intent_node import IntentNode
from dualslip_ros.node.params import wearer_of
from dualslip_ros.tools.demo_summary import (
    FIRST_STEP_GUESS_S,
    StepRow,
    Summary,
    Truth,
    bag_step_time,
    estimate_row,
    intent_from_twist,
    load_truth,
    summarise,
)
from dualslip_ros.tools.processes import child_env, stop

from conftest import spin_for, spin_until, test_domain

ROS_DOMAIN_ID = test_domain(52)

REPO = Path(__file__).resolve().parents[1]
BAGS = sorted((REPO / "bags").glob("*.mcap"))
INPUTS = ("/com", "/grf/left", "/grf/right")
TRUTH = "/truth/intent"
NS = 1_000_000_000

# Targets of the package's accuracy on its own walks; not to be loosened.
MAX_RMSE_SLOPE_DEG = 0.3
MAX_RMSE_SPEED = 0.02
MAX_FOLLOW_ESTIMATES = 2
MIN_COVERAGE = 0.9
# d/dt of the reference free length against its reported rate, within one phase: 2 mm/s plus 2 %.
MAX_LOST_FRACTION = 0.01  # of each input stream, lost in transport
RATE_ABS_TOL = 2e-3
RATE_REL_TOL = 0.02
SWITCH_WINDOW_S = 0.1  # s: a step's match done on a loaded machine, after which its gait is followed


def rate_for(path: Path) -> float:
    """Faster than real time, but at most ~600 samples per topic per second of wall time: x3 for the 200 Hz
    walks, x1.2 for 500 Hz and x0.6 for the 1 kHz walk, so that the player, the node and this test's
    listener share two loaded cores without losing input."""
    hz = float(bag_info(path).metadata.get("dualslip_ros", {}).get("rate_hz", "200"))
    return min(4.0, 600.0 / hz)


def stamp_ns(msg: Any) -> int:
    return msg.header.stamp.sec * NS + msg.header.stamp.nanosec


# ------------------------------------------------------------------------------------------ recording
@dataclass
class Outputs:
    """What the node published, as heard by a listener (in arrival order)."""

    intent: list[TwistWithCovarianceStamped] = field(default_factory=list)
    actuation: list[JointState] = field(default_factory=list)
    diagnostics: list[DiagnosticArray] = field(default_factory=list)

    TOPICS: ClassVar[dict[str, str]] = {
        "/intent": "intent",
        "/actuation": "actuation",
        "/diagnostics": "diagnostics",
    }

    def listen(self, node: Any) -> None:
        qos = QoSProfile(depth=1000)  # reliable, volatile: matches the node's publishers
        node.create_subscription(TwistWithCovarianceStamped, "/intent", self.intent.append, qos)
        node.create_subscription(JointState, "/actuation", self.actuation.append, qos)
        node.create_subscription(DiagnosticArray, "/diagnostics", self.diagnostics.append, qos)

    def record(self, path: Path) -> Outputs:
        """Write everything to an MCAP with BagWriter (log time = header stamp), read it back with
        read_bag, and return what was read (so the judged outputs are the recorded ones)."""
        with BagWriter(path, {"generator": "test_end_to_end"}) as writer:
            for topic, attr in self.TOPICS.items():
                for msg in getattr(self, attr):
                    writer.write(topic, msg, stamp_ns(msg))
        back = Outputs()
        for item in read_bag(path):
            getattr(back, self.TOPICS[item.topic]).append(item.msg)
        for topic, attr in self.TOPICS.items():
            assert len(getattr(back, attr)) == len(getattr(self, attr)), f"{topic}: recorded != heard"
        return back


def rows_of(intents: Sequence[TwistWithCovarianceStamped], truth: Truth, step_time: float) -> list[StepRow]:
    """One row per estimate against the truth of the step it measured, as the demo's collector does
    (:func:`~dualslip_ros.tools.demo_summary.estimate_row`)."""
    rows: list[StepRow] = []
    for msg in intents:
        stamp = stamp_ns(msg) / NS
        lin = msg.twist.twist.linear
        sample = intent_from_twist(stamp, lin.x, lin.z, msg.twist.covariance)
        rows.append(estimate_row(len(rows) + 1, sample, truth, step_time))
    return rows


def describe(summary: Summary) -> str:
    return (
        f"{summary.estimates} estimates; RMSE speed {summary.rmse_speed:.4f} m/s, slope "
        f"{summary.rmse_slope_deg:.3f} deg; steady ({summary.straddling} straddling left out) speed "
        f"{summary.rmse_speed_steady:.4f} m/s, slope {summary.rmse_slope_steady_deg:.3f} deg; "
        f"2-sigma coverage speed {summary.coverage_speed:.0%}, slope {summary.coverage_slope:.0%}; "
        f"follow {summary.follow_steps}"
    )


def assert_intent_targets(
    name: str,
    intents: Sequence[TwistWithCovarianceStamped],
    truth: Truth,
    expected_steps: int,
    node: IntentNode | None = None,
    step_time: float = FIRST_STEP_GUESS_S,
) -> Summary:
    rows = rows_of(intents, truth, step_time)
    summary = summarise(rows, truth)
    text = describe(summary)
    if node is not None:  # what the node's estimator saw, for a failure's message
        st = node.estimator.status
        text += (
            f"; node: samples {node.samples_received}, steps seen {st.steps_seen}, resets {st.resets}, "
            f"rejected {st.rejected_samples}, last problem {st.last_problem!r}"
        )
    print(f"\n{name}: {text}")
    # Not a target above: estimates must keep coming (the interface: at least once per step once locked).
    assert len(intents) >= expected_steps // 2, (
        f"{name}: too few estimates for {expected_steps} steps ({text})"
    )
    stamps = [r.estimate.stamp for r in rows]
    assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps), (
        f"{name}: estimate stamps must increase"
    )
    assert all(math.isfinite(r.estimate.speed) and math.isfinite(r.estimate.slope) for r in rows)
    changes = len(truth.change_times())
    speed_rmse = summary.rmse_speed_steady if changes else summary.rmse_speed
    slope_rmse = summary.rmse_slope_steady_deg if changes else summary.rmse_slope_deg
    assert speed_rmse <= MAX_RMSE_SPEED, (
        f"{name}: speed RMSE {speed_rmse:.4f} m/s > {MAX_RMSE_SPEED} ({text})"
    )
    assert slope_rmse <= MAX_RMSE_SLOPE_DEG, (
        f"{name}: slope RMSE {slope_rmse:.3f} deg > {MAX_RMSE_SLOPE_DEG} ({text})"
    )
    for t_change, steps in zip(truth.change_times(), summary.follow_steps, strict=True):
        assert steps is not None and steps <= MAX_FOLLOW_ESTIMATES, (
            f"{name}: change of truth at {t_change:.3f} s followed after {steps} estimates ({text})"
        )
    assert summary.coverage_speed >= MIN_COVERAGE, f"{name}: speed 2-sigma coverage ({text})"
    assert summary.coverage_slope >= MIN_COVERAGE, f"{name}: slope 2-sigma coverage ({text})"
    return summary


def assert_actuation(
    name: str,
    actuation: Sequence[JointState],
    intents: Sequence[TwistWithCovarianceStamped],
    node_settings: Any,
) -> None:
    assert len(actuation) > 100, f"{name}: only {len(actuation)} actuation messages"
    for msg in actuation:
        assert list(msg.name) == ["left_leg", "right_leg"]
        assert len(msg.position) == len(msg.velocity) == len(msg.effort) == 2
    pos = np.array([m.position for m in actuation])
    vel = np.array([m.velocity for m in actuation])
    eff = np.array([m.effort for m in actuation])
    assert np.isfinite(pos).all() and np.isfinite(vel).all() and np.isfinite(eff).all(), f"{name}: NaN/inf"
    wearer = wearer_of(node_settings, load_library(""))
    guard = actuation_guard(load_stiffness_set("").libraries, wearer)  # the node's: every slice's range
    assert guard.low < guard.high
    lo, hi = guard.low - guard.margin, guard.high + guard.margin
    assert (pos >= lo).all() and (pos <= hi).all(), (
        f"{name}: free lengths [{pos.min():.4f}, {pos.max():.4f}] m outside the library's "
        f"[{lo:.4f}, {hi:.4f}] m"
    )
    t = np.array([stamp_ns(m) for m in actuation]) / NS
    assert (np.diff(t) > 0).all(), f"{name}: actuation stamps must increase"
    # Pairs of consecutive samples where the leg stays in one phase (its rate is unchanged) and no new
    # estimate (which may switch the matched gait) can take effect in between: the node follows a step's
    # gait once its match is done on the step process, from a sample within SWITCH_WINDOW_S of the
    # completing sample's stamp (the intent's).
    estimates = np.array([stamp_ns(m) for m in intents]) / NS
    between = np.searchsorted(estimates, t[1:], side="right") != np.searchsorted(
        estimates + SWITCH_WINDOW_S, t[:-1], side="right"
    )
    dt = np.diff(t)
    checked = 0
    for leg in (0, 1):
        same = np.abs(np.diff(vel[:, leg])) <= 1e-9 + 1e-6 * np.abs(vel[1:, leg])
        use = same & ~between & (dt < 0.05)
        fd = np.diff(pos[:, leg])[use] / dt[use]
        ref = vel[1:, leg][use]
        bad = np.abs(fd - ref) > RATE_ABS_TOL + RATE_REL_TOL * np.abs(ref)
        assert not bad.any(), (
            f"{name}: {leg=}: d/dt of position differs from velocity in {bad.sum()} of {use.sum()} one-phase "
            f"intervals (worst {np.abs(fd - ref).max():.4f} m/s)"
        )
        checked += int(use.sum())
        print(
            f"{name}: actuation leg {leg}: {use.sum()} one-phase intervals, worst |d/dt - velocity| "
            f"{np.abs(fd - ref).max():.5f} m/s, |velocity| up to {np.abs(ref).max():.3f} m/s; free length "
            f"{pos[:, leg].min():.4f}..{pos[:, leg].max():.4f} m in [{lo:.4f}, {hi:.4f}]"
        )
    assert checked > 0.5 * len(actuation), f"{name}: only {checked} one-phase intervals to check"
    assert (np.abs(vel) > 1e-6).any(), f"{name}: the free length never moves"


def assert_diagnostics(name: str, diagnostics: Sequence[DiagnosticArray]) -> None:
    assert diagnostics, f"{name}: no diagnostics"
    values = [{kv.key: kv.value for kv in s.values} for m in diagnostics for s in m.status]
    assert values and all("library" in v for v in values), f"{name}: diagnostics must name the library"
    assert all(v["library"].strip() for v in values)
    assert any(v.get("state") == "locked" for v in values), f"{name}: the estimator never reported locked"


# ------------------------------------------------------------------------------------------ replay
@dataclass
class Run:
    node: IntentNode
    outputs: Outputs
    published: int
    damage: BagDamaged | None
    wall_s: float


def replay_into_node(bag: Path, context: Any, executor: Any, rate: float) -> Run:
    """The node and a listener on ``executor``, spun by a thread of their own; the player (on the main
    thread, sleeping between messages) plays ``bag`` once at ``rate`` after DDS matched it with the node,
    then the executor drains what is in flight. The player does not spin the executor itself (as
    ``replay_bag(..., executor)`` would): when it falls behind it publishes without spinning, and the
    node's best-effort queues then lag or overflow unevenly (one GRF stream behind the other)."""
    node = IntentNode(context=context)
    player = rclpy.create_node("e2e_player", context=context)
    listener = rclpy.create_node("e2e_listener", context=context)
    outputs = Outputs()
    outputs.listen(listener)
    for n in (node, listener):
        executor.add_node(n)
    info = bag_info(bag)
    play = _Player(player, bag, info, ReplayOptions(rate=rate), None, time.monotonic_ns)
    inputs = [t for t in INPUTS if t in info.topics]

    def matched() -> bool:
        # Both ends of every input: the player's writers see the node's readers and the node sees the
        # writers (best effort drops what a reader not yet matched would have got), and the listener sees
        # the outputs.
        pubs = play._publishers  # the player's publishers by topic
        return (
            all(pubs[t].get_subscription_count() > 0 for t in inputs)
            and all(node.count_publishers(t) > 0 for t in inputs)
            and all(listener.count_publishers(t) > 0 for t in Outputs.TOPICS)
        )

    stop = threading.Event()

    def spin() -> None:
        while not stop.is_set() and context.ok():
            executor.spin_once(timeout_sec=0.01)

    spinner = threading.Thread(target=spin, name="e2e-spin", daemon=True)
    spinner.start()
    try:
        deadline = time.monotonic() + 10.0
        while not matched():
            assert time.monotonic() < deadline, "DDS did not match the player, node and listener"
            time.sleep(0.01)
        time.sleep(0.3)  # let the matches settle on both sides
        started = time.monotonic()
        published, damage = play.play_once(ReplaySchedule(info.start_ns, rate, 0, time.monotonic_ns()))
        play.finish(timeout_s=0.5)
        time.sleep(0.6)  # the last step's estimate, a diagnostics message
    finally:
        stop.set()
        spinner.join(timeout=5.0)
    player.destroy_node()
    return Run(node, outputs, published, damage, time.monotonic() - started)


def input_counts(bag: Path, upto: int | None = None) -> tuple[int, int, int]:
    counts = dict.fromkeys(INPUTS, 0)
    try:
        for k, item in enumerate(read_bag(bag, None)):
            if upto is not None and k >= upto:
                break
            if item.topic in counts:
                counts[item.topic] += 1
    except BagDamaged as damage:
        assert upto is not None and damage.messages_read == upto
    return tuple(counts[t] for t in INPUTS)  # type: ignore[return-value]


def lost_or_foreign(got: tuple[int, ...], want: tuple[int, ...], rate: float) -> str:
    """Why the node's input counts differ from the bag's, for an assertion message."""
    why = (
        f"more than the bag holds: another publisher on ROS domain {ROS_DOMAIN_ID} (a parallel run of "
        "this module?)"
        if any(g > w for g, w in zip(got, want, strict=True))
        else f"the replay lost input (machine too slow for rate {rate:g}?)"
    )
    return f"the node received {got} of {want} (com, grf/left, grf/right) samples: {why}"


def assert_received(got: tuple[int, ...], want: tuple[int, ...], rate: float) -> None:
    """Every input sample reached the node, but for the odd one best effort drops on a loaded machine
    (more than MAX_LOST_FRACTION of a stream is a lost walk; more than the bag holds is a foreign
    publisher)."""
    ok = all(w * (1.0 - MAX_LOST_FRACTION) <= g <= w for g, w in zip(got, want, strict=True))
    assert ok, lost_or_foreign(got, want, rate)


def expected_steps(bag: Path) -> int:
    import json

    return len(json.loads(bag_info(bag).metadata["dualslip_ros"]["conditions"]))


# One shipped walk in the fast tier (the shortest), every one in make test-all.
FAST_BAG = "decline_6deg_1.50mps"


@pytest.mark.parametrize(
    "bag",
    [pytest.param(b, marks=() if b.stem == FAST_BAG else pytest.mark.slow, id=b.stem) for b in BAGS],
)
def test_shipped_walk_end_to_end(bag: Path, ros_context: Any, executor: Any, tmp_path: Path) -> None:
    truth = load_truth(bag)
    info = bag_info(bag)
    run = replay_into_node(bag, ros_context, executor, rate_for(bag))
    assert run.damage is None and run.published == info.message_count
    got = run.node.samples_received
    want = tuple(info.topics[t].message_count for t in INPUTS)
    assert_received(got, want, rate_for(bag))
    recorded = run.outputs.record(tmp_path / f"outputs_{bag.stem}.mcap")
    assert_intent_targets(bag.stem, recorded.intent, truth, expected_steps(bag), run.node, bag_step_time(bag))
    assert_actuation(bag.stem, recorded.actuation, recorded.intent, run.node.settings)
    assert_diagnostics(bag.stem, recorded.diagnostics)


# ------------------------------------------------------------------------------------------ rosbags
ROSBAGS_BAG = REPO / "bags" / "decline_6deg_1.50mps.mcap"  # the shortest walk


@pytest.mark.slow
def test_bag_written_by_rosbags_replays_into_the_node(
    ros_context: Any, executor: Any, tmp_path: Path
) -> None:
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    topics = (*INPUTS, TRUTH)
    decoded: list[tuple[str, str, int, Any]] = []
    with AnyReader([ROSBAGS_BAG], default_typestore=store) as reader:
        connections = [c for c in reader.connections if c.topic in topics]
        assert sorted(c.topic for c in connections) == sorted(topics)
        for conn, t, raw in reader.messages(connections=connections):
            decoded.append((conn.topic, conn.msgtype, t, reader.deserialize(raw, conn.msgtype)))
    bagdir = tmp_path / "written_by_rosbags"
    with Writer(bagdir, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {
            topic: writer.add_connection(topic, msgtype, typestore=store)
            for topic, msgtype in sorted({(c.topic, c.msgtype) for c in connections})
        }
        for topic, msgtype, t, msg in decoded:
            writer.write(conns[topic], t, store.serialize_cdr(msg, msgtype))
    (theirs,) = bagdir.glob("*.mcap")
    info = bag_info(theirs)
    assert info.damage is None and info.message_count == len(decoded)
    assert {t: info.topics[t].message_count for t in topics} == {
        t: bag_info(ROSBAGS_BAG).topics[t].message_count for t in topics
    }
    truth = load_truth(theirs)
    run = replay_into_node(theirs, ros_context, executor, rate_for(ROSBAGS_BAG))
    assert run.damage is None and run.published == len(decoded)
    want = tuple(info.topics[t].message_count for t in INPUTS)
    assert_received(run.node.samples_received, want, rate_for(ROSBAGS_BAG))
    recorded = run.outputs.record(tmp_path / "outputs.mcap")
    name, steps = "rosbags-written " + ROSBAGS_BAG.stem, expected_steps(ROSBAGS_BAG)
    assert_intent_targets(name, recorded.intent, truth, steps, run.node, bag_step_time(ROSBAGS_BAG))
    assert_actuation("rosbags-written", recorded.actuation, recorded.intent, run.node.settings)
    assert_diagnostics("rosbags-written", recorded.diagnostics)


@pytest.mark.parametrize("bag", BAGS, ids=[b.stem for b in BAGS])
def test_every_shipped_bag_is_decoded_by_rosbags(bag: Path) -> None:
    """Not covered elsewhere (test_rosbag_io checks bags we write in the test, not the shipped ones)."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    info = bag_info(bag)
    assert info.damage is None and info.profile == "ros2"
    assert set(info.topics) == {*INPUTS, TRUTH}
    counts: dict[str, int] = {}
    stamps: dict[str, list[int]] = {}
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for conn, t, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
            st = msg.header.stamp.sec * NS + msg.header.stamp.nanosec
            assert st == t, f"{conn.topic}: header stamp {st} != log time {t}"
            assert msg.header.frame_id == "odom"
            stamps.setdefault(conn.topic, []).append(t)
    assert counts == {t: topic.message_count for t, topic in info.topics.items()}
    ours = {t: [m.log_time_ns for m in read_bag(bag, [t])] for t in (TRUTH,)}
    assert ours[TRUTH] == stamps[TRUTH]


# ------------------------------------------------------------------------------------------ damage
DAMAGE_BAG = REPO / "bags" / "level_1.30mps.mcap"


def _damaged_copy(kind: str, out: Path) -> Path:
    from mcap.reader import make_reader

    data = bytearray(DAMAGE_BAG.read_bytes())
    with open(DAMAGE_BAG, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    last = max(summary.chunk_indexes, key=lambda i: i.chunk_start_offset)
    if kind == "truncated":  # the writer killed inside its last chunk
        out.write_bytes(bytes(data[: last.chunk_start_offset + last.chunk_length // 2]))
    else:  # a flipped run of bytes inside the last chunk's compressed records
        middle = last.chunk_start_offset + last.chunk_length // 2
        data[middle : middle + 16] = bytes(b ^ 0xFF for b in data[middle : middle + 16])
        out.write_bytes(bytes(data))
    return out


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["truncated", "corrupt"])
def test_damaged_shipped_bag_replays_up_to_the_damage(
    kind: str, ros_context: Any, executor: Any, tmp_path: Path
) -> None:
    """Not covered elsewhere for a real walk into the node (test_replay_record uses a synthetic
    stream without the node): a clear message, and the walk before the damage still estimated."""
    bad = _damaged_copy(kind, tmp_path / f"{kind}.mcap")
    readable = 0
    with pytest.raises(BagDamaged) as caught:
        for _ in read_bag(bad):
            readable += 1
    text = str(caught.value)
    assert str(bad) in text and "damaged at byte offset" in text and "messages before the damage" in text, (
        text
    )
    assert 0 < readable == caught.value.messages_read < bag_info(DAMAGE_BAG).message_count
    assert bag_info(bad).damage is not None
    if kind == "corrupt":  # the public replay_bag: what it publishes up to the damage, heard reliably
        player = rclpy.create_node("e2e_player", context=ros_context)
        executor.add_node(player)
        sink = rclpy.create_node("e2e_sink", context=ros_context)
        executor.add_node(sink)
        heard: list[int] = []
        for topic, cls in (
            ("/com", Odometry),
            ("/grf/left", WrenchStamped),
            ("/grf/right", WrenchStamped),
            (TRUTH, TwistWithCovarianceStamped),
        ):
            sink.create_subscription(cls, topic, lambda m: heard.append(stamp_ns(m)), QoSProfile(depth=10000))
        result = replay_bag(player, bad, ReplayOptions(rate=20.0, delay_s=1.0), executor)
        assert result.damage is not None and result.published == readable
        assert str(bad) in str(result.damage)
        assert spin_until(executor, lambda: len(heard) == readable, timeout=5.0), (
            f"{len(heard)} of {readable}"
        )
        return
    run = replay_into_node(bad, ros_context, executor, rate_for(DAMAGE_BAG))  # the walk into the node
    assert run.damage is not None and run.published == readable
    assert str(bad) in str(run.damage)
    node, outputs = run.node, run.outputs
    want = input_counts(bad, upto=readable)
    assert_received(node.samples_received, want, rate_for(DAMAGE_BAG))
    truth = load_truth_prefix(bad)
    assert len(outputs.intent) >= 8, f"only {len(outputs.intent)} estimates from the walk before the damage"
    rows = rows_of(outputs.intent, truth, bag_step_time(DAMAGE_BAG))  # the walk the damaged copy is of
    summary = summarise(rows, truth)
    print(f"\n{kind} {DAMAGE_BAG.stem}: {describe(summary)}")
    assert summary.rmse_speed <= MAX_RMSE_SPEED and summary.rmse_slope_deg <= MAX_RMSE_SLOPE_DEG, describe(
        summary
    )
    assert summary.coverage_speed >= MIN_COVERAGE and summary.coverage_slope >= MIN_COVERAGE, describe(
        summary
    )


def load_truth_prefix(bag: Path) -> Truth:
    """``/truth/intent`` of a damaged bag up to the damage (load_truth raises at the damage)."""
    rows: list[tuple[float, float, float]] = []
    with pytest.raises(BagDamaged):
        for item in read_bag(bag, [TRUTH]):
            lin = item.msg.twist.twist.linear
            rows.append((stamp_ns(item.msg) / NS, math.hypot(lin.x, lin.z), math.atan2(lin.z, lin.x)))
    data = np.array(sorted(rows))
    return Truth(data[:, 0], data[:, 1], data[:, 2])


# ------------------------------------------------------------------------------------------ processes
PROCESS_BAG = REPO / "bags" / "decline_6deg_1.50mps.mcap"


@pytest.mark.slow
def test_node_and_replay_as_two_processes(ros_context: Any, executor: Any, tmp_path: Path) -> None:
    listener = rclpy.create_node("e2e_listener", context=ros_context)
    outputs = Outputs()
    outputs.listen(listener)
    executor.add_node(listener)
    node_log, replay_log = tmp_path / "intent_node.log", tmp_path / "replay.log"
    procs: list[subprocess.Popen[str]] = []
    logs = [node_log.open("w"), replay_log.open("w")]
    try:
        node = subprocess.Popen(
            [sys.executable, "-m", "dualslip_ros.node.intent_node"],
            env=child_env(ROS_DOMAIN_ID),
            stdout=logs[0],
            stderr=subprocess.STDOUT,
            text=True,
        )
        procs.append(node)

        def up() -> bool:
            return all(listener.count_publishers(t) > 0 for t in Outputs.TOPICS)

        # the node builds the stiffness slices' templates in itself and in its step process before it
        # advertises its topics (doc/stiffness.md, Limits): about 15-25 s here, as the demo's 60 s allows
        assert spin_until(executor, lambda: up() or node.poll() is not None, timeout=60.0) and up(), (
            f"intent_node did not come up:\n{node_log.read_text()}"
        )
        spin_for(executor, 0.5)  # the listener's subscriptions matched on the node's side too
        replay = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "dualslip_ros.bags.replay",
                str(PROCESS_BAG),
                "--rate",
                "4",
                "--delay",
                "2.5",
                "--wait-for",
                "/com",
                "/grf/left",
                "/grf/right",
                "--wait-timeout",
                "20",
            ],
            env=child_env(ROS_DOMAIN_ID),
            stdout=logs[1],
            stderr=subprocess.STDOUT,
            text=True,
        )
        procs.append(replay)
        assert spin_until(
            executor, lambda: replay.poll() is not None or node.poll() is not None, timeout=30.0
        )
        spin_for(executor, 1.0)  # in flight, the last diagnostics
        assert node.poll() is None, f"intent_node died during the replay:\n{node_log.read_text()}"
        assert replay.returncode == 0, f"replay exited {replay.returncode}:\n{replay_log.read_text()}"
        code = stop(node, 10.0)
        assert code == 0, f"intent_node exited {code} on SIGINT:\n{node_log.read_text()}"
    finally:
        for proc in procs:
            stop(proc, 5.0, signal.SIGKILL)
        for log in logs:
            log.close()
    for log_path in (node_log, replay_log):
        assert "Traceback" not in log_path.read_text(), log_path.read_text()
    recorded = outputs.record(tmp_path / "outputs.mcap")
    last = (
        {kv.key: kv.value for kv in recorded.diagnostics[-1].status[0].values} if recorded.diagnostics else {}
    )
    print("\nlast diagnostics of the node process:", last)
    name = f"two processes {PROCESS_BAG.stem} (node's last diagnostics: {last})"
    truth = load_truth(PROCESS_BAG)
    steps, step_time = expected_steps(PROCESS_BAG), bag_step_time(PROCESS_BAG)
    assert_intent_targets(name, recorded.intent, truth, steps, step_time=step_time)
    assert_diagnostics(name, recorded.diagnostics)
    assert len(recorded.actuation) > 100
