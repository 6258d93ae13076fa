"""``bench``: the benchmarks (none of them a test: nothing here asserts a time).

* :mod:`.cli` - the ``bench`` command: every benchmark in one run, the targets with the values measured;
* :mod:`.library` - the paper's method in scipy against the fast path, per gait, and the full grid;
* :mod:`.estimator` - the estimator in-process on a synthesised walk (also the walk the node benchmarks use);
* :mod:`.node` - the node as a process, fed by :mod:`.feeder`, heard by :mod:`.listener`, its intents timed
  by :mod:`.timed_node`; its per-sample callback cost in process by :mod:`.callbacks`;
* :mod:`.figures` - the benchmarks' statistics, targets and tables (plain numpy).

Each runs alone as ``python -m dualslip_ros.tools.bench.<module>``. May import every layer of the package;
rclpy only in the node benchmark's modules.
"""
