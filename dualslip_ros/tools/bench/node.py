"""The node benchmark: the real ``intent_node`` as a process, fed 3 x 1 kHz by a second, heard by this one.

:func:`run_node_benchmark` starts the node (:mod:`~dualslip_ros.tools.bench.timed_node`: the ordinary node
with each intent's node-side latency recorded) on its own DDS domain and the feeder
(:mod:`~dualslip_ros.tools.bench.feeder`), listens to ``intent``, ``actuation`` and ``diagnostics``
(:mod:`~dualslip_ros.tools.bench.listener`) and reports

- CPU share of the node: ``(utime + stime) / wall`` from ``/proc/<pid>/stat``, after a warm-up;
- publish latency: receive time of an ``intent`` (``actuation``) minus the publish wall time of the ``com``
  sample whose stamp it carries (same host, CLOCK_REALTIME in all processes);
- queue growth: samples the node received versus sent, the actuation lag at the start versus the end of the
  run (a node that falls behind shows a growing lag), and the stamp gap between the last fed and the last
  actuated sample after draining;
- the node's callback cost from its ``diagnostics`` (mean and max per period), and the per-sample callback
  cost (mean, p99, max) of an :class:`~dualslip_ros.node.intent_node.IntentNode` built in this process whose
  subscription callbacks are called directly with the same messages (no DDS in the timing).

``python -m dualslip_ros.tools.bench.node`` runs it alone; ``bench`` runs it after the other benchmarks.
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

from dualslip_ros.bags.walk_synthesis import SynthesisedWalk
from dualslip_ros.errors import DualSlipError, user_message
from dualslip_ros.tools.bench.estimator import make_walk
from dualslip_ros.tools.bench.feeder import START_TIMEOUT_S, FeedResult, load_feed, save_walk
from dualslip_ros.tools.bench.figures import (
    NODE_TARGETS,
    cpu_seconds,
    cpu_share,
    format_table,
    format_targets,
    latencies_ms,
    summary,
)
from dualslip_ros.tools.bench.listener import Listener, diagnostics_callback_cost, received_counts
from dualslip_ros.tools.bench.timed_node import load_intent_timing
from dualslip_ros.tools.processes import PACKAGE_ROOT, child_env, stop, tail

# Run by path, as callbacks.py: the node it wraps is imported from ``tree`` (PYTHONPATH), whatever that tree's
# layout of the tools.
TIMED_NODE = pathlib.Path(__file__).with_name("timed_node.py")
DRAIN_S = 0.3  # s of listening after the last sample so the queues empty and a final diagnostics arrives
CPU_SAMPLE_PERIOD_S = 0.25
DEFAULT_DOMAIN_ID = 93


# ------------------------------------------------------------------------------------------ in-process node
def callback_cost(tree: pathlib.Path, seconds: float, rate_hz: float, domain_id: int) -> dict[str, float]:
    """:func:`~dualslip_ros.tools.bench.callbacks.node_callback_cost` of the node in source ``tree``, in a
    child process of its own (one rclpy, one package version per process)."""
    script = pathlib.Path(__file__).with_name("callbacks.py")
    with tempfile.TemporaryDirectory(prefix="dualslip_cb_") as tmp:
        out = pathlib.Path(tmp) / "cost.json"
        env = child_env(domain_id, {"PYTHONPATH": str(tree)})
        cmd = [sys.executable, str(script), str(out), str(seconds), str(rate_hz), str(domain_id)]
        done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=seconds * 10 + 120)
        if done.returncode != 0 or not out.is_file():
            raise DualSlipError(f"the callback benchmark of {tree} failed: {done.stderr.strip()[-2000:]}")
        return {k: float(v) for k, v in json.loads(out.read_text()).items()}


# ------------------------------------------------------------------------------------------- node benchmark


def run_node_benchmark(
    duration_s: float = 60.0,
    rate_hz: float = 1000.0,
    domain_id: int = DEFAULT_DOMAIN_ID,
    warmup_s: float | None = None,
    callback_seconds: float | None = None,
    tree: pathlib.Path = PACKAGE_ROOT,
) -> dict[str, float]:
    """The node process fed 3 x ``rate_hz`` for ``duration_s``: CPU share, latency, queue growth, cost.

    ``warmup_s`` (default min(5 s, 20 % of the run)) is left out of the CPU share and latency statistics;
    ``callback_seconds`` of the walk (default min(10 s, the run)) go to :func:`callback_cost`. ``tree``: the
    source tree whose node is measured (default this one; the feeder and the listener are always this
    tree's). Raises DualSlipError when the node does not start or the feeder fails; always stops both
    processes.
    """
    import rclpy

    from dualslip_ros.node.spin import make_executor

    if not (duration_s > 0 and 10.0 <= rate_hz <= 10000.0):
        raise DualSlipError(
            f"benchmark needs a positive duration and 10-10000 Hz, got {duration_s} s, {rate_hz} Hz"
        )
    warmup = min(5.0, 0.2 * duration_s) if warmup_s is None else warmup_s
    tmp = pathlib.Path(tempfile.mkdtemp(prefix="dualslip_bench_"))
    walk_path, feed_path, node_log, feeder_log, timing_path = (
        tmp / n for n in ("walk.npz", "feed.npz", "node.log", "feeder.log", "intent_timing.txt")
    )
    env = child_env(domain_id)
    node_env = child_env(domain_id, {"PYTHONPATH": str(tree)})
    node_timing = np.zeros((0, 3), np.int64)
    node_proc = feeder = None
    context = rclpy.context.Context()
    rclpy.init(context=context, domain_id=domain_id)
    executor = make_executor(context)  # the node's own choice: the events executor where there is one
    listener = Listener(context)
    executor.add_node(listener.node)
    cpu_node: list[tuple[int, float]] = []
    cpu_feeder: list[tuple[int, float]] = []
    cpu_self: list[tuple[int, float]] = []
    # This process is the consumer whose receive times are the latencies: its lists of (stamp, time) tuples
    # would otherwise trigger full collections of its large heap (tens of ms) in the middle of the run.
    gc.collect()
    gc.freeze()
    gc.disable()
    try:
        spawn_ns = time.time_ns()
        with open(node_log, "wb") as log:
            node_proc = subprocess.Popen(
                [sys.executable, str(TIMED_NODE), str(timing_path)],
                env=node_env,
                stdout=log,
                stderr=subprocess.STDOUT,
            )
        walk = make_walk(duration_s, rate_hz)  # while the node starts
        save_walk(walk, rate_hz, duration_s, walk_path)
        feeder_cmd = [
            sys.executable,
            "-m",
            "dualslip_ros.tools.bench.feeder",
            str(walk_path),
            str(feed_path),
            "--domain",
            str(domain_id),
        ]
        with open(feeder_log, "wb") as log:  # it waits for the node's subscriptions itself
            feeder = subprocess.Popen(feeder_cmd, env=env, stdout=log, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + START_TIMEOUT_S + duration_s + 30.0
        next_cpu = 0.0
        while feeder.poll() is None:
            if time.monotonic() > deadline:
                raise DualSlipError(f"the run did not finish in time:\n{tail(feeder_log)}\n{tail(node_log)}")
            if node_proc.poll() is not None:
                raise DualSlipError(f"the node exited with {node_proc.returncode}:\n{tail(node_log)}")
            if time.monotonic() >= next_cpu:
                next_cpu = time.monotonic() + CPU_SAMPLE_PERIOD_S
                for store, pid in (
                    (cpu_node, node_proc.pid),
                    (cpu_feeder, feeder.pid),
                    (cpu_self, os.getpid()),
                ):
                    store.append((time.time_ns(), cpu_seconds(pid)))
            executor.spin_once(timeout_sec=0.005)
        if feeder.returncode != 0:
            raise DualSlipError(
                f"the feeder failed with {feeder.returncode}:\n{tail(feeder_log)}\nnode:\n{tail(node_log)}"
            )
        fed = load_feed(feed_path)
        drain_end = time.monotonic() + DRAIN_S + 2.0
        while time.monotonic() < drain_end:  # until a diagnostics message written after the drain arrives
            executor.spin_once(timeout_sec=0.01)
            if listener.diagnostics and listener.diagnostics[-1][0] > fed.end_ns + DRAIN_S * 1e9:
                break
        if not listener.diagnostics:
            raise DualSlipError(f"no diagnostics from the node during the run:\n{tail(node_log)}")
        startup_s = (listener.diagnostics[0][0] - spawn_ns) * 1e-9
    finally:
        gc.enable()
        gc.unfreeze()
        stop(feeder)
        stop(node_proc)  # SIGINT: the node writes timing_path on its way out
        node_timing = load_intent_timing(timing_path)
        executor.remove_node(listener.node)
        listener.node.destroy_node()
        executor.shutdown(timeout_sec=1.0)
        context.try_shutdown()
        shutil.rmtree(tmp, ignore_errors=True)
    results = _node_results(
        fed, listener, cpu_node, cpu_feeder, walk, rate_hz, warmup, startup_s, node_timing
    )
    results["listener_cpu_share_pct"] = 100.0 * cpu_share(
        cpu_self, fed.start_ns + int(warmup * 1e9), fed.end_ns
    )
    results["system_load_avg_1min"] = float(pathlib.Path("/proc/loadavg").read_text().split()[0])
    seconds = min(10.0, duration_s) if callback_seconds is None else callback_seconds
    results.update(callback_cost(tree, seconds, rate_hz, domain_id))
    return results


def _node_results(
    fed: FeedResult,
    listener: Listener,
    cpu_node: list[tuple[int, float]],
    cpu_feeder: list[tuple[int, float]],
    walk: SynthesisedWalk,
    rate_hz: float,
    warmup_s: float,
    startup_s: float,
    node_timing: np.ndarray | None = None,
) -> dict[str, float]:
    """The numbers of :func:`run_node_benchmark` from what the feeder, the listener and the node recorded.

    ``node_timing`` rows are the node's ``(stamp, callback entry, intent published)`` ns per intent.
    """
    measured_from = fed.start_ns + int(warmup_s * 1e9)
    intent = np.array(listener.intent, np.int64).reshape(-1, 2)
    act = np.array(listener.actuation, np.int64).reshape(-1, 2)
    intent = intent[intent[:, 0] >= fed.start_ns]  # leftovers from nothing else: the domain is ours
    act = act[act[:, 0] >= fed.start_ns]
    all_intent_lat = latencies_ms(intent[:, 0], intent[:, 1], fed.com_stamp_ns, fed.com_publish_ns)
    steady = intent[:, 0] >= measured_from
    lat = latencies_ms(intent[steady, 0], intent[steady, 1], fed.com_stamp_ns, fed.com_publish_ns)
    act_steady = act[act[:, 0] >= measured_from]
    act_lat = latencies_ms(act_steady[:, 0], act_steady[:, 1], fed.com_stamp_ns, fed.com_publish_ns)
    tenth = max(1, act_lat.size // 10)
    lag_start = float(np.median(act_lat[:tenth])) if act_lat.size else math.nan
    lag_end = float(np.median(act_lat[-tenth:])) if act_lat.size else math.nan
    last_fed = int(fed.com_stamp_ns[-1]) if fed.com_stamp_ns.size else 0
    final_gap = (last_fed - int(act[:, 0].max())) * 1e-6 if act.size else math.nan
    # steps fed: step boundaries of the walk inside the fed span (the node publishes one intent per step)
    t0 = float(walk.t[0])
    fed_span_s = (last_fed - fed.start_ns) * 1e-9
    starts = np.asarray(walk.step_start) - t0
    steps_fed = float(np.count_nonzero((starts > 0.0) & (starts <= fed_span_s)))
    elapsed_s = max((fed.end_ns - fed.start_ns) * 1e-9, 1e-9)
    received = received_counts(listener.diagnostics)
    diag_mean, diag_max = diagnostics_callback_cost(listener.diagnostics, measured_from, fed.end_ns)
    lat_mean, lat_p99, lat_max = summary(lat)
    act_mean, act_p99, act_max = summary(act_lat)
    timing = np.zeros((0, 3), np.int64) if node_timing is None else node_timing
    timing = timing[timing[:, 0] >= measured_from]
    node_mean, node_p99, node_max = summary((timing[:, 2] - timing[:, 1]) * 1e-6)
    # transport in: feeder publish of the completing com sample to the node's callback entry
    in_mean, in_p99, in_max = summary(
        latencies_ms(timing[:, 0], timing[:, 1], fed.com_stamp_ns, fed.com_publish_ns)
    )
    published = dict(zip(timing[:, 0].tolist(), timing[:, 2].tolist()))
    out = [(r - published[st]) * 1e-6 for st, r in intent[steady].tolist() if st in published]
    out_mean, _, out_max = summary(out)
    late_mean, late_p99, late_max = summary(fed.late_ns * 1e-6)
    return {
        "node_first_diagnostics_s": startup_s,
        "feeder_rate_target_hz": rate_hz,
        "feeder_rate_achieved_hz": fed.sent_per_stream / elapsed_s,
        "feeder_lateness_mean_ms": late_mean,
        "feeder_lateness_p99_ms": late_p99,
        "feeder_lateness_max_ms": late_max,  # a feeder stall sends a burst: the node's queue must hold it
        "feeder_cpu_share_pct": 100.0 * cpu_share(cpu_feeder, measured_from, fed.end_ns),
        "samples_sent_per_stream": float(fed.sent_per_stream),
        "node_received_com": received[0],
        "node_received_grf_left": received[1],
        "node_received_grf_right": received[2],
        "node_lost_samples": 3.0 * fed.sent_per_stream - sum(received),
        "node_cpu_share_pct": 100.0 * cpu_share(cpu_node, measured_from, fed.end_ns),
        "steps_fed": steps_fed,
        "intents_received": float(len(intent)),
        "intent_latency_mean_ms": lat_mean,
        "intent_latency_p99_ms": lat_p99,
        "intent_latency_max_ms": lat_max,
        "intent_latency_max_incl_warmup_ms": float(all_intent_lat.max()) if all_intent_lat.size else math.nan,
        "intent_node_latency_mean_ms": node_mean,
        "intent_node_latency_p99_ms": node_p99,
        "intent_node_latency_max_ms": node_max,
        "intent_transport_in_mean_ms": in_mean,
        "intent_transport_in_p99_ms": in_p99,
        "intent_transport_in_max_ms": in_max,
        "intent_transport_out_mean_ms": out_mean,
        "intent_transport_out_max_ms": out_max,
        "actuation_received": float(len(act)),
        "actuation_latency_mean_ms": act_mean,
        "actuation_latency_p99_ms": act_p99,
        "actuation_latency_max_ms": act_max,
        "actuation_lag_first_tenth_ms": lag_start,
        "actuation_lag_last_tenth_ms": lag_end,
        "final_stamp_gap_ms": final_gap,
        "node_diag_callback_mean_us": diag_mean,
        "node_diag_callback_max_us": diag_max,
    }


COMPARED = (
    "node_cpu_share_pct",
    "node_lost_samples",
    "intent_latency_p99_ms",
    "intent_latency_max_ms",
    "intent_node_latency_p99_ms",
    "intent_node_latency_max_ms",
    "actuation_latency_p99_ms",
    "node_callback_mean_us",
    "node_callback_p99_us",
    "node_callback_during_match_p99_us",
    "node_callback_max_us",
    "node_step_callback_mean_us",
    "final_stamp_gap_ms",
    "system_load_avg_1min",
)


def compare(
    against: pathlib.Path, rounds: int, duration_s: float, rate_hz: float, domain_id: int
) -> tuple[list[dict[str, float]], list[dict[str, float]]]:
    """``rounds`` runs of this tree's node alternated with ``rounds`` of the one in ``against`` (this tree
    first), so that both see the same machine: (this tree's results, the other's)."""
    ours: list[dict[str, float]] = []
    theirs: list[dict[str, float]] = []
    for _ in range(rounds):
        ours.append(run_node_benchmark(duration_s, rate_hz, domain_id))
        theirs.append(run_node_benchmark(duration_s, rate_hz, domain_id, tree=against))
    return ours, theirs


def format_comparison(
    against: pathlib.Path, ours: list[dict[str, float]], theirs: list[dict[str, float]]
) -> str:
    """One row per compared figure: this tree's runs, the other tree's, alternated in one session."""

    def cells(runs: list[dict[str, float]], key: str) -> str:
        return " / ".join(f"{r.get(key, math.nan):.4g}" for r in runs)

    title = f"this tree against {against} ({len(ours)} alternated runs each)"
    width = max(len(k) for k in COMPARED)
    rows = [f"{'':{width}}  {'this tree':>28}  {'other tree':>28}"]
    rows += [f"{k:{width}}  {cells(ours, k):>28}  {cells(theirs, k):>28}" for k in COMPARED]
    return "\n".join([title, "-" * len(title), *rows])


def main(argv: list[str] | None = None) -> int:
    """``--node-duration``/``--rate``/``--domain``: run the node benchmark alone, print table and targets;
    ``--against TREE``: alternated with another source tree's node, both printed."""
    parser = argparse.ArgumentParser(prog="bench_node", description=__doc__.split("\n", 1)[0])
    add_node_arguments(parser)
    parser.add_argument(
        "--against", type=pathlib.Path, help="a source tree (a checkout's root) to alternate with this one"
    )
    parser.add_argument("--rounds", type=int, default=2, help="runs of each tree with --against (2)")
    args = parser.parse_args(argv)
    if not args.node_duration > 0:
        parser.error("--node-duration must be positive")
    if args.against is not None and not (args.against / "dualslip_ros" / "node").is_dir():
        parser.error(f"--against {args.against}: not a source tree of this package (no dualslip_ros/node)")
    if args.rounds < 1:
        parser.error("--rounds must be at least 1")
    try:
        if args.against is not None:
            ours, theirs = compare(args.against, args.rounds, args.node_duration, args.rate, args.domain)
            print(format_comparison(args.against, ours, theirs))
            print()
            node = ours[-1]
        else:
            node = run_node_benchmark(args.node_duration, args.rate, args.domain)
    except DualSlipError as exc:
        print(user_message("bench_node", exc), file=sys.stderr)
        return 1
    print(format_table(f"intent_node as a process, 3 x {args.rate:g} Hz for {args.node_duration:g} s", node))
    print()
    print(format_targets(node, NODE_TARGETS))
    return 0


def add_node_arguments(parser: argparse.ArgumentParser) -> None:
    """The node benchmark's options (also ``bench``'s)."""
    parser.add_argument("--node-duration", type=float, default=60.0, help="seconds of 3 x rate input (60)")
    parser.add_argument("--rate", type=float, default=1000.0, help="sample rate per topic in Hz (1000)")
    parser.add_argument(
        "--domain",
        type=int,
        default=DEFAULT_DOMAIN_ID,
        help=f"ROS_DOMAIN_ID of the node benchmark's processes ({DEFAULT_DOMAIN_ID})",
    )


if __name__ == "__main__":
    sys.exit(main())
