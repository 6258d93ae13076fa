"""The intent node with the node-side latency of each intent recorded, for the node benchmark.

``python -m dualslip_ros.tools.bench.timed_node OUT [--ros-args ...]`` (the node benchmark runs it by
path, ``python PATH/timed_node.py OUT``, so that the node comes from ``PYTHONPATH``) runs the ordinary node
(the same :func:`~dualslip_ros.node.spin.run`) with an ``on_intent`` hook and, when it stops, writes ``OUT``:
one ``stamp_ns entry_ns published_ns`` line per intent, CLOCK_REALTIME, where ``entry_ns`` is the entry of
the callback of the sample that completed the step and ``published_ns`` the moment after the publish.
"""

from __future__ import annotations

import pathlib
import sys
import time

import numpy as np


class IntentTiming:
    """The :data:`~dualslip_ros.node.outputs.IntentHook` that keeps (stamp, entry, published) in ns."""

    def __init__(self) -> None:
        self.rows: list[tuple[int, int, int]] = []

    def record(self, stamp_ns: int, entry_perf_ns: int) -> None:
        """Called after the publish: converts the callback's perf-counter entry time to wall time."""
        done = time.perf_counter_ns()
        wall = time.time_ns()
        self.rows.append((stamp_ns, wall - (done - entry_perf_ns), wall))

    def save(self, path: pathlib.Path) -> None:
        with open(path, "w", encoding="ascii") as out:
            out.writelines(f"{s} {a} {b}\n" for s, a, b in self.rows)


def load_intent_timing(path: pathlib.Path) -> np.ndarray:
    """A file written by :meth:`IntentTiming.save` as (n, 3) int64 ns (empty if there is none)."""
    try:
        rows = [line.split() for line in path.read_text().splitlines() if line.strip()]
    except OSError:
        return np.zeros((0, 3), np.int64)
    return np.array([[int(v) for v in r] for r in rows if len(r) == 3], np.int64).reshape(-1, 3)


def main(argv: list[str] | None = None) -> int:
    """Run the node until SIGINT, then write the timing file (first argument)."""
    from dualslip_ros.node.intent_node import IntentNode
    from dualslip_ros.node.spin import run

    args = sys.argv[1:] if argv is None else argv
    if not args:
        print("usage: python -m dualslip_ros.tools.bench.timed_node OUT [--ros-args ...]", file=sys.stderr)
        return 2
    timing = IntentTiming()
    status = run(lambda: IntentNode(on_intent=timing.record), ["bench_timed_node", *args[1:]])
    try:
        timing.save(pathlib.Path(args[0]))
    except OSError as exc:
        print(f"intent_node: cannot write {args[0]}: {exc}", file=sys.stderr)
        return 1
    return status


if __name__ == "__main__":
    sys.exit(main())
