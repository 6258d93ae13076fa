"""``bench``: how fast the package does its jobs, next to the obvious alternative, in one run.

Three benchmarks, each also runnable alone with ``python -m``:

1. :mod:`~dualslip_ros.tools.bench.library` - the paper's method in scipy against the fast path, per gait,
   and the full library grid with ``--jobs 2``;
2. :mod:`~dualslip_ros.tools.bench.estimator` - the estimator in-process on a 1 kHz walk;
3. :mod:`~dualslip_ros.tools.bench.node` - the node as a separate process at 3 x 1 kHz.

Not a test: nothing here asserts a time. Ratios come from one run, so machine noise cancels; every target
is printed with the value measured in this run.
"""

from __future__ import annotations

import argparse
import sys

from dualslip_ros.errors import DualSlipError, user_message
from dualslip_ros.tools.bench.estimator import run_estimator_benchmark
from dualslip_ros.tools.bench.figures import ESTIMATOR_TARGETS, TARGETS, format_table, format_targets
from dualslip_ros.tools.bench.library import (
    add_library_arguments,
    print_library_benchmark,
    run_library_benchmark,
)
from dualslip_ros.tools.bench.node import add_node_arguments, run_node_benchmark


def main(argv: list[str] | None = None) -> int:
    """Run every benchmark (``--skip-node``: not the node) and print their tables and targets."""
    parser = argparse.ArgumentParser(prog="bench", description=__doc__.split("\n", 1)[0])
    add_library_arguments(parser)
    add_node_arguments(parser)
    parser.add_argument("--steps", type=int, default=40, help="steps of the estimator's walk (default 40)")
    parser.add_argument("--skip-node", action="store_true", help="only the library and estimator benchmarks")
    args = parser.parse_args(argv)
    if args.gaits < 1 or args.jobs < 1 or args.steps < 2 or not args.node_duration > 0:
        parser.error("--gaits, --jobs and --node-duration must be positive, --steps at least 2")
    print_library_benchmark(run_library_benchmark(args.gaits, args.jobs), args.gaits)
    print()
    estimator = run_estimator_benchmark(args.steps, args.rate)
    print(format_table(f"estimator in-process, {args.rate:g} Hz walk", estimator), flush=True)
    node: dict[str, float] = {}
    if not args.skip_node:
        try:
            node = run_node_benchmark(args.node_duration, args.rate, args.domain)
        except DualSlipError as exc:
            print(user_message("bench", exc), file=sys.stderr)
            return 1
        print()
        print(
            format_table(f"intent_node as a process, 3 x {args.rate:g} Hz for {args.node_duration:g} s", node)
        )
    print()
    print(format_targets({**estimator, **node}, ESTIMATOR_TARGETS if args.skip_node else TARGETS))
    return 0


if __name__ == "__main__":
    sys.exit(main())
