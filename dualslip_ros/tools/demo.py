"""``demo``: the intent node on the embedded gait library, fed a shipped walk, its estimate against truth.

By default the real ``intent_node`` executable and ``replay`` run as two child processes and this
process only listens (``intent``, ``actuation``, ``diagnostics``), as on a robot; ``--in-process`` puts
the node, the player and the listener on one executor instead. The domain is ``ROS_DOMAIN_ID`` (or ROS's
default), shared with the children through the environment.

While the walk plays, one table row per estimate: the truth of the step the estimate measured, the
estimate and its 2-sigma half width (:mod:`dualslip_ros.tools.demo_summary` says how both are read).

Afterwards: the root mean square errors from the third estimate on (the estimator needs about three steps;
``lock_steps``), the share of those estimates whose truth lies within 2 sigma, how many steps the estimate
needed to follow a change of the truth (within 1 deg and 0.05 m/s), the node's callback cost from its
diagnostics, and a PNG of estimate (with 2-sigma band) and truth over time.

Exit status: 0 = estimates arrived; 1 = the node did not start, the replay failed or no estimate arrived;
2 = bad arguments; 130 = interrupted (Ctrl-C / SIGTERM; children are stopped, what arrived is summarised).
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from dualslip_ros.errors import BagError, DemoFailure, DualSlipError, user_message
from dualslip_ros.tools.demo_summary import (
    HEADER,
    StepRow,
    Truth,
    bag_step_time,
    estimate_row,
    format_baseline,
    format_row,
    format_summary,
    intent_from_twist,
    kinematic_baseline_rows,
    load_truth,
    plot,
    processing_from,
    summarise,
    write_csv,
)
from dualslip_ros.tools.processes import stop, tail

PACKAGE = "dualslip_ros"
DEFAULT_BAG = "slope_step_0to6deg_1.30mps.mcap"
INPUT_TOPICS: tuple[str, str, str] = ("/com", "/grf/left", "/grf/right")
MODULES = {"intent_node": "node.intent_node", "replay": "bags.replay"}
"""Module of each console script the demo starts, for ``python -m`` when no script is installed."""
EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130


# ------------------------------------------------------------------------------------------ finding things
def bag_directories() -> list[Path]:
    """Where shipped walks live: the ament share directory (needs AMENT_PREFIX_PATH), the install prefix's
    share directory (a pip/venv install), then the source tree's ``bags/``."""
    places: list[Path] = []
    if os.environ.get("AMENT_PREFIX_PATH"):
        try:
            from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

            places.append(Path(get_package_share_directory(PACKAGE)) / "bags")
        except (ImportError, PackageNotFoundError, ValueError, OSError):
            pass
    places.append(Path(sys.prefix) / "share" / PACKAGE / "bags")
    places.append(Path(__file__).resolve().parents[2] / "bags")
    return places


def default_bag() -> Path:
    for place in bag_directories():
        if (place / DEFAULT_BAG).is_file():
            return place / DEFAULT_BAG
    looked = ", ".join(str(p) for p in bag_directories())
    raise DemoFailure(f"shipped walk {DEFAULT_BAG} not found (looked in {looked}); pass --bag FILE.mcap")


def executable(name: str) -> list[str]:
    """Command for one of our console scripts: the colcon layout (``<prefix>/lib/dualslip_ros/<name>``),
    the venv/pip one (``<sys.prefix>/bin/<name>``), else ``python -m`` on the importable package."""
    candidates: list[Path] = []
    if os.environ.get("AMENT_PREFIX_PATH"):
        try:
            from ament_index_python.packages import PackageNotFoundError, get_package_prefix

            candidates.append(Path(get_package_prefix(PACKAGE)) / "lib" / PACKAGE / name)
        except (ImportError, PackageNotFoundError, ValueError, OSError):
            pass
    candidates.append(Path(sys.prefix) / "bin" / name)
    for path in candidates:
        if path.is_file() and os.access(path, os.X_OK):
            return [str(path)]
    return [sys.executable, "-m", f"{PACKAGE}.{MODULES.get(name, name)}"]


