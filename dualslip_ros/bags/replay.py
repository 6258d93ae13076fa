"""``replay``: play a rosbag2 MCAP bag into the ROS graph, like ``ros2 bag play`` (which needs rosbag2).

Every message is published at its recorded (log) time scaled by ``--rate``: with the bag's first replayed
time ``t_first = t_start + start_offset`` and the wall time ``w0`` at which playback begins, a message
logged at ``t`` is published at wall time ``w(t) = w0 + (t - t_first) / rate``. With ``--clock`` the bag
time ``t(w) = t_first + (w - w0) * rate`` is published on ``/clock`` (``rosgraph_msgs/msg/Clock``) about
100 times a second and, exactly, right before each message, so nodes with ``use_sim_time:=true`` see the
recorded time. ``--loop`` starts over (with a new ``w0``) when the bag ends; otherwise replay ends with
the bag. The CDR bytes are published unchanged, so header stamps are exactly as recorded.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import rclpy
from rclpy.duration import Duration
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from dualslip_ros.bags.rosbag_io import BagInfo, TopicInfo, bag_info, message_class, read_serialized
from dualslip_ros.errors import BagDamaged, BagError, ParameterError, user_message

CLOCK_TOPIC = "/clock"
NS_PER_S = 1_000_000_000


@dataclass(frozen=True)
class ReplaySchedule:
    """The ROS-free timing of a replay (module docstring): bag time <-> wall time, both in ns."""

    bag_start_ns: int
    rate: float = 1.0
    start_offset_ns: int = 0
    wall_start_ns: int = 0

    def __post_init__(self) -> None:
        if not self.rate > 0.0:
            raise ParameterError(f"replay rate must be > 0, got {self.rate}")
        if self.start_offset_ns < 0:
            raise ParameterError(f"start offset must be >= 0 s, got {self.start_offset_ns / NS_PER_S} s")

    @property
    def first_ns(self) -> int:
        """The first bag time that is replayed, ``t_first = t_start + start_offset``."""
        return self.bag_start_ns + self.start_offset_ns

    def includes(self, log_time_ns: int) -> bool:
        """Whether a message logged at ``log_time_ns`` is replayed (not before the start offset)."""
        return log_time_ns >= self.first_ns

    def wall_time_ns(self, log_time_ns: int) -> int:
        """``w(t) = w0 + (t - t_first) / rate``: when to publish a message logged at ``t``."""
        return self.wall_start_ns + round((log_time_ns - self.first_ns) / self.rate)

    def bag_time_ns(self, wall_ns: int) -> int:
        """``t(w) = t_first + (w - w0) * rate``, never before ``t_first``: the simulated time at ``w``."""
        return self.first_ns + max(0, round((wall_ns - self.wall_start_ns) * self.rate))

    def restarted(self, wall_start_ns: int) -> ReplaySchedule:
        """The same schedule beginning again at ``wall_start_ns`` (for ``--loop``)."""
        return ReplaySchedule(self.bag_start_ns, self.rate, self.start_offset_ns, wall_start_ns)


@dataclass(frozen=True)
class ReplayOptions:
    """What to replay and how (the CLI flags)."""

    rate: float = 1.0
    clock: bool = False
    clock_hz: float = 100.0
    loop: bool = False
    max_passes: int | None = None  # with loop: stop after this many passes (None: until shutdown)
    start_offset_s: float = 0.0
    delay_s: float = 0.0
    wait_for: tuple[str, ...] = ()  # topics (bag names) that must have a matched subscriber before playing
    wait_timeout_s: float = 10.0  # how long to wait for them; then play anyway, with a warning
    topics: tuple[str, ...] | None = None
    remap: Mapping[str, str] = field(default_factory=dict)
    qos_reliability: str | None = None  # None: as the bag's publishers offered

    def __post_init__(self) -> None:
        if not self.clock_hz > 0.0:
            raise ParameterError(f"clock rate must be > 0 Hz, got {self.clock_hz}")
        if self.max_passes is not None and self.max_passes < 1:
            raise ParameterError(f"max_passes must be >= 1, got {self.max_passes}")
        if self.delay_s < 0.0:
            raise ParameterError(f"delay must be >= 0 s, got {self.delay_s}")
        if not self.wait_timeout_s >= 0.0:
            raise ParameterError(f"wait timeout must be >= 0 s, got {self.wait_timeout_s}")
        if self.qos_reliability not in (None, "reliable", "best_effort"):
            raise ParameterError(
                f"qos reliability must be reliable or best_effort, got {self.qos_reliability!r}"
            )
        ReplaySchedule(0, self.rate, round(self.start_offset_s * NS_PER_S))  # validates rate and offset


@dataclass(frozen=True)
class ReplayResult:
    """How a replay went: messages published, passes through the bag, and damage found (if any)."""

    published: int
    passes: int
    damage: BagDamaged | None = None


def _reliability(topic: TopicInfo, override: str | None) -> ReliabilityPolicy:
    """The override, else what all recorded publishers offered (v8 ints or v9 names), else reliable."""
    if override is not None:
        return ReliabilityPolicy.BEST_EFFORT if override == "best_effort" else ReliabilityPolicy.RELIABLE
    offered = {str(p.get("reliability", "")).lower() for p in topic.offered_qos_profiles}
    return (
        ReliabilityPolicy.BEST_EFFORT
        if offered and offered <= {"best_effort", "2"}
        else ReliabilityPolicy.RELIABLE
    )


def _durability(topic: TopicInfo) -> DurabilityPolicy:
    offered = {str(p.get("durability", "")).lower() for p in topic.offered_qos_profiles}
    if offered and offered <= {"transient_local", "1"}:
        return DurabilityPolicy.TRANSIENT_LOCAL
    return DurabilityPolicy.VOLATILE


def _normalise_topic(name: str) -> str:
    return name if name.startswith("/") else f"/{name}"


class _Player:
    """Publishes one bag on one node; waiting is done by spinning ``executor`` (so subscribers on the
    same executor get their callbacks) or by sleeping."""

    def __init__(
        self,
        node: Node,
        path: Path,
        info: BagInfo,
        options: ReplayOptions,
        executor: Executor | None,
        clock_ns: Callable[[], int],
    ) -> None:
        self._node = node
        self._path = path
        self._options = options
        self._executor = executor
        self._now = clock_ns
        wanted = None if options.topics is None else {_normalise_topic(t) for t in options.topics}
        missing = sorted(wanted - set(info.topics)) if wanted else []
        if missing:
            raise BagError(
                f"bag {path} has no topic(s) {', '.join(missing)}; it has {', '.join(sorted(info.topics))}"
            )
        unknown = sorted(set(options.remap) - set(info.topics))
        if unknown:
            raise BagError(f"--remap names topic(s) {', '.join(unknown)} that bag {path} does not have")
        self._topics = [t for t in info.topics.values() if wanted is None or t.name in wanted]
        self._publishers: dict[str, Any] = {}
        for topic in self._topics:
            qos = QoSProfile(
                history=HistoryPolicy.KEEP_LAST,
                depth=100,
                reliability=_reliability(topic, options.qos_reliability),
                durability=_durability(topic),
            )
            out_name = options.remap.get(topic.name, topic.name)
            self._publishers[topic.name] = node.create_publisher(
                message_class(topic.type_name), out_name, qos
            )
        self._clock_pub = node.create_publisher(Clock, CLOCK_TOPIC, 10) if options.clock else None
        self._last_clock_ns = -1
        self._clock_period_ns = round(NS_PER_S / options.clock_hz)
        self._next_clock_wall = 0

    def finish(self, timeout_s: float) -> bool:
        """Wait (up to ``timeout_s``) until reliable subscribers acknowledged everything published, then
        remove the publishers from the node; True if everything was acknowledged in time."""
        acked = True
        deadline = time.monotonic() + timeout_s
        publishers = [*self._publishers.values(), *([self._clock_pub] if self._clock_pub else [])]
        self._publishers.clear()
        self._clock_pub = None
        for pub in publishers:
            if timeout_s > 0.0 and self._node.context.ok():
                left = max(0.0, deadline - time.monotonic())
                acked = pub.wait_for_all_acked(Duration(nanoseconds=round(left * NS_PER_S))) and acked
            self._node.destroy_publisher(pub)
        return acked

    def wait_for_subscribers(self, topics: Sequence[str], timeout_s: float) -> list[str]:
        """Wait until each of ``topics`` (bag names) has a matched subscriber, at most ``timeout_s``;
        returns those that still have none. A subscriber that exists but is not yet matched (DDS discovery
        still running) misses every message published before the match."""
        names = [_normalise_topic(t) for t in topics]
        unknown = sorted(set(names) - set(self._publishers))
        if unknown:
            raise BagError(
                f"--wait-for names topic(s) {', '.join(unknown)} that are not replayed from {self._path}"
            )
        deadline = self._now() + round(timeout_s * NS_PER_S)
        while True:
            waiting = [n for n in names if self._publishers[n].get_subscription_count() == 0]
            if not waiting or self._now() >= deadline:
                return waiting
            self.wait_until(min(self._now() + 20_000_000, deadline), None)

    @property
    def topic_names(self) -> list[str]:
        return [t.name for t in self._topics]

    def _publish_clock(self, bag_ns: int) -> None:
        if self._clock_pub is None or bag_ns <= self._last_clock_ns:
            return
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(bag_ns, NS_PER_S)
        self._clock_pub.publish(msg)
        self._last_clock_ns = bag_ns

    def wait_until(self, wall_ns: int, schedule: ReplaySchedule | None, next_bag_ns: int = 0) -> None:
        """Wait until ``wall_ns``, publishing /clock at the clock rate when there is a schedule; the clock
        is held at ``next_bag_ns`` (the next message's time) so it never runs ahead of the bag."""
        while True:
            if not self._node.context.ok():
                raise ExternalShutdownException()
            now = self._now()
            if schedule is not None and self._clock_pub is not None and now >= self._next_clock_wall:
                self._publish_clock(min(schedule.bag_time_ns(now), next_bag_ns))
                self._next_clock_wall = now + self._clock_period_ns
            if now >= wall_ns:
                return
            until = (
                wall_ns
                if self._clock_pub is None or schedule is None
                else min(wall_ns, self._next_clock_wall)
            )
            timeout_s = max(0.0, (until - now) / NS_PER_S)
            if self._executor is not None:
                self._executor.spin_once(timeout_sec=timeout_s)
            else:
                time.sleep(timeout_s)

    def play_once(self, schedule: ReplaySchedule) -> tuple[int, BagDamaged | None]:
        """One pass through the bag; returns (messages published, damage or None)."""
        published = 0
        self._last_clock_ns = -1
        self._publish_clock(schedule.first_ns)
        self._next_clock_wall = schedule.wall_start_ns + self._clock_period_ns
        try:
            for item in read_serialized(self._path, self.topic_names):
                if not schedule.includes(item.log_time_ns):
                    continue
                self.wait_until(schedule.wall_time_ns(item.log_time_ns), schedule, item.log_time_ns)
                self._publish_clock(item.log_time_ns)
                self._publishers[item.topic].publish(item.data)
                published += 1
        except BagDamaged as damage:
            return published, damage
        return published, None


def replay_bag(
    node: Node,
    path: str | Path,
    options: ReplayOptions = ReplayOptions(),
    executor: Executor | None = None,
    clock_ns: Callable[[], int] = time.monotonic_ns,
) -> ReplayResult:
    """Replay ``path`` through publishers created on ``node``; returns when the bag (or, with ``loop``,
    the node's context) ends. Pass the ``executor`` that spins other nodes of the test or application so
    that they keep running while the replay waits. A damaged bag is replayed up to the damage, which is
    reported in the result. Raises :class:`BagError` for an unreadable bag or unknown topics."""
    path = Path(path)
    info = bag_info(path)
    player = _Player(node, path, info, options, executor, clock_ns)
    offset_ns = round(options.start_offset_s * NS_PER_S)
    if options.wait_for:
        waiting = player.wait_for_subscribers(options.wait_for, options.wait_timeout_s)
        if waiting:
            node.get_logger().warning(
                f"no subscriber matched {', '.join(waiting)} within {options.wait_timeout_s:g} s: "
                "playing anyway"
            )
    if options.delay_s > 0.0:  # lets DDS discovery match the new publishers before the first message
        player.wait_until(clock_ns() + round(options.delay_s * NS_PER_S), None)
    schedule = ReplaySchedule(info.start_ns, options.rate, offset_ns, clock_ns())
    total, passes = 0, 0
    try:
        while True:
            published, damage = player.play_once(schedule)
            total += published
            passes += 1
            done = options.max_passes is not None and passes >= options.max_passes
            if damage is not None or not options.loop or published == 0 or done:
                break
            schedule = schedule.restarted(clock_ns())
    except BaseException:  # Ctrl-C, shutdown: no waiting; the node and its publishers go away anyway
        with contextlib.suppress(Exception):
            player.finish(timeout_s=0.0)
        raise
    # Destroying a publisher (or the process) right away could drop the last messages in flight; acks
    # arrive with DDS heartbeats (Fast DDS: every few seconds), so wait a little, not for all of them.
    player.finish(timeout_s=0.5)
    return ReplayResult(total, passes, damage)


def split_ros_args(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """Split ``argv`` (without the program name) into (our arguments, ROS arguments). ROS arguments run
    from ``--ros-args`` to a closing ``--`` or the end. Unlike ``rclpy.utilities.remove_ros_args`` this
    leaves our own ``FROM:=TO`` arguments alone (rcl would take them for legacy remapping rules)."""
    ours: list[str] = []
    ros: list[str] = []
    inside = False
    for arg in argv:
        if arg == "--ros-args":
            inside = True
            ros.append(arg)
        elif inside and arg == "--":
            inside = False
        elif inside:
            ros.append(arg)
        else:
            ours.append(arg)
    return ours, ros


def _parse_remaps(items: Iterable[str]) -> dict[str, str]:
    remap: dict[str, str] = {}
    for item in items:
        source, sep, target = item.partition(":=")
        if not sep or not source or not target:
            raise ParameterError(f"--remap expects FROM:=TO, got {item!r}")
        remap[_normalise_topic(source)] = _normalise_topic(target)
    return remap


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="replay", description="Play a rosbag2 MCAP bag into the ROS graph (like `ros2 bag play`)."
    )
    parser.add_argument("bag", type=Path, help="the .mcap file")
    parser.add_argument("--rate", type=float, default=1.0, help="playback speed factor (default 1.0)")
    parser.add_argument("--clock", action="store_true", help="publish the bag time on /clock (~100 Hz)")
    parser.add_argument("--clock-hz", type=float, default=100.0, help="/clock rate in Hz (default 100)")
    parser.add_argument("--loop", action="store_true", help="start over when the bag ends")
    parser.add_argument(
        "--start-offset", type=float, default=0.0, metavar="S", help="skip the first S seconds"
    )
    parser.add_argument("--delay", type=float, default=0.0, metavar="S", help="wait S seconds before playing")
    parser.add_argument(
        "--wait-for",
        nargs="+",
        default=[],
        metavar="TOPIC",
        help="before playing, wait until each TOPIC has a matched subscriber (see --wait-timeout)",
    )
    parser.add_argument(
        "--wait-timeout", type=float, default=10.0, metavar="S", help="longest --wait-for wait (default 10 s)"
    )
    parser.add_argument("--topics", nargs="+", metavar="TOPIC", help="replay only these topics")
    parser.add_argument("--remap", nargs="+", default=[], metavar="FROM:=TO", help="publish FROM as TO")
    parser.add_argument(
        "--qos-reliability", choices=("reliable", "best_effort"), help="override the recorded reliability"
    )
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """CLI entry point: parse, wire a node, replay, shut down. Exit 0 on success or Ctrl-C, 1 on error."""
    ours, ros_args = split_ros_args(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(ours)
    try:
        options = ReplayOptions(
            rate=args.rate,
            clock=args.clock,
            clock_hz=args.clock_hz,
            loop=args.loop,
            start_offset_s=args.start_offset,
            delay_s=args.delay,
            wait_for=tuple(args.wait_for),
            wait_timeout_s=args.wait_timeout,
            topics=tuple(args.topics) if args.topics else None,
            remap=_parse_remaps(args.remap),
            qos_reliability=args.qos_reliability,
        )
    except ParameterError as exc:
        print(user_message("replay", exc), file=sys.stderr)
        return 2
    rclpy.init(args=["replay", *ros_args])
    node = rclpy.create_node("dualslip_replay")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    code = 0
    try:
        result = replay_bag(node, args.bag, options, executor)
        print(f"replay: published {result.published} messages from {args.bag} in {result.passes} pass(es)")
        if result.damage is not None:
            print(user_message("replay", result.damage), file=sys.stderr)
            code = 1
    except (KeyboardInterrupt, ExternalShutdownException):
        print("replay: stopped", file=sys.stderr)
    except BagError as exc:
        print(user_message("replay", exc), file=sys.stderr)
        code = 1
    finally:
        executor.remove_node(node)
        node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
