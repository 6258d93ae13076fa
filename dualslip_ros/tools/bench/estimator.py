"""The estimator benchmark: library load time and the cost of every estimator call, in process, no ROS.

:func:`run_estimator_benchmark` feeds a synthesised 1 kHz walk (the model's own periodic gait,
:func:`~dualslip_ros.bags.walk_synthesis.synthesise`) in stamp order to an
:class:`~dualslip_ros.estimator.intent_estimator.IntentEstimator` and times each call; calls of
``add_com`` that complete a step carry the per-step work (segmentation, features, library match, Bayes
update).
``python -m dualslip_ros.tools.bench.estimator`` runs it alone.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from typing import Any

import numpy as np

from dualslip_ros.bags.walk_synthesis import SynthesisedWalk
from dualslip_ros.tools.bench.figures import ESTIMATOR_TARGETS, format_table, format_targets, summary

STEP_TIME_S = 0.5  # s, a little under the step time of the walk below: steps needed to cover a duration
WALK_SPEED = 1.3  # m/s on level ground: inside the embedded library's range


# ------------------------------------------------------------------------------------------------ the walk
def make_walk(duration_s: float, rate_hz: float) -> SynthesisedWalk:
    """A synthesised level walk at WALK_SPEED of at least ``duration_s`` (the model's own periodic gait)."""
    from dualslip_ros.bags.walk_synthesis import SensorModel, scenario, synthesise
    from dualslip_ros.library.gait_library import load_library

    steps = max(4, math.ceil(duration_s / STEP_TIME_S) + 2)
    sensor = SensorModel(rate_hz=rate_hz, grf_noise=0.02, com_velocity_noise=0.02)
    return synthesise(load_library(None), scenario("constant", WALK_SPEED, 0.0, steps), sensor)


# ------------------------------------------------------------------------------------------------ estimator
def run_estimator_benchmark(steps: int = 40, rate_hz: float = 1000.0) -> dict[str, float]:
    """Load time of the embedded stiffness set and per-call cost of the estimator on it (the node's default)
    on a ``steps``-step walk at ``rate_hz``; and, in the same run, a step's cost with the default library
    alone (the stiffness not fitted), for the ratio."""
    from dualslip_ros.bags.walk_synthesis import SensorModel, scenario, synthesise
    from dualslip_ros.estimator.intent_estimator import IntentEstimator
    from dualslip_ros.library.stiffness_set import load_stiffness_set

    t0 = time.perf_counter()
    stiffness_set = load_stiffness_set(None)
    load_s = time.perf_counter() - t0
    library = stiffness_set.primary_library
    sensor = SensorModel(rate_hz=rate_hz, grf_noise=0.02, com_velocity_noise=0.02)
    walk = synthesise(library, scenario("constant", WALK_SPEED, 0.0, max(2, steps)), sensor)
    single = _step_cost(IntentEstimator(library), walk)
    estimator = IntentEstimator(stiffness_set)
    t, pos, vel = walk.t.tolist(), walk.com_position.tolist(), walk.com_velocity.tolist()
    left, right = walk.grf_left.tolist(), walk.grf_right.tolist()
    clock = time.perf_counter_ns
    sample_ns: list[int] = []
    step_ns: list[int] = []
    actuation_ns: list[int] = []
    for i, stamp in enumerate(t):  # the GRFs of an instant first: the CoM sample is what completes a step
        a = clock()
        estimator.add_grf(stamp, "left", left[i])
        b = clock()
        estimator.add_grf(stamp, "right", right[i])
        c = clock()
        estimate = estimator.add_com(stamp, pos[i], vel[i])
        d = clock()
        estimator.actuation(stamp)
        e = clock()
        sample_ns += (b - a, c - b)
        (step_ns if estimate is not None else sample_ns).append(d - c)
        actuation_ns.append(e - d)
    every = np.array(sample_ns + step_ns) * 1e-3
    plain, step, act = (np.array(x) * 1e-3 for x in (sample_ns, step_ns, actuation_ns))
    mean, p99, worst = summary(every)
    plain_mean, plain_p99, _ = summary(plain)
    step_mean, _, step_max = summary(step)
    act_mean, act_p99, act_max = summary(act)
    busy_s = (every.sum() + act.sum()) * 1e-6
    walk_s = float(t[-1] - t[0]) if len(t) > 1 else math.nan
    return {
        "library_load_s": load_s,
        "stiffness_slices": float(stiffness_set.size),
        "step_cost_single_library_mean_us": single,
        "step_cost_ratio_to_single_library": step_mean / single if single > 0 else math.nan,
        "walk_samples_per_stream": float(len(t)),
        "steps_completed": float(len(step_ns)),
        "estimator_state_final_locked": float(estimator.status.state == "locked"),
        "sample_cost_mean_us": mean,
        "sample_cost_p99_us": p99,
        "sample_cost_max_us": worst,
        "non_step_sample_cost_mean_us": plain_mean,
        "non_step_sample_cost_p99_us": plain_p99,
        "step_cost_mean_us": step_mean,
        "step_cost_max_us": step_max,
        "actuation_cost_mean_us": act_mean,
        "actuation_cost_p99_us": act_p99,
        "actuation_cost_max_us": act_max,
        "estimator_cpu_share_pct": 100.0 * busy_s / walk_s,
    }


def _step_cost(estimator: Any, walk: SynthesisedWalk) -> float:
    """Mean cost (us) of the calls that complete a step, ``estimator`` fed ``walk``."""
    costs = []
    for i, stamp in enumerate(walk.t.tolist()):
        estimator.add_grf(stamp, "left", walk.grf_left[i])
        estimator.add_grf(stamp, "right", walk.grf_right[i])
        a = time.perf_counter_ns()
        done = estimator.add_com(stamp, walk.com_position[i], walk.com_velocity[i]) is not None
        if done:
            costs.append(time.perf_counter_ns() - a)
    return float(np.mean(costs)) * 1e-3 if costs else math.nan


def main(argv: list[str] | None = None) -> int:
    """``--steps``/``--rate``: run the estimator benchmark alone and print its table and targets."""
    parser = argparse.ArgumentParser(prog="bench_estimator", description=__doc__.split("\n", 1)[0])
    parser.add_argument("--steps", type=int, default=40, help="steps of the walk (default 40)")
    parser.add_argument("--rate", type=float, default=1000.0, help="sample rate per stream in Hz (1000)")
    args = parser.parse_args(argv)
    if args.steps < 2 or not args.rate > 0:
        parser.error("--steps must be at least 2 and --rate positive")
    results = run_estimator_benchmark(args.steps, args.rate)
    print(format_table(f"estimator in-process, {args.rate:g} Hz walk", results))
    print()
    print(format_targets(results, ESTIMATOR_TARGETS))
    return 0


if __name__ == "__main__":
    sys.exit(main())