# ------------------------------------------------------------------------------------------ ROS side
@dataclass(frozen=True)
class DemoOptions:
    bag: Path
    rate: float
    output_dir: Path
    in_process: bool
    library: str
    start_timeout: float


class _Collector:
    """What the listener heard: rows as they come (printed at once), diagnostics, actuation count."""

    def __init__(self, truth: Truth, step_time: float, echo: Callable[[str], None]) -> None:
        self.truth = truth
        self.step_time = step_time
        self.rows: list[StepRow] = []
        self.diagnostics: list[dict[str, str]] = []
        self.actuation = 0
        self._echo = echo

    def on_intent(self, msg: Any) -> None:
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        lin = msg.twist.twist.linear
        sample = intent_from_twist(stamp, lin.x, lin.z, msg.twist.covariance)
        row = estimate_row(len(self.rows) + 1, sample, self.truth, self.step_time)
        self.rows.append(row)
        self._echo(format_row(row))

    def on_actuation(self, msg: Any) -> None:
        self.actuation += 1

    def on_diagnostics(self, msg: Any) -> None:
        for status in msg.status:
            self.diagnostics.append({kv.key: kv.value for kv in status.values})


def _listen(node: Any, collector: _Collector) -> None:
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import TwistWithCovarianceStamped
    from rclpy.qos import QoSProfile
    from sensor_msgs.msg import JointState

    qos = QoSProfile(depth=100)  # reliable, volatile: matches the node's publishers
    node.create_subscription(TwistWithCovarianceStamped, "intent", collector.on_intent, qos)
    node.create_subscription(JointState, "actuation", collector.on_actuation, qos)
    node.create_subscription(DiagnosticArray, "diagnostics", collector.on_diagnostics, qos)


def _spin_for(executor: Any, seconds: float) -> None:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=min(0.05, max(deadline - time.monotonic(), 0.0)))


def _spin_until_all_counted(executor: Any, collector: _Collector, bag: Path, timeout_s: float = 2.5) -> None:
    """Spin until the node's diagnostics count every input sample of ``bag`` as received, at most
    ``timeout_s`` (a little over two diagnostics periods): a fixed wait could stop one message short of
    the report that counts the last samples."""
    want = _bag_input_counts(bag)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        got = _received_counts(collector.diagnostics)
        if want is not None and got is not None and all(g >= w for g, w in zip(got, want, strict=True)):
            break
        executor.spin_once(timeout_sec=0.05)
    _spin_for(executor, 0.1)  # whatever the node published with that report


def _bag_input_counts(bag: Path) -> list[int] | None:
    from dualslip_ros.bags.rosbag_io import bag_info

    try:
        return [bag_info(bag).topics[t].message_count for t in INPUT_TOPICS]
    except (KeyError, BagError):
        return None


def _received_counts(diagnostics: Sequence[dict[str, str]]) -> list[int] | None:
    """The (com, grf/left, grf/right) sample counts of the node's latest diagnostics, if it gave them."""
    if not diagnostics:
        return None
    try:
        got = [
            int(v) for v in diagnostics[-1].get("samples received (com, grf/left, grf/right)", "").split(",")
        ]
    except ValueError:
        return None
    return got if len(got) == 3 else None


