"""``record``: write what arrives on ROS topics into a rosbag2 MCAP bag (like ``ros2 bag record``).

Each topic's type is taken from the ROS graph once a publisher appears (or given with
``--type TOPIC:=pkg/msg/Type``); its subscription QoS adapts to the publishers as rosbag2 does (reliable only
if every publisher is, transient-local only if every publisher is), and their offered QoS is stored in the
bag. Messages are stored as received (CDR bytes, never re-serialised), log time = receive time on the
node's clock, publish time = the sender's source timestamp. The bag is written straight to its final path
and every chunk is flushed to the OS as soon as it is complete (and at least every ``--flush-interval``
seconds), so a recorder killed even with SIGKILL loses at most the chunk in progress; Ctrl-C or SIGTERM
finalises the file properly.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import rclpy
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from dualslip_ros import __version__
from dualslip_ros.bags.replay import split_ros_args
from dualslip_ros.bags.rosbag_io import BagWriter, QosProfile, message_class, split_type_name
from dualslip_ros.errors import BagError, ParameterError, user_message

NS_PER_S = 1_000_000_000


@dataclass(frozen=True)
class RecordOptions:
    """What to record: topics (absolute names), known types, and how often to poll the graph/flush."""

    topics: tuple[str, ...]
    types: Mapping[str, str] = field(default_factory=dict)  # topic -> pkg/msg/Type
    flush_interval_s: float = 1.0
    discovery_period_s: float = 0.1

    def __post_init__(self) -> None:
        if not self.topics:
            raise ParameterError("record needs at least one topic")
        for topic in (*self.topics, *self.types):
            if not topic.startswith("/"):
                raise ParameterError(f"topic {topic!r} must be an absolute name like /com")
        for type_name in self.types.values():
            try:
                split_type_name(type_name)
            except BagError as exc:
                raise ParameterError(str(exc)) from None
        if not self.flush_interval_s > 0.0 or not self.discovery_period_s > 0.0:
            raise ParameterError("flush interval and discovery period must be > 0 s")


def _qos_of(profile: QoSProfile) -> QosProfile:
    """An rclpy QoS profile as rosbag2 stores it."""

    def ns(duration: Any) -> int:
        return int(duration.nanoseconds)

    return QosProfile(
        history=profile.history.name.lower(),  # rmw's policy names, as rosbag2 writes them
        depth=int(profile.depth),
        reliability=profile.reliability.name.lower(),
        durability=profile.durability.name.lower(),
        deadline_ns=ns(profile.deadline),
        lifespan_ns=ns(profile.lifespan),
        liveliness=profile.liveliness.name.lower(),
        liveliness_lease_duration_ns=ns(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


class Recorder:
    """Subscribes ``options.topics`` on ``node`` and writes every message to ``writer``.

    Topics whose type is not known yet are looked up in the graph every ``discovery_period_s``.
    """

    def __init__(self, node: Node, writer: BagWriter, options: RecordOptions) -> None:
        self._node = node
        self._writer = writer
        self._options = options
        self._subscriptions: dict[str, Any] = {}
        self._counts: dict[str, int] = dict.fromkeys(options.topics, 0)
        self._discover()
        self._discovery_timer = node.create_timer(options.discovery_period_s, self._discover)
        self._flush_timer = node.create_timer(options.flush_interval_s, self._writer.flush)

    @property
    def counts(self) -> dict[str, int]:
        """Messages recorded per topic so far."""
        return dict(self._counts)

    @property
    def subscribed(self) -> list[str]:
        """Topics with a live subscription."""
        return list(self._subscriptions)

    def _discover(self) -> None:
        pending = [t for t in self._options.topics if t not in self._subscriptions]
        if not pending:
            return
        graph = dict(self._node.get_topic_names_and_types())
        for topic in pending:
            type_name = self._options.types.get(topic)
            if type_name is None:
                types = graph.get(topic, [])
                if len(types) > 1:
                    self._node.get_logger().error(f"{topic} has several types {types}; give --type")
                    continue
                if not types:
                    continue
                type_name = types[0]
            self._subscribe(topic, type_name)

    def _subscribe(self, topic: str, type_name: str) -> None:
        publishers = self._node.get_publishers_info_by_topic(topic)
        offered = [_qos_of(p.qos_profile) for p in publishers]
        reliable = bool(publishers) and all(q.reliability == "reliable" for q in offered)
        latched = bool(publishers) and all(q.durability == "transient_local" for q in offered)
        qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=1000,
            reliability=ReliabilityPolicy.RELIABLE
            if reliable or not publishers
            else ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
        )
        digest = str(publishers[0].topic_type_hash) if publishers else None
        self._writer.add_topic(
            topic, type_name, offered or None, digest if digest and digest.startswith("RIHS") else None
        )

        def on_message(data: bytes, info: Any) -> None:
            log_ns = self._node.get_clock().now().nanoseconds
            source = info.get("source_timestamp", 0) if isinstance(info, Mapping) else 0
            self._writer.write_serialized(topic, data, log_ns, int(source) or log_ns)
            self._counts[topic] += 1

        # The ignore below: rclpy annotates the callback as one-argument, but Subscription also takes
        # (message, MessageInfo) callbacks, which is how the source timestamp is read.
        self._subscriptions[topic] = self._node.create_subscription(
            message_class(type_name),
            topic,
            on_message,  # type: ignore[arg-type]
            qos,
            raw=True,
        )
        self._node.get_logger().info(f"recording {topic} ({type_name})")

    def destroy(self) -> None:
        """Remove the subscriptions and timers from the node (the writer stays open)."""
        for sub in self._subscriptions.values():
            self._node.destroy_subscription(sub)
        self._node.destroy_timer(self._discovery_timer)
        self._node.destroy_timer(self._flush_timer)
        self._subscriptions.clear()


def provenance(topics: Iterable[str]) -> dict[str, str]:
    """The ``dualslip_ros`` metadata of a recorded (measured, not synthesised) bag."""
    return {
        "generator": "dualslip_ros.bags.record",
        "version": __version__,
        "source": "recorded from a live ROS graph (not synthesised)",
        "topics": " ".join(topics),
        "started_utc": datetime.now(timezone.utc).isoformat(timespec="seconds"),  # noqa: UP017 - py3.10
    }


def record_topics(
    node: Node,
    output: str | Path,
    options: RecordOptions,
    executor: Executor,
    duration_s: float | None = None,
    stop_after: int | None = None,
    chunk_size: int = 1024 * 1024,
    overwrite: bool = False,
    stop: threading.Event | None = None,
) -> dict[str, int]:
    """Record on ``node`` (spun by ``executor``) into ``output`` until ``duration_s`` has passed, or
    ``stop_after`` messages were recorded, or ``stop`` is set, or the context shuts down; the bag is
    always finalised. Returns the per-topic message counts."""
    writer = BagWriter(
        output, provenance(options.topics), chunk_size=chunk_size, atomic=False, overwrite=overwrite
    )
    recorder = Recorder(node, writer, options)
    deadline = None if duration_s is None else time.monotonic() + duration_s
    try:
        while node.context.ok() and not (stop is not None and stop.is_set()):
            if deadline is not None and time.monotonic() >= deadline:
                break
            if stop_after is not None and sum(recorder.counts.values()) >= stop_after:
                break
            executor.spin_once(timeout_sec=0.05)
    finally:
        recorder.destroy()
        writer.close()
    return recorder.counts


def _parse_types(items: Iterable[str]) -> dict[str, str]:
    types: dict[str, str] = {}
    for item in items:
        topic, sep, type_name = item.partition(":=")
        if not sep or not topic or not type_name:
            raise ParameterError(f"--type expects TOPIC:=pkg/msg/Type, got {item!r}")
        types[topic if topic.startswith("/") else f"/{topic}"] = type_name
    return types


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="record", description="Record ROS topics into a rosbag2 MCAP bag.")
    parser.add_argument("topics", nargs="+", help="topics to record, e.g. /com /grf/left /grf/right")
    parser.add_argument("--output", "-o", type=Path, required=True, help="the .mcap file to write")
    parser.add_argument(
        "--type",
        action="append",
        default=[],
        metavar="TOPIC:=pkg/msg/Type",
        help="type of a topic (else taken from the graph); repeatable",
    )
    parser.add_argument("--chunk-size", type=int, default=1024 * 1024, help="chunk size in bytes (1 MiB)")
    parser.add_argument(
        "--flush-interval",
        type=float,
        default=1.0,
        metavar="S",
        help="close the chunk in progress at least every S seconds (1.0)",
    )
    parser.add_argument("--duration", type=float, default=None, metavar="S", help="stop after S seconds")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing output file")
    return parser


def stop_on_signals() -> threading.Event:
    """An event that SIGINT and SIGTERM set, in place of rclpy's handlers.

    rclpy's handler shuts the context down on a thread of its own and then chains to Python's, whose
    KeyboardInterrupt can land inside ``BagWriter.close`` and leave the bag without its footer. A flag
    the record loop polls (every 50 ms) lets the close run to the end; later signals only set it again
    (``main`` ignores them once the bag is closed, as Python's exit would restore the killing default).
    """
    stop = threading.Event()

    def _handler(signum: int, frame: Any) -> None:
        stop.set()

    signal.signal(signal.SIGINT, _handler)
    signal.signal(signal.SIGTERM, _handler)
    return stop


def main(argv: Sequence[str] | None = None) -> int:
    """CLI entry point: parse, wire a node, record until Ctrl-C/SIGTERM/--duration, finalise the bag."""
    ours, ros_args = split_ros_args(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(ours)
    try:
        topics = tuple(t if t.startswith("/") else f"/{t}" for t in args.topics)
        options = RecordOptions(topics, _parse_types(args.type), flush_interval_s=args.flush_interval)
        if args.chunk_size < 1:
            raise ParameterError(f"--chunk-size must be positive, got {args.chunk_size}")
        if args.output.exists() and not args.overwrite:
            raise ParameterError(f"{args.output} exists; pass --overwrite to replace it")
    except ParameterError as exc:
        print(user_message("record", exc), file=sys.stderr)
        return 2
    stop = stop_on_signals()
    rclpy.init(args=["record", *ros_args], signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("dualslip_record")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    code = 0
    try:
        counts = record_topics(
            node,
            args.output,
            options,
            executor,
            args.duration,
            None,
            args.chunk_size,
            overwrite=args.overwrite,
            stop=stop,
        )
        if stop.is_set():
            print(f"record: stopped; {args.output} was finalised", file=sys.stderr)
        print(f"record: wrote {sum(counts.values())} messages to {args.output}: {counts}")
    except ExternalShutdownException:  # shut down from elsewhere; record_topics closed the bag
        print(f"record: stopped; {args.output} was finalised", file=sys.stderr)
    except BagError as exc:
        print(user_message("record", exc), file=sys.stderr)
        code = 1
    finally:
        executor.remove_node(node)
        node.destroy_node()
        rclpy.try_shutdown()
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
    return code


if __name__ == "__main__":
    sys.exit(main())
