"""How a node process lives: rclpy initialised, the node built, the executor spun until Ctrl-C or shutdown.

:func:`run` serves ``intent_node``'s ``main`` and the benchmark's timed node: a bad setting ends the
process with one line and exit code 2, never a traceback.
"""

from __future__ import annotations

import gc
import sys
from collections.abc import Callable
from pathlib import Path

import rclpy
from rclpy.context import Context
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

from dualslip_ros.errors import DualSlipError, user_message

# s: how long a thread waiting for the GIL lets the holder run before asking it to switch (Python's default
# is 5 ms). The estimator matches steps on a worker thread (numba kernels without the GIL, but numpy and
# Python between them): a sample arriving meanwhile waits at most this long for the interpreter.
SWITCH_INTERVAL_S = 0.00025
ROS_ARGS_ADVICE = "check the --ros-args (-p NAME:=VALUE, --params-file FILE, -r FROM:=TO)"


def run(make_node: Callable[[], Node], args: list[str] | None = None) -> int:
    """Initialise rclpy with ``args``, build the node with ``make_node()`` and spin it until Ctrl-C or
    shutdown: 0, or 2 after one line on a bad setting."""
    missing = _missing_params_files(sys.argv if args is None else args)
    if missing:
        print(f"intent_node: cannot start: --params-file {missing}: no such file", file=sys.stderr)
        return 2
    try:
        rclpy.init(args=args)
    except Exception as exc:  # noqa: BLE001 - malformed --ros-args: one line, not a traceback
        print(user_message("intent_node: cannot start", exc, ROS_ARGS_ADVICE), file=sys.stderr)
        return 2
    try:
        node = make_node()
    except (DualSlipError, OSError) as exc:
        print(user_message("intent_node", exc), file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    try:
        executor = make_executor()
        executor.add_node(node)
        # Everything built so far (library, template bank, rclpy) lives as long as the node: keep it out
        # of the cyclic garbage collector, whose full passes would otherwise stall a step by milliseconds.
        gc.collect()
        gc.freeze()
        sys.setswitchinterval(SWITCH_INTERVAL_S)
        # spin_once in a loop, not spin(): the events executor's spin() blocks inside C++ and starves
        # the node's timers (diagnostics, stale check) of the GIL.
        while node.context.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def _missing_params_files(args: list[str]) -> str | None:
    """The first ``--params-file`` argument that names no file (rcl would print its own two-line error)."""
    for flag, value in zip(args, args[1:]):
        if flag == "--params-file" and not Path(value).is_file():
            return value
    return None


def make_executor(context: Context | None = None) -> Executor:
    """The events executor where this rclpy has it (a C++ event queue, cheaper per message than the
    wait-set executor), else the single-threaded one. Drive it with spin_once in a loop (see run), not
    spin()."""
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:
        return SingleThreadedExecutor(context=context)
    return EventsExecutor(context=context)