def _run_in_process(
    options: DemoOptions, context: Any, collector: _Collector, echo: Callable[[str], None]
) -> None:
    """Node, player and listener on one executor; the replay spins it between messages."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from dualslip_ros.bags.replay import ReplayOptions, replay_bag
    from dualslip_ros.node.intent_node import IntentNode

    overrides = [Parameter("library", value=options.library)] if options.library else None
    try:
        node = IntentNode(context=context, parameter_overrides=overrides)
    except (DualSlipError, OSError) as exc:
        raise DemoFailure(f"intent_node did not start: {exc}") from None
    player = rclpy.create_node("demo_replay", context=context)
    listener = rclpy.create_node("demo_listener", context=context)
    _listen(listener, collector)
    executor = SingleThreadedExecutor(context=context)
    for n in (node, player, listener):
        executor.add_node(n)
    echo(HEADER)
    try:
        result = replay_bag(player, options.bag, ReplayOptions(rate=options.rate, delay_s=0.3), executor)
        echo("walk ended: the node now reports its inputs silent and withholds actuation, as it should")
        _spin_until_all_counted(executor, collector, options.bag)  # the last estimate and diagnostics
        if result.damage is not None:
            print(user_message("demo: warning", result.damage), file=sys.stderr)
    finally:
        for n in (node, player, listener):
            executor.remove_node(n)
            n.destroy_node()
        executor.shutdown(timeout_sec=1.0)


def _run_processes(
    options: DemoOptions, context: Any, collector: _Collector, echo: Callable[[str], None]
) -> None:
    """``intent_node`` and ``replay`` as child processes (logs in the output directory); we listen."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    listener = rclpy.create_node("demo_listener", context=context)
    _listen(listener, collector)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(listener)
    options.output_dir.mkdir(parents=True, exist_ok=True)
    node_log, replay_log = options.output_dir / "intent_node.log", options.output_dir / "replay.log"
    node_cmd = executable("intent_node")
    if options.library:
        node_cmd += ["--ros-args", "-p", f"library:={options.library}"]
    # The node's subscriptions must be matched before the first sample, or the start of the walk is lost.
    replay_cmd = [
        *executable("replay"),
        str(options.bag),
        "--rate",
        f"{options.rate:g}",
        "--delay",
        "0.5",
        "--wait-for",
        *INPUT_TOPICS,
        "--wait-timeout",
        f"{options.start_timeout:g}",
    ]
    children: list[subprocess.Popen[bytes]] = []
    logs: list[IO[bytes]] = []
    try:
        echo(f"starting: {' '.join(node_cmd)}  (log: {node_log})")
        logs.append(node_log.open("wb"))
        children.append(subprocess.Popen(node_cmd, stdout=logs[-1], stderr=subprocess.STDOUT))
        node_proc = children[-1]
        deadline = time.monotonic() + options.start_timeout
        while listener.count_publishers("/intent") == 0:
            if node_proc.poll() is not None:
                raise DemoFailure(
                    f"intent_node exited with status {node_proc.returncode} before it started:\n"
                    f"{tail(node_log)}"
                )
            if time.monotonic() > deadline:
                raise DemoFailure(
                    f"intent_node did not appear on the ROS graph within {options.start_timeout:g} s "
                    f"(domain {context.get_domain_id()}); its log:\n{tail(node_log)}"
                )
            executor.spin_once(timeout_sec=0.1)
        echo(f"starting: {' '.join(replay_cmd)}  (log: {replay_log})")
        echo(HEADER)
        logs.append(replay_log.open("wb"))
        children.append(subprocess.Popen(replay_cmd, stdout=logs[-1], stderr=subprocess.STDOUT))
        replay_proc = children[-1]
        while replay_proc.poll() is None:
            if node_proc.poll() is not None:
                raise DemoFailure(
                    f"intent_node exited with status {node_proc.returncode} during the replay:\n"
                    f"{tail(node_log)}"
                )
            executor.spin_once(timeout_sec=0.05)
        _spin_until_all_counted(executor, collector, options.bag)  # messages in flight, the last diagnostics
        if replay_proc.returncode != 0:
            raise DemoFailure(f"replay exited with status {replay_proc.returncode}:\n{tail(replay_log)}")
    finally:
        for child in reversed(children):
            stop(child)
        for log in logs:
            log.close()
        executor.remove_node(listener)
        listener.destroy_node()
        executor.shutdown(timeout_sec=1.0)


