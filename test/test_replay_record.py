"""replay and record: the ROS-free schedule, in-process replay/record on one executor (one rclpy.Context
per test), and the CLIs as subprocesses over DDS (replay with --clock; record killed with SIGKILL)."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import TwistWithCovarianceStamped, WrenchStamped
from hypothesis import given
from hypothesis import strategies as st
from mcap.reader import make_reader
from nav_msgs.msg import Odometry
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from rosgraph_msgs.msg import Clock

from dualslip_ros.bags.record import RecordOptions, record_topics
from dualslip_ros.bags.replay import ReplayOptions, ReplaySchedule, replay_bag, split_ros_args
from dualslip_ros.bags.rosbag_io import BagWriter, bag_info, read_bag
from dualslip_ros.errors import BagDamaged, BagError, ParameterError
from dualslip_ros.tools.processes import child_env

from conftest import test_domain

ROS_DOMAIN_ID = test_domain(
    41
)  # this module's own DDS domain (conftest's 30-60 test band); fixtures from conftest

REPO = Path(__file__).resolve().parents[1]
T0_NS = 1_700_000_000_000_000_000
S = 1_000_000_000


# ----------------------------------------------------------------------------------------- helpers
def make_node(name: str, context: Context, executor: SingleThreadedExecutor) -> Any:
    node = rclpy.create_node(name, context=context)
    executor.add_node(node)
    return node


def spin_until(executor: SingleThreadedExecutor, condition: Callable[[], bool], timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while not condition() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.01)
    return condition()


def walk_messages(duration_s: float, hz: float) -> list[tuple[str, Any, int]]:
    """The four test topics at ``hz`` for ``duration_s`` of bag time: (topic, msg, t_ns), time ordered."""
    out = []
    for i in range(round(duration_s * hz)):
        t = T0_NS + round(i * S / hz)
        for topic, cls in (
            ("/com", Odometry),
            ("/grf/left", WrenchStamped),
            ("/grf/right", WrenchStamped),
            ("/truth/intent", TwistWithCovarianceStamped),
        ):
            msg = cls()
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t, S)
            msg.header.frame_id = "odom"
            if cls is WrenchStamped:
                msg.wrench.force.z = 700.0 + i
            elif cls is Odometry:
                msg.pose.pose.position.x = 0.01 * i
            else:
                msg.twist.twist.linear.x = 1.25
            out.append((topic, msg, t))
    return out


def write_walk(path: Path, messages: list[tuple[str, Any, int]], chunk_size: int = 1 << 20) -> Path:
    with BagWriter(path, {"generator": "test_replay_record"}, chunk_size=chunk_size) as writer:
        for topic, msg, t in messages:
            writer.write(topic, msg, t)
    return path


class Inbox:
    """Subscribes topics on a node and keeps (arrival monotonic time, msg) per topic."""

    def __init__(self, node: Any, topics: dict[str, type], reliable: bool = True) -> None:
        self.got: dict[str, list[tuple[float, Any]]] = {t: [] for t in topics}
        qos = QoSProfile(
            depth=1000, reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT
        )
        self._subs = [
            node.create_subscription(
                cls, topic, lambda m, t=topic: self.got[t].append((time.monotonic(), m)), qos
            )
            for topic, cls in topics.items()
        ]

    def count(self, topic: str) -> int:
        return len(self.got[topic])


def stamp_ns(msg: Any) -> int:
    return msg.header.stamp.sec * S + msg.header.stamp.nanosec


def cut_inside_last_chunk(path: Path, out: Path) -> Path:
    """Copy ``path`` to ``out`` truncated in the middle of its last chunk (located by mcap's index)."""
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and len(summary.chunk_indexes) >= 2
    last = max(summary.chunk_indexes, key=lambda i: i.chunk_start_offset)
    out.write_bytes(path.read_bytes()[: last.chunk_start_offset + last.chunk_length // 2])
    return out


# --------------------------------------------------------------------------------- schedule (no ROS)
def test_schedule_maps_bag_time_to_wall_time_scaled_by_rate() -> None:
    sched = ReplaySchedule(bag_start_ns=5 * S, rate=2.0, start_offset_ns=S, wall_start_ns=100 * S)
    assert sched.first_ns == 6 * S
    assert not sched.includes(6 * S - 1) and sched.includes(6 * S)
    assert sched.wall_time_ns(6 * S) == 100 * S
    assert sched.wall_time_ns(10 * S) == 102 * S  # 4 s of bag at rate 2 -> 2 s of wall
    assert sched.bag_time_ns(102 * S) == 10 * S
    assert sched.bag_time_ns(99 * S) == 6 * S, "the clock never runs before the first replayed time"
    slow = ReplaySchedule(0, rate=0.5)
    assert slow.wall_time_ns(S) == 2 * S
    again = sched.restarted(200 * S)
    assert again.wall_time_ns(10 * S) == 202 * S and again.first_ns == sched.first_ns
    for t in (6 * S, 7 * S + 123, 9 * S):
        assert abs(sched.bag_time_ns(sched.wall_time_ns(t)) - t) <= 1, "inverse up to ns rounding"


@given(
    start=st.integers(0, 2**62),
    offset=st.integers(0, 10 * S),
    rate=st.floats(0.05, 20.0),
    a=st.integers(0, 100 * S),
    b=st.integers(0, 100 * S),
)
def test_schedule_is_monotonic_and_scaled(start: int, offset: int, rate: float, a: int, b: int) -> None:
    sched = ReplaySchedule(start, rate, offset, wall_start_ns=12345)
    ta, tb = sched.first_ns + min(a, b), sched.first_ns + max(a, b)
    assert sched.wall_time_ns(ta) <= sched.wall_time_ns(tb)
    assert abs((sched.wall_time_ns(tb) - sched.wall_time_ns(ta)) - (tb - ta) / rate) <= 1.0
    assert abs(sched.bag_time_ns(sched.wall_time_ns(ta)) - ta) <= rate + 1


@pytest.mark.parametrize("kwargs", [{"rate": 0.0}, {"rate": -1.0}, {"start_offset_ns": -1}])
def test_schedule_rejects_bad_values(kwargs: dict[str, Any]) -> None:
    with pytest.raises(ParameterError):
        ReplaySchedule(0, **kwargs)


def test_our_from_to_arguments_are_not_taken_for_ros_remaps() -> None:
    ours, ros = split_ros_args(
        ["b.mcap", "--remap", "/a:=/b", "--ros-args", "-r", "__ns:=/x", "--", "--loop"]
    )
    assert ours == ["b.mcap", "--remap", "/a:=/b", "--loop"]
    assert ros == ["--ros-args", "-r", "__ns:=/x"]


def test_options_reject_bad_values() -> None:
    with pytest.raises(ParameterError, match="rate"):
        ReplayOptions(rate=0.0)
    with pytest.raises(ParameterError, match="reliab"):
        ReplayOptions(qos_reliability="sometimes")
    with pytest.raises(ParameterError, match="offset"):
        ReplayOptions(start_offset_s=-1.0)


# ------------------------------------------------------------------------------ in-process replay
TYPES = {
    "/com": Odometry,
    "/grf/left": WrenchStamped,
    "/grf/right": WrenchStamped,
    "/truth/intent": TwistWithCovarianceStamped,
}


@pytest.mark.parametrize("rate", [2.0, 0.5])
def test_replay_in_process_preserves_stamps_and_scales_time(
    tmp_path: Path, ros_context: Context, executor: SingleThreadedExecutor, rate: float
) -> None:
    duration = 1.0 if rate > 1 else 0.3
    messages = walk_messages(duration, 100.0)
    path = write_walk(tmp_path / "walk.mcap", messages)
    inbox = Inbox(make_node("sink", ros_context, executor), TYPES)
    player = make_node("player", ros_context, executor)
    spin_until(executor, lambda: player.count_subscribers("/com") > 0, 2.0)
    started = time.monotonic()
    result = replay_bag(player, path, ReplayOptions(rate=rate), executor)
    elapsed = time.monotonic() - started
    assert spin_until(executor, lambda: sum(map(inbox.count, TYPES)) == len(messages), 3.0)
    assert result.published == len(messages) and result.damage is None and result.passes == 1
    for topic in TYPES:
        sent = [m for tp, m, _ in messages if tp == topic]
        got = [m for _, m in inbox.got[topic]]
        assert got == sent, f"{topic}: messages (and their stamps) must arrive unchanged and in order"
    span = (messages[-1][2] - messages[0][2]) / S / rate
    assert span - 0.02 <= elapsed <= span + 0.25
    arrivals = np.array([a for a, _ in inbox.got["/com"]])
    stamps = np.array([stamp_ns(m) for _, m in inbox.got["/com"]]) / S
    # Pacing as the median wall/bag ratio over quarter-bag baselines: the subscriber shares the player's
    # executor, so a few of its callbacks can run late in a burst (a least-squares slope measured 0.63
    # instead of 0.5 on one loaded run) without the messages having been published off schedule.
    k = len(stamps) // 4
    slope = float(np.median((arrivals[k:] - arrivals[:-k]) / (stamps[k:] - stamps[:-k])))
    assert slope == pytest.approx(1.0 / rate, rel=0.05), "wall seconds per bag second = 1 / rate"


def test_replay_waits_for_a_matched_subscriber_before_the_first_message(
    tmp_path: Path, ros_context: Context, executor: SingleThreadedExecutor
) -> None:
    messages = walk_messages(0.2, 50.0)
    path = write_walk(tmp_path / "walk.mcap", messages)
    player = make_node("player", ros_context, executor)
    # No subscriber on /com: the wait lasts the timeout, then everything is played anyway.
    started = time.monotonic()
    result = replay_bag(
        player, path, ReplayOptions(rate=4.0, wait_for=("/com",), wait_timeout_s=0.5), executor
    )
    assert time.monotonic() - started >= 0.5 and result.published == len(messages)
    # With one: no message is published before the match, so the subscriber gets every one of them.
    inbox = Inbox(make_node("sink", ros_context, executor), TYPES)
    options = ReplayOptions(rate=4.0, wait_for=("com", "/grf/left"), wait_timeout_s=5.0)
    result = replay_bag(player, path, options, executor)
    assert spin_until(executor, lambda: sum(map(inbox.count, TYPES)) == len(messages), 3.0)
    with pytest.raises(BagError, match="not replayed"):
        replay_bag(player, path, ReplayOptions(wait_for=("/elsewhere",)), executor)
    with pytest.raises(ParameterError, match="wait timeout"):
        ReplayOptions(wait_timeout_s=-1.0)


def test_replay_offset_topics_remap_and_loop(
    tmp_path: Path, ros_context: Context, executor: SingleThreadedExecutor
) -> None:
    messages = walk_messages(0.4, 50.0)  # 20 samples per topic at 20 ms
    path = write_walk(tmp_path / "walk.mcap", messages)
    inbox = Inbox(
        make_node("sink", ros_context, executor), {"/renamed/com": Odometry, "/grf/left": WrenchStamped}
    )
    player = make_node("player", ros_context, executor)
    options = ReplayOptions(
        rate=4.0,
        start_offset_s=0.2,
        topics=("/com",),
        remap={"/com": "/renamed/com"},
        loop=True,
        max_passes=2,
        delay_s=0.3,
    )
    result = replay_bag(player, path, options, executor)
    spin_until(executor, lambda: inbox.count("/renamed/com") >= 20, 2.0)
    expected = [stamp_ns(m) for tp, m, t in messages if tp == "/com" and t >= T0_NS + 0.2 * S]
    assert len(expected) == 10
    assert result.passes == 2 and result.published == 20
    assert [stamp_ns(m) for _, m in inbox.got["/renamed/com"]] == expected * 2
    assert inbox.count("/grf/left") == 0, "--topics leaves the other topics out"


def test_replay_publishes_clock_before_messages(
    tmp_path: Path, ros_context: Context, executor: SingleThreadedExecutor
) -> None:
    messages = walk_messages(0.5, 20.0)
    path = write_walk(tmp_path / "walk.mcap", messages)
    sink = make_node("sink", ros_context, executor)
    clocks: list[int] = []
    sink.create_subscription(Clock, "/clock", lambda m: clocks.append(m.clock.sec * S + m.clock.nanosec), 100)
    inbox = Inbox(sink, {"/com": Odometry})
    player = make_node("player", ros_context, executor)
    spin_until(executor, lambda: player.count_subscribers("/com") > 0, 2.0)
    replay_bag(player, path, ReplayOptions(clock=True, delay_s=0.2), executor)
    spin_until(executor, lambda: inbox.count("/com") == 10, 2.0)
    assert clocks == sorted(clocks), "simulated time never goes backwards"
    assert clocks[0] == T0_NS and clocks[-1] == messages[-1][2]
    assert len(clocks) >= 0.5 * 0.45 * 100, "about 100 Hz of /clock over the 0.45 s of bag time"
    gaps = np.diff(clocks) / S
    assert gaps.max() < 0.05


def test_damaged_bag_replays_what_is_readable(
    tmp_path: Path, ros_context: Context, executor: SingleThreadedExecutor
) -> None:
    messages = walk_messages(0.5, 100.0)
    path = write_walk(tmp_path / "walk.mcap", messages, chunk_size=4000)
    cut = cut_inside_last_chunk(path, tmp_path / "cut.mcap")
    readable: list[Any] = []
    with pytest.raises(BagDamaged):
        readable.extend(read_bag(cut))  # keeps what was read before the damage
    inbox = Inbox(make_node("sink", ros_context, executor), TYPES)
    player = make_node("player", ros_context, executor)
    spin_until(executor, lambda: player.count_subscribers("/com") > 0, 2.0)
    result = replay_bag(player, cut, ReplayOptions(rate=10.0), executor)
    assert result.damage is not None and result.damage.messages_read == len(readable) > 0
    assert result.published == len(readable) < len(messages)
    assert spin_until(executor, lambda: sum(map(inbox.count, TYPES)) == len(readable), 2.0)


def test_replay_of_a_bag_written_by_rosbags(
    tmp_path: Path, ros_context: Context, executor: SingleThreadedExecutor
) -> None:
    store = get_typestore(Stores.ROS2_JAZZY)
    ts = store.types
    bagdir = tmp_path / "theirs"
    with Writer(bagdir, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection("/grf/right", "geometry_msgs/msg/WrenchStamped", typestore=store)
        for i in range(15):
            t = T0_NS + i * 10_000_000
            msg = ts["geometry_msgs/msg/WrenchStamped"](
                ts["std_msgs/msg/Header"](ts["builtin_interfaces/msg/Time"](*divmod(t, S)), "odom"),
                ts["geometry_msgs/msg/Wrench"](
                    ts["geometry_msgs/msg/Vector3"](0.0, 0.0, 10.0 * i),
                    ts["geometry_msgs/msg/Vector3"](0.0, 0.0, 0.0),
                ),
            )
            writer.write(conn, t, store.serialize_cdr(msg, "geometry_msgs/msg/WrenchStamped"))
    (mcap_file,) = bagdir.glob("*.mcap")
    inbox = Inbox(make_node("sink", ros_context, executor), {"/grf/right": WrenchStamped})
    player = make_node("player", ros_context, executor)
    spin_until(executor, lambda: player.count_subscribers("/grf/right") > 0, 2.0)
    result = replay_bag(player, mcap_file, ReplayOptions(rate=5.0), executor)
    assert spin_until(executor, lambda: inbox.count("/grf/right") == 15, 2.0)
    assert result.published == 15
    assert [m.wrench.force.z for _, m in inbox.got["/grf/right"]] == [10.0 * i for i in range(15)]
    assert [stamp_ns(m) for _, m in inbox.got["/grf/right"]] == [T0_NS + i * 10_000_000 for i in range(15)]


# ------------------------------------------------------------------------------ in-process record
def test_record_in_process_writes_what_arrives(
    tmp_path: Path, ros_context: Context, executor: SingleThreadedExecutor
) -> None:
    source = make_node("source", ros_context, executor)
    pub_com = source.create_publisher(Odometry, "/com", 100)
    pub_grf = source.create_publisher(WrenchStamped, "/grf/left", 100)
    recorder = make_node("recorder", ros_context, executor)
    sent: list[Any] = []

    def tick() -> None:
        if (
            len(sent) >= 40
            or recorder.count_subscribers("/com") == 0
            or recorder.count_subscribers("/grf/left") == 0
        ):
            return
        i = len(sent)
        msg = Odometry() if i % 2 == 0 else WrenchStamped()
        msg.header.stamp.sec, msg.header.stamp.nanosec = 100 + i, 7
        (pub_com if i % 2 == 0 else pub_grf).publish(msg)
        sent.append(msg)

    source.create_timer(0.005, tick)
    out = tmp_path / "rec.mcap"
    options = RecordOptions(("/com", "/grf/left"), types={"/grf/left": "geometry_msgs/msg/WrenchStamped"})
    counts = record_topics(recorder, out, options, executor, duration_s=5.0, stop_after=40)
    assert counts == {"/com": 20, "/grf/left": 20}
    got = list(read_bag(out))
    assert [m.msg for m in got if m.topic == "/com"] == sent[0::2]
    assert [m.msg for m in got if m.topic == "/grf/left"] == sent[1::2]
    log_times = [m.log_time_ns for m in got]
    assert log_times == sorted(log_times) and abs(log_times[-1] / S - time.time()) < 10.0
    assert all(0 < m.log_time_ns - m.publish_time_ns < S for m in got), "publish time = sender's stamp"
    info = bag_info(out)
    assert info.damage is None and info.topics["/com"].type_name == "nav_msgs/msg/Odometry"
    assert info.topics["/com"].offered_qos_profiles[0]["reliability"] == "reliable"
    assert info.metadata["dualslip_ros"]["generator"] == "dualslip_ros.bags.record"


# ----------------------------------------------------------------------------------- subprocesses
def test_replay_subprocess_with_clock_delivers_over_dds(
    tmp_path: Path, ros_context: Context, executor: SingleThreadedExecutor
) -> None:
    messages = walk_messages(0.6, 50.0)
    path = write_walk(tmp_path / "walk.mcap", messages)
    sink = make_node("sink", ros_context, executor)
    inbox = Inbox(sink, {**TYPES, "/walker/com": Odometry})
    clocks: list[int] = []
    sink.create_subscription(
        Clock,
        "/clock",
        lambda m: clocks.append(m.clock.sec * S + m.clock.nanosec),
        QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT),
    )
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "dualslip_ros.bags.replay",
            str(path),
            "--clock",
            "--rate",
            "2",
            "--delay",
            "1.5",
            # the sink's subscriptions matched before the first message, however slow discovery is
            # (a loaded machine once took longer than the delay: nothing arrived)
            "--wait-for",
            *TYPES,
            "--wait-timeout",
            "20",
            "--remap",
            "/com:=/walker/com",
            "--ros-args",
            "-r",
            "__node:=test_player",
        ],
        env=child_env(ROS_DOMAIN_ID),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        spin_until(executor, lambda: proc.poll() is not None, 30.0)
        spin_until(executor, lambda: sum(map(inbox.count, inbox.got)) == len(messages), 1.0)
    finally:
        if proc.poll() is None:
            proc.kill()
        _, err = proc.communicate(timeout=5)
    assert proc.returncode == 0, err
    assert "Traceback" not in err
    assert sum(map(inbox.count, TYPES)) + inbox.count("/walker/com") == len(messages)
    assert inbox.count("/com") == 0, "the remapped topic is published under its new name only"
    assert [stamp_ns(m) for _, m in inbox.got["/walker/com"]] == [t for tp, _, t in messages if tp == "/com"]
    assert len(clocks) >= 10 and clocks == sorted(clocks) and clocks[-1] == messages[-1][2]


def test_replay_subprocess_damaged_bag_exits_1(tmp_path: Path) -> None:
    path = write_walk(tmp_path / "walk.mcap", walk_messages(0.2, 100.0), chunk_size=2000)
    cut = cut_inside_last_chunk(path, tmp_path / "cut.mcap")
    proc = subprocess.run(
        [sys.executable, "-m", "dualslip_ros.bags.replay", str(cut), "--rate", "20"],
        env=child_env(ROS_DOMAIN_ID),
        capture_output=True,
        text=True,
        timeout=20,
        check=False,
    )
    assert proc.returncode == 1
    assert "damaged at byte offset" in proc.stderr and str(cut) in proc.stderr
    assert "Traceback" not in proc.stderr


def _start_recorder(out: Path, *extra: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "dualslip_ros.bags.record", "--output", str(out), "/grf/left", *extra],
        env=child_env(ROS_DOMAIN_ID),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _feed(executor: SingleThreadedExecutor, node: Any, n: int) -> list[WrenchStamped]:
    """Publish ``n`` WrenchStamped on /grf/left once the recorder subscribed; returns them."""
    pub = node.create_publisher(WrenchStamped, "/grf/left", 1000)
    assert spin_until(executor, lambda: pub.get_subscription_count() > 0, 8.0), "recorder never subscribed"
    spin_until(executor, lambda: False, 0.3)  # let the subscription settle
    sent = []
    for i in range(n):
        msg = WrenchStamped()
        msg.header.stamp.sec, msg.header.stamp.nanosec = 50 + i, 11
        msg.wrench.force.z = float(i)
        pub.publish(msg)
        sent.append(msg)
        executor.spin_once(timeout_sec=0.001)
    return sent


def test_record_subprocess_killed_keeps_flushed_chunks(
    tmp_path: Path, ros_context: Context, executor: SingleThreadedExecutor
) -> None:
    out = tmp_path / "killed.mcap"
    proc = _start_recorder(out, "--chunk-size", "2000", "--flush-interval", "1000")
    try:
        sent = _feed(executor, make_node("feeder", ros_context, executor), 200)
        # Wait until the recorder's file stops growing: all full chunks are on disk.
        last, stable_since = -1, time.monotonic()
        while time.monotonic() - stable_since < 0.5 and proc.poll() is None:
            size = out.stat().st_size if out.exists() else 0
            if size != last:
                last, stable_since = size, time.monotonic()
            executor.spin_once(timeout_sec=0.05)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=5)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.communicate(timeout=5)
    got: list[Any] = []
    with pytest.raises(BagDamaged) as caught:
        got.extend(m.msg for m in read_bag(out))
    per_chunk = 2000 // 100 + 1  # a WrenchStamped record is a bit over 100 bytes
    assert len(sent) - per_chunk <= len(got) < len(sent), "at most the last chunk is lost"
    assert got == sent[: len(got)], "what survives is exactly the first messages, intact"
    assert caught.value.messages_read == len(got)
    assert bag_info(out).metadata["dualslip_ros"]["generator"] == "dualslip_ros.bags.record"


def test_record_subprocess_sigint_finalises_the_bag(
    tmp_path: Path, ros_context: Context, executor: SingleThreadedExecutor
) -> None:
    out = tmp_path / "stopped.mcap"
    proc = _start_recorder(out)
    try:
        sent = _feed(executor, make_node("feeder", ros_context, executor), 50)
        spin_until(executor, lambda: False, 0.5)
        # An impatient Ctrl-C: signals keep coming while the recorder closes the bag.
        deadline = time.monotonic() + 8.0
        while proc.poll() is None and time.monotonic() < deadline:
            proc.send_signal(signal.SIGINT)
            time.sleep(0.002)
        proc.wait(timeout=1)
    finally:
        if proc.poll() is None:
            proc.kill()
        _, err = proc.communicate(timeout=5)
    assert proc.returncode == 0, err
    assert "Traceback" not in err and "was finalised" in err
    info = bag_info(out)
    assert info.damage is None and info.message_count == 50
    assert [m.msg for m in read_bag(out)] == sent


def test_replay_subprocess_ctrl_c_stops_cleanly(tmp_path: Path) -> None:
    path = write_walk(tmp_path / "walk.mcap", walk_messages(0.5, 20.0))
    proc = subprocess.Popen(
        [sys.executable, "-m", "dualslip_ros.bags.replay", str(path), "--loop", "--clock"],
        env=child_env(ROS_DOMAIN_ID),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        time.sleep(2.0)  # started and looping
        assert proc.poll() is None, "a looping replay keeps running"
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=5)
    finally:
        if proc.poll() is None:
            proc.kill()
        _, err = proc.communicate(timeout=5)
    assert proc.returncode == 0, err
    assert "Traceback" not in err and "stopped" in err
