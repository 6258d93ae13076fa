"""The library-build benchmark: the paper's method in scipy against the fast path, and the full grid.

1. Gait optimisation: the straightforward scipy transcription of the paper
   (:mod:`dualslip_ros.model.baseline`: solve_ivp + SLSQP with finite differences) against the package's
   fast path (compiled fixed-step RK4 with polished events, in-kernel finite differences) on the same
   continuation, same seeds; time per gait, their ratio, and how far apart the solutions are.
2. The full library grid (13 x 81) built from scratch with ``--jobs 2``: wall time.

``python -m dualslip_ros.tools.bench.library`` runs it alone; ``bench`` runs it first.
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

from dualslip_ros.errors import GaitNotFound
from dualslip_ros.library.build import BuildSpec, build_library
from dualslip_ros.model import _kernels as K
from dualslip_ros.model import baseline
from dualslip_ros.model.dual_slip import DualSlipModel, GaitParameters, simulate_step
from dualslip_ros.model.optimiser import passive_seed, solve_gait
from dualslip_ros.tools.bench.figures import format_table


def optimiser_comparison(speed: float = 1.3, n_gaits: int = 6) -> dict[str, float]:
    """Continue ``n_gaits`` slopes of 0.25 deg from the level gait with both implementations."""
    model = DualSlipModel()
    level = solve_gait(model, speed, 0.0, _passive_params(model, speed))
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
    spec = BuildSpec(
        speeds=tuple(np.round(np.arange(1.0, 1.6001, 0.05), 10)),
        slopes_deg=tuple(np.round(np.arange(-10.0, 10.0001, 0.25), 10)),
    )
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        lib = build_library(spec, Path(tmp) / "lib.npz", jobs=jobs, log=lambda _: None)
        wall = time.perf_counter() - t0
    return {
        "jobs": float(jobs),
        "wall_s": wall,
        "gaits": float(lib.feasible.size),
        "feasible": float(lib.feasible.sum()),
        "core_s_per_gait": wall * jobs / lib.feasible.size,
    }


def _passive_params(model: DualSlipModel, speed: float) -> GaitParameters:
    seed = passive_seed(model, speed)
    if seed.params is None:
        raise GaitNotFound(f"no passive gait to start the benchmark from at {speed} m/s: {seed.problem}")
    return seed.params


def run_library_benchmark(n_gaits: int = 6, jobs: int = 2) -> dict[str, float]:
    """:func:`optimiser_comparison` and :func:`full_grid` in one dict (``grid_*`` keys for the grid)."""
    # Compile (or load the cached kernels) before anything is timed.
    simulate_step(DualSlipModel(), _passive_params(DualSlipModel(), 1.3), 0.0)
    opt = optimiser_comparison(n_gaits=n_gaits)
    grid = full_grid(jobs)
    out = {f"optimiser_{k}": v for k, v in opt.items()}
    out.update({f"grid_{k}": v for k, v in grid.items()})
    out["grid_baseline_estimate_1core_s"] = opt["baseline_s_per_gait"] * grid["gaits"]
    return out


def format_library_targets(results: dict[str, float]) -> str:
    """The library build's targets with this run's values."""
    wall, speedup = results["grid_wall_s"], results["optimiser_speedup"]
    diff, residual = results["optimiser_max_param_difference"], results["optimiser_max_residual_fast"]
    rows = [
        (f"full grid <= 60 s wall with --jobs 2: {wall:.1f} s", wall <= 60.0),
        (f"fast path >= 20x less time per gait than the baseline: {speedup:.0f}x", speedup >= 20.0),
        (f"same solutions, parameters within 1e-6: {diff:.1e}", diff <= 1e-6),
        (f"residuals below 1e-8: {residual:.1e}", residual < 1e-8),
    ]
    title = "targets (library build), measured in this run"
    return "\n".join(
        [title, "-" * len(title), *(f"{'MET    ' if ok else 'NOT MET'}  {text}" for text, ok in rows)]
    )


def add_library_arguments(parser: argparse.ArgumentParser) -> None:
    """The library benchmark's options (also ``bench``'s)."""
    parser.add_argument("--gaits", type=int, default=6, help="gaits in the baseline comparison (default 6)")
    parser.add_argument("--jobs", type=int, default=2, help="processes for the full grid (default 2)")


def print_library_benchmark(results: dict[str, float], gaits: int) -> None:
    print(
        format_table(
            f"gait optimisation, speed 1.3 m/s, slopes 0.25 .. {0.25 * gaits:.2f} deg, and the "
            "full library grid 1.0-1.6 m/s x -10..+10 deg (13 x 81)",
            results,
        )
    )
    print()
    print(format_library_targets(results), flush=True)


def main(argv: list[str] | None = None) -> int:
    """``--gaits``/``--jobs``: run the library benchmark alone and print its table and targets."""
    parser = argparse.ArgumentParser(prog="bench_library", description=__doc__.split("\n", 1)[0])
    add_library_arguments(parser)
    args = parser.parse_args(argv)
    if args.gaits < 1 or args.jobs < 1:
        parser.error("--gaits and --jobs must be positive")
    print_library_benchmark(run_library_benchmark(args.gaits, args.jobs), args.gaits)
    return 0


if __name__ == "__main__":
    sys.exit(main())