def _raise_interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def run(options: DemoOptions, echo: Callable[[str], None]) -> int:
    """Run the demo; returns the exit status (module docstring)."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import SignalHandlerOptions

    truth = load_truth(options.bag)
    collector = _Collector(truth, bag_step_time(options.bag), echo)
    # No rclpy signal handlers: Ctrl-C is a KeyboardInterrupt here, so the children get stopped and
    # what arrived is still summarised.
    rclpy.init(args=["demo"], signal_handler_options=SignalHandlerOptions.NO)
    context = rclpy.get_default_context()
    mode = "one process, one executor" if options.in_process else "intent_node and replay as child processes"
    echo(f"demo: {options.bag} at rate {options.rate:g} ({mode}), ROS domain {context.get_domain_id()}")
    status = EXIT_OK
    try:
        if options.in_process:
            _run_in_process(options, context, collector, echo)
        else:
            _run_processes(options, context, collector, echo)
    except (KeyboardInterrupt, ExternalShutdownException):
        echo("demo: interrupted")
        status = EXIT_INTERRUPTED
    except DemoFailure as exc:
        print(user_message("demo", exc), file=sys.stderr)
        status = EXIT_FAILED
    finally:
        rclpy.try_shutdown()
    if not collector.rows:
        if status == EXIT_OK:
            print(
                "demo: no estimate arrived on /intent: the node heard no walk it could segment into steps "
                "(check the logs in the output directory)",
                file=sys.stderr,
            )
            status = EXIT_FAILED
        return status
    summary = summarise(collector.rows, truth)
    for line in format_summary(summary, truth, processing_from(collector.diagnostics), collector.actuation):
        echo(line)
    echo(format_baseline(kinematic_baseline_rows(options.bag, truth)))
    lost = _input_loss(options.bag, collector.diagnostics)
    if lost:
        echo(lost)
    stem = options.bag.stem
    csv = write_csv(collector.rows, options.output_dir / f"demo_{stem}.csv")
    png = plot(
        collector.rows,
        truth,
        options.output_dir / f"demo_{stem}.png",
        f"{options.bag.name} (synthetic walk): estimate vs truth",
    )
    echo(f"table: {csv}")
    echo(f"plot: {png}")
    return status


def _input_loss(bag: Path, diagnostics: Sequence[dict[str, str]]) -> str:
    """A warning when the node received fewer input samples than the bag holds (an overloaded replay:
    ``--in-process`` at a high ``--rate`` puts 3 x rate x bag-rate messages/s through one process)."""
    got, want = _received_counts(diagnostics), _bag_input_counts(bag)
    if got is None or want is None or all(g >= w for g, w in zip(got, want, strict=True)):
        return ""
    return (
        f"warning: the node received {', '.join(map(str, got))} of {', '.join(map(str, want))} input samples "
        "(com, grf/left, grf/right): input was lost, so were steps; try a lower --rate or run without "
        "--in-process"
    )


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="demo",
        description="Replay a shipped walk into the intent node and compare its estimate with the truth.",
    )
    parser.add_argument(
        "--bag", type=Path, default=None, help=f"walk to replay (default: the shipped {DEFAULT_BAG})"
    )
    parser.add_argument(
        "--rate", type=float, default=1.0, help="replay speed factor (default 1.0 = real time)"
    )
    parser.add_argument(
        "--output-dir", type=Path, default=Path("out/demo"), help="plot, table, logs (out/demo)"
    )
    parser.add_argument(
        "--in-process", action="store_true", help="node, replay and listener in this process on one executor"
    )
    parser.add_argument("--library", default="", help="gait library .npz for the node (default: embedded)")
    parser.add_argument(
        "--start-timeout",
        type=float,
        default=60.0,
        metavar="S",
        help="how long to wait for intent_node to come up (default 60 s)",
    )
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point: parse, run, report. See the module docstring for the exit status."""
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)
    try:
        if not args.rate > 0.0 or not math.isfinite(args.rate):
            raise DemoFailure(f"--rate must be a positive number, got {args.rate}")
        bag = args.bag if args.bag is not None else default_bag()
        if not bag.is_file():
            raise DemoFailure(f"--bag {bag}: no such file")
    except DemoFailure as exc:
        print(user_message("demo", exc), file=sys.stderr)
        return EXIT_USAGE
    options = DemoOptions(bag, args.rate, args.output_dir, args.in_process, args.library, args.start_timeout)
    previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        return run(options, lambda line: print(line, flush=True))
    except KeyboardInterrupt:  # before the ROS side was up, or while plotting
        print("demo: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BagError as exc:
        print(user_message("demo", exc), file=sys.stderr)
        return EXIT_FAILED
    finally:
        signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
