"""``bench``: how fast the package does its two jobs, next to the obvious alternative, in one run.

1. Gait optimisation: the straightforward scipy transcription of the paper (:mod:`dualslip_ros.model.baseline`:
   solve_ivp + SLSQP with finite differences) against the package's fast path (compiled fixed-step RK4
   with polished events, in-kernel finite differences) on the same continuation, same seeds; time per
   gait, their ratio, and how far apart the solutions are.
2. The full library grid (13 x 81) built from scratch with ``--jobs 2``: wall time.
3. The estimator in-process and the node as a separate process at 3 x 1 kHz (see
   :mod:`dualslip_ros.tools.bench_node`).

Not a test: nothing here asserts a time. Ratios come from one run, so machine noise cancels.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from dualslip_ros.library.build import BuildSpec, build_library
from dualslip_ros.model import _kernels as K
from dualslip_ros.model import baseline
from dualslip_ros.model.dual_slip import DualSlipModel, simulate_step
from dualslip_ros.model.optimiser import passive_seed, solve_gait


def optimiser_comparison(speed: float = 1.3, n_gaits: int = 6) -> dict[str, float]:
    """Continue ``n_gaits`` slopes of 0.25 deg from the level gait with both implementations."""
    model = DualSlipModel()
    level = solve_gait(model, speed, 0.0, passive_seed(model, speed).params)
    fast_seed = slow_seed = level.params
    fast_t = slow_t = 0.0
    worst_diff = worst_res = 0.0
    for k in range(1, n_gaits + 1):
        slope = math.radians(0.25 * k)
        t0 = time.perf_counter()
        fast = solve_gait(model, speed, slope, fast_seed)
        t1 = time.perf_counter()
        slow, _ = baseline.solve_gait(model, speed, slope, slow_seed)
        t2 = time.perf_counter()
        fast_t += t1 - t0
        slow_t += t2 - t1
        worst_diff = max(worst_diff, float(np.max(np.abs(fast.params.as_array() - slow.as_array()))))
        worst_res = max(worst_res, fast.max_residual)
        fast_seed, slow_seed = fast.params, slow
    params = level.params.as_array()
    consts = model.consts(0.0)
    reps = 200
    t0 = time.perf_counter()
    for _ in range(reps):
        K.simulate_events(params, consts, model.step_size, model.t_max)
    sim_us = (time.perf_counter() - t0) / reps * 1e6
    t0 = time.perf_counter()
    for _ in range(20):
        baseline.simulate_events(model, params, 0.0)
    base_sim_us = (time.perf_counter() - t0) / 20 * 1e6
    step = simulate_step(model, params, 0.0)
    return {
        "gaits": float(n_gaits),
        "baseline_s_per_gait": slow_t / n_gaits,
        "fast_s_per_gait": fast_t / n_gaits,
        "speedup": slow_t / fast_t,
        "max_param_difference": worst_diff,
        "max_residual_fast": worst_res,
        "fast_us_per_step_simulation": sim_us,
        "baseline_us_per_step_simulation": base_sim_us,
        "rk4_stages_per_step": 4.0 * step.t_end / model.step_size,
    }


def full_grid(jobs: int = 2) -> dict[str, float]:
    """The shipped grid from scratch (fresh checkpoints) with ``jobs`` processes."""
    spec = BuildSpec(speeds=tuple(np.round(np.arange(1.0, 1.6001, 0.05), 10)),
                     slopes_deg=tuple(np.round(np.arange(-10.0, 10.0001, 0.25), 10)))
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        lib = build_library(spec, Path(tmp) / "lib.npz", jobs=jobs, log=lambda _: None)
        wall = time.perf_counter() - t0
    return {"jobs": float(jobs), "wall_s": wall, "gaits": float(lib.feasible.size),
            "feasible": float(lib.feasible.sum()), "core_s_per_gait": wall * jobs / lib.feasible.size}


def _table(title: str, rows: dict[str, float]) -> None:
    print(f"\n{title}")
    for key, value in rows.items():
        print(f"  {key:<40} {value:>14.6g}")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="bench", description=__doc__.splitlines()[0])
    p.add_argument("--node-duration", type=float, default=60.0, help="seconds of 3 x 1 kHz input to the node")
    p.add_argument("--skip-node", action="store_true", help="only the optimiser and library benchmarks")
    p.add_argument("--gaits", type=int, default=6, help="gaits in the baseline comparison (default 6)")
    args = p.parse_args(argv)
    if args.gaits < 1 or args.node_duration <= 0:
        p.error("--gaits and --node-duration must be positive")
    # Compile (or load the cached kernels) before anything is timed.
    simulate_step(DualSlipModel(), passive_seed(DualSlipModel(), 1.3).params, 0.0)
    opt = optimiser_comparison(n_gaits=args.gaits)
    _table("gait optimisation, speed 1.3 m/s, slopes 0.25 .. %.2f deg" % (0.25 * args.gaits), opt)
    grid = full_grid()
    _table("full library grid 1.0-1.6 m/s x -10..+10 deg (13 x 81)", grid)
    baseline_grid = opt["baseline_s_per_gait"] * grid["gaits"]
    print(f"  {'baseline estimate for the grid (1 core), s':<40} {baseline_grid:>14.6g}")
    print("\ntargets (issue 5, library build), measured in this run")
    for text, ok in (
        (f"full grid <= 60 s wall with --jobs 2: {grid['wall_s']:.1f} s", grid["wall_s"] <= 60.0),
        (f"fast path >= 20x less time per gait than the baseline: {opt['speedup']:.0f}x", opt["speedup"] >= 20.0),
        (f"same solutions, parameters within 1e-6: {opt['max_param_difference']:.1e}",
         opt["max_param_difference"] <= 1e-6),
        (f"residuals below 1e-8: {opt['max_residual_fast']:.1e}", opt["max_residual_fast"] < 1e-8),
    ):
        print(f"  [{'met' if ok else 'NOT MET'}] {text}")
    if not args.skip_node:
        from dualslip_ros.tools.bench_node import format_targets, run_estimator_benchmark, run_node_benchmark

        estimator = run_estimator_benchmark()
        _table("estimator in-process, 1 kHz walk", estimator)
        node = run_node_benchmark(duration_s=args.node_duration)
        _table(f"intent_node as a process, 3 x 1 kHz for {args.node_duration:g} s", node)
        print()
        print(format_targets({**estimator, **node}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
